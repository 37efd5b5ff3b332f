//! The ScrewSplat model (CoRL 2025): part-aware Gaussians, screw primitives
//! with confidences, per-configuration joint angles, and the replication step
//! that turns them into ordinary Gaussians for the rasterizer, with its
//! hand-derived backward pass.
//!
//! # Model
//! - [`PartGaussians`] holds `n_g` Gaussians with `n_s + 1` part logits each
//!   (part 0 is the static base, part `j + 1` follows screw `j`).
//! - [`Screws`] holds `n_s` screw primitives `(S_j, gamma_j)`; `S_j` is kept
//!   raw in f64 and re-normalised after every optimiser step.
//! - [`JointAngles`] holds the joint angles `theta_kj` per configuration
//!   `k`, through an [`AngleMap`] (linear by default; the official bounded
//!   sigmoid on request).
//! - [`replicate`] builds, for one configuration, the `n_g (n_s + 1)`
//!   replicated Gaussians of the paper (minus those that cannot be seen);
//!   [`backward`] maps the rasterizer's gradients back onto every model
//!   parameter, and [`parsimony`] is the sparsity term on the confidences.
//! - [`splats`] turns Gaussians into the 3DGS PLY layout and back, so fits
//!   start from and export to the files other 3DGS tools use.

#![warn(missing_docs)]

mod error;
mod io;
mod knn;
mod model;
mod params;
mod replicate;
pub mod splats;

pub use error::ModelError;
pub use io::{MODEL_FORMAT_VERSION, MODEL_MAGIC, load_model, save_model};
pub use knn::nearest_neighbour_log_scales;
pub use model::{FoldTarget, HARD_PART_MARGIN, Model, PruneReport, scaled_opacity_logit};
pub use params::{AngleMap, JointAngles, PartGaussians, ScrewPrimitive, Screws, sigmoid};
pub use replicate::{
    ACTIVE_CONFIDENCE, ModelGrads, ReplicaCache, ReplicaMap, ReplicateOptions, backward, parsimony,
    replicate,
};
pub use splats::Splats;
