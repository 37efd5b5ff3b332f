//! Differentiable 3D Gaussian splatting on the CPU: forward rasterizer,
//! hand-derived backward pass, the 3DGS photometric loss, and an f64
//! brute-force reference renderer used as the test oracle.
//!
//! # Conventions
//! - Cameras are [`screwsplat_math::Camera`]: OpenCV axes (x right, y down,
//!   z forward); pixel `(i, j)` has its centre at `(i + 0.5, j + 0.5)`.
//! - Images are row-major; RGB is `[y][x][channel]`.
//! - Projection follows gsplat (classic mode): EWA splatting with the
//!   Jacobian's `x/z`, `y/z` clamped to 1.3 half-fields of view, `eps2d`
//!   added to the 2D covariance (no opacity compensation), near/far culling,
//!   a bounding box from the opacity-aware extent
//!   `min(3.33, sqrt(2 ln(alpha / alpha_min)))` standard deviations, 16x16
//!   tiles, per-tile depth order (camera z, ties broken by index),
//!   front-to-back blending that skips alpha below 1/255, clamps alpha at
//!   0.99 and stops before transmittance would reach 1e-4.
//! - Colour is `max(SH(d) + 0.5, 0)` with `d` the unit direction from the
//!   camera centre to the Gaussian, rotated into the Gaussian's SH frame.
//! - Gaussians with a non-finite parameter or a zero quaternion are
//!   rejected with a [`RenderError`] naming the tensor and the first bad
//!   Gaussian; Gaussians with a scale above [`RasterConfig::max_scale`] are
//!   culled and counted in [`RenderStats::culled_huge_scale`].
//! - Gradients flow into means, quaternions (through normalisation),
//!   log-scales, opacity logits, opacity multipliers and SH coefficients;
//!   the view direction's dependence on the mean is included. The backward
//!   pass is deterministic: bit-identical for identical inputs, whatever
//!   the thread count.
//! - The smooth configuration used by the finite-difference tests is just
//!   `alpha_min = 0` with a wide `max_extent_sigma`, which removes every
//!   hard cut-off except the (avoidable) alpha clamp and transmittance stop.

// `!(x > 0.0)` is used on purpose: unlike `x <= 0.0` it also rejects NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

mod backend;
mod config;
mod cpu;
mod error;
mod fastmath;
mod gaussians;
pub mod loss;
mod project;
mod raster;
pub mod reference;
mod sh;

pub use backend::{ImageGrads, RasterBackend, RenderImages, RenderStats, Rendered};
pub use config::RasterConfig;
pub use cpu::{CpuBackend, CpuState, phases};
pub use error::RenderError;
pub use gaussians::{Gaussians, Gradients, Labels, sh_coeffs_for_degree};
pub use loss::{loss_and_grad, psnr, ssim};

/// Side of the square screen tiles, in pixels.
pub const TILE_SIZE: usize = raster::TILE;
