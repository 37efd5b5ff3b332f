//! A fitted run on disk and what every command that uses one shares.
//!
//! - [`paths`]: the files of a run folder;
//! - [`report`]: `report.json`, the recovered joints and the facts of a
//!   run, written by the fit and read by everything after it;
//! - [`pose`]: a model posed at any joint values, whole or one part;
//! - [`view`]: colour, depth and part segmentation from any camera, and
//!   their PNG and raw files;
//! - [`mesh`]: meshes by depth fusion from the 48 rig cameras;
//! - [`files`]: the one atomic, synced file write.
//!
//! Bad input (a model whose tensors disagree, non-finite joint values,
//! unwritable paths, a report that names screws the model lacks) is
//! reported as a [`RunError`], never a panic.

#![warn(missing_docs)]

pub mod error;
pub mod files;
pub mod mesh;
pub mod paths;
pub mod pose;
pub mod report;
pub mod view;

pub use error::{Result, RunError};
pub use files::write_atomic;
pub use mesh::{MeshOptions, PartMesh, mesh_gaussians, mesh_model, mesh_parts};
pub use paths::RunPaths;
pub use pose::{Selection, config_values, midpoint_values, posed_gaussians};
pub use report::{
    JointReport, REPORT_FORMAT, RunReport, joints, load_run, object_center, read_report,
};
pub use view::{Pose, View, ViewFiles, read_depth_f32, render_gaussians, render_view};
