//! The interface between model code and a rasterizer implementation.

use crate::config::RasterConfig;
use crate::error::RenderError;
use crate::gaussians::{Gaussians, Gradients};
use screwsplat_math::Camera;

/// Images produced by a forward pass, all row-major.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RenderImages {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Colour including the background, `[y][x][channel]`.
    pub rgb: Vec<f32>,
    /// Accumulated opacity `1 - T_final` (summed as `sum w_i`), `[y][x]`.
    pub alpha: Vec<f32>,
    /// Expected depth `sum(w_i z_i) / max(alpha, 1e-10)` (camera z), `[y][x]`;
    /// 0 where nothing was hit.
    pub depth: Vec<f32>,
    /// With labels: accumulated blending weight per label, `[label][y][x]`.
    pub label_weights: Option<Vec<f32>>,
}

/// Where the time of one forward pass went.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ForwardTimes {
    /// Projecting every Gaussian (covariance, conic, SH colour, radius).
    pub project: std::time::Duration,
    /// Sorting the visible Gaussians by depth and binning them into tiles.
    pub sort_bin: std::time::Duration,
    /// Blending the tiles front to back.
    pub blend: std::time::Duration,
    /// Tiles to row-major images, background added.
    pub compose: std::time::Duration,
}

/// Counters of one forward pass.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RenderStats {
    /// Gaussians that survived culling.
    pub visible: usize,
    /// Gaussians culled because a scale exceeded `max_scale`.
    pub culled_huge_scale: usize,
    /// (tile, Gaussian) pairs after binning.
    pub tile_pairs: usize,
    /// Gaussian-pixel evaluations made by the blending loop (including
    /// masked lanes of the 8-pixel chunks).
    pub evaluated_pairs: u64,
    /// Time per stage.
    pub times: ForwardTimes,
}

/// The result of a forward pass: images, per-Gaussian screen radii, counters,
/// and whatever the backend keeps for its backward pass.
#[derive(Debug, Clone)]
pub struct Rendered<S> {
    /// The rendered images.
    pub images: RenderImages,
    /// Screen-space radius in pixels per Gaussian (0 when culled), as 3DGS
    /// uses for visibility and screen-size pruning.
    pub radii: Vec<u32>,
    /// Counters.
    pub stats: RenderStats,
    /// Backend-specific state for the backward pass.
    pub state: S,
}

/// Gradient of the loss with respect to the rendered images (row-major,
/// shaped like [`RenderImages`]).
#[derive(Debug, Clone, Copy)]
pub struct ImageGrads<'a> {
    /// dL/d(rgb), `[y][x][channel]`.
    pub rgb: &'a [f32],
    /// Optional dL/d(alpha).
    pub alpha: Option<&'a [f32]>,
    /// Optional dL/d(expected depth).
    pub depth: Option<&'a [f32]>,
}

/// A differentiable Gaussian rasterizer. Model code is written against this
/// trait so that another implementation (a GPU one) can replace
/// [`crate::CpuBackend`] without changes there.
pub trait RasterBackend {
    /// What the forward pass keeps for the backward pass.
    type State: Send + Sync;

    /// Renders `gaussians` from `camera`.
    fn forward(
        &self,
        gaussians: &Gaussians,
        camera: &Camera,
        config: &RasterConfig,
    ) -> Result<Rendered<Self::State>, RenderError>;

    /// Back-propagates image gradients through the render `fwd`, which must
    /// come from `forward` with the same `gaussians`, `camera` and `config`,
    /// overwriting `out` (resized as needed; reusing it across steps saves
    /// allocating and clearing tens of megabytes per step).
    fn backward_into(
        &self,
        gaussians: &Gaussians,
        camera: &Camera,
        config: &RasterConfig,
        fwd: &Rendered<Self::State>,
        grads: &ImageGrads<'_>,
        out: &mut Gradients,
    ) -> Result<(), RenderError>;

    /// [`RasterBackend::backward_into`] into freshly allocated gradients.
    fn backward(
        &self,
        gaussians: &Gaussians,
        camera: &Camera,
        config: &RasterConfig,
        fwd: &Rendered<Self::State>,
        grads: &ImageGrads<'_>,
    ) -> Result<Gradients, RenderError> {
        let mut out = Gradients::default();
        self.backward_into(gaussians, camera, config, fwd, grads, &mut out)?;
        Ok(out)
    }
}
