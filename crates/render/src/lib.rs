//! Differentiable 3D Gaussian splatting on the CPU: forward rasterizer,
//! hand-derived backward pass, the 3DGS photometric loss ([`loss`]), and an
//! f64 brute-force reference renderer ([`mod@reference`]) used as the test
//! oracle. Model code talks to the rasterizer through [`RasterBackend`];
//! [`CpuBackend`] is the implementation here.
//!
//! ```no_run
//! use screwsplat_render::{CpuBackend, Gaussians, Gradients, ImageGrads, RasterBackend, RasterConfig};
//! # fn step(g: &Gaussians, cam: &screwsplat_math::Camera, target: &[f32]) -> Result<(), screwsplat_render::RenderError> {
//! let cfg = RasterConfig { background: [1.0; 3], ..RasterConfig::default() };
//! let fwd = CpuBackend.forward(g, cam, &cfg)?;
//! let (w, h) = (fwd.images.width as usize, fwd.images.height as usize);
//! let (loss, d_rgb) = screwsplat_render::loss_and_grad(&fwd.images.rgb, target, w, h, 0.2)?;
//! let mut grads = Gradients::default(); // keep across steps
//! let image_grads = ImageGrads { rgb: &d_rgb, alpha: None, depth: None };
//! CpuBackend.backward_into(g, cam, &cfg, &fwd, &image_grads, &mut grads)?;
//! # let _ = loss; Ok(()) }
//! ```
//!
//! # Conventions
//! - Cameras are [`screwsplat_math::Camera`]: OpenCV axes (x right, y down,
//!   z forward); pixel `(i, j)` has its centre at `(i + 0.5, j + 0.5)`.
//! - Images are row-major; RGB is `[y][x][channel]`; label weights are
//!   `[label][y][x]`.
//! - Projection follows gsplat (classic mode): EWA splatting with the
//!   Jacobian's `x/z`, `y/z` clamped to 1.3 half-fields of view, `eps2d`
//!   added to the 2D covariance (no opacity compensation), near/far culling,
//!   a bounding box from the opacity-aware extent
//!   `min(3.33, sqrt(2 ln(alpha / alpha_min)))` standard deviations, 16x16
//!   tiles, per-tile depth order (camera z, ties broken by index),
//!   front-to-back blending that skips alpha below 1/255, clamps alpha at
//!   0.99 and stops before a Gaussian that would take transmittance to 1e-4
//!   or below.
//! - Colour is `max(SH(d) + 0.5, 0)` with `d` the unit direction from the
//!   camera centre to the Gaussian, rotated into the Gaussian's SH frame.
//! - Depth is the expected camera z, `sum(w z) / alpha`.
//!
//! # Inputs that cannot be rendered
//! Gaussians with a non-finite parameter, a zero quaternion or a negative
//! opacity multiplier are rejected with a [`RenderError`] naming the tensor
//! and the first bad Gaussian (one parallel validation pass per render).
//! Gaussians with a scale above [`RasterConfig::max_scale`] (1e3 scene
//! units by default) are culled, not rejected, so one diverging Gaussian
//! does not stop a fit; they are counted in
//! [`RenderStats::culled_huge_scale`] and get zero gradients.
//!
//! # Gradients
//! Gradients flow into means, quaternions (through the normalisation),
//! log-scales, opacity logits, opacity multipliers and SH coefficients; the
//! view direction's dependence on the mean is included.
//! [`Gradients::grad2d_norm`] is 3DGS's densification statistic in NDC units
//! (pixel gradient scaled by `(W/2, H/2)`), so its threshold 0.0006 applies
//! unchanged. The backward pass is deterministic: each (tile, Gaussian) pair
//! writes its own record, records are summed per Gaussian in a fixed order,
//! so identical inputs give bit-identical gradients at any thread count.
//!
//! # Speed
//! Hot paths are f32, structure of arrays, rayon-parallel, and allocate per
//! call rather than per pixel. Tiles are blended Gaussian-outer over 8-pixel
//! chunks restricted to each Gaussian's per-row ellipse span, skipping
//! chunks whose pixels are finished; the 8-lane loops are branch-free with a
//! polynomial `exp`, and are compiled for AVX2+FMA and selected at run time
//! when the CPU has them (as are the per-Gaussian passes and the SSIM
//! filters). See `BENCHMARKS.md` at the workspace root for timings.
//!
//! # Testing
//! The fast path matches [`reference::render_reference`] within 1e-4 on
//! random scenes; gradients are checked against central finite differences
//! of the reference in f64. The smooth configuration those checks use is
//! just `alpha_min = 0`, `transmittance_min = 0` and a wide
//! `max_extent_sigma`, which removes every hard cut-off except the alpha
//! clamp (exercised on purpose in one test).

// `!(x > 0.0)` is used on purpose: unlike `x <= 0.0` it also rejects NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
#![warn(missing_docs)]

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
pub mod sh_rotation;

pub use backend::{ForwardTimes, ImageGrads, RasterBackend, RenderImages, RenderStats, Rendered};
pub use config::{ALPHA_MIN, RasterConfig};
pub use cpu::{CpuBackend, CpuState};
pub use error::RenderError;
pub use gaussians::{Gaussians, Gradients, Labels, sh_coeffs_for_degree};
pub use sh_rotation::ShRotation;

/// The degree-0 SH basis constant: colour `= SH_C0 * f_dc + 0.5`.
pub const SH_C0: f32 = sh::C0;

pub use loss::{PSNR_CAP_DB, PSNR_MSE_FLOOR, SsimTarget, loss_and_grad, psnr, ssim, ssim_to};

/// Side of the square screen tiles, in pixels.
pub const TILE_SIZE: usize = raster::TILE;
