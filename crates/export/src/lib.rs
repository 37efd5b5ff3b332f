//! Exports that make a fitted ScrewSplat model usable elsewhere:
//!
//! - [`ply`]: the Gaussians as a 3DGS PLY file at any joint values, whole
//!   or one part per file;
//! - [`urdf`]: a URDF robot description of the recovered joints, with one
//!   mesh per link, for simulators and robot software;
//! - [`anim`]: a GIF of each joint sweeping through its range;
//! - [`summary`]: one PNG sheet that shows what a run recovered.
//!
//! Bad input (inconsistent models, joints that do not fit the model,
//! malformed files, unwritable paths) is an [`ExportError`] saying what and
//! where, never a panic. Every file is written atomically (a temporary file
//! beside the target, then a rename), so readers never see half a file.

#![warn(missing_docs)]

pub mod anim;
pub mod error;
pub mod ply;
pub mod summary;
mod texture;
pub mod urdf;

#[cfg(test)]
mod testutil;

pub use anim::{
    AnimOptions, FixedPose, Sweep, encode_gif, rig_camera, sweep_frames, sweep_values, write_gif,
};
pub use error::{ExportError, Result};
pub use ply::{PartFile, model_splats, write_model_ply, write_part_plys};
pub use summary::{SummaryOptions, summary_sheet, write_summary};
pub use urdf::{PartMeshInput, UrdfExport, UrdfOptions, part_meshes, write_urdf};
