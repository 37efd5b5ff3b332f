//! Rasterizer settings and the single-precision camera used on hot paths.

use crate::error::RenderError;
use screwsplat_math::Camera;

/// The rasterizer's alpha cut: a Gaussian contributes to a pixel only
/// where its alpha reaches 1/255 (the 3DGS convention); replication drops
/// copies below it too.
pub const ALPHA_MIN: f32 = 1.0 / 255.0;

/// Constants of the rasterizer. The defaults are gsplat's (classic 3DGS mode)
/// except `alpha_max`, which follows the original 3DGS (0.99).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RasterConfig {
    /// Colour seen where transmittance remains.
    pub background: [f32; 3],
    /// Added to the diagonal of every 2D covariance (pixels^2): a low-pass
    /// filter that keeps tiny Gaussians at least about a pixel wide.
    pub eps2d: f32,
    /// Gaussians whose camera depth is below this are culled.
    pub near: f32,
    /// Gaussians whose camera depth is beyond this are culled.
    pub far: f32,
    /// A Gaussian is skipped at a pixel where its alpha is below this.
    pub alpha_min: f32,
    /// Alpha is clamped to this so transmittance never reaches zero.
    pub alpha_max: f32,
    /// Blending stops before a Gaussian that would push transmittance to
    /// this or below.
    pub transmittance_min: f32,
    /// Cap (in standard deviations) of the screen-space extent; the extent is
    /// otherwise where alpha falls to `alpha_min`, `sqrt(2 ln(a / alpha_min))`,
    /// which is at most 3.33 for `a <= 1`, so the cap only binds for
    /// `alpha_min = 0` or opacity multipliers above 1.
    pub max_extent_sigma: f32,
    /// Gaussians with a standard deviation above this (scene units) are
    /// culled rather than rendered: such a blob covers the whole view and
    /// would only wash it out; the cull is counted in the forward output.
    pub max_scale: f32,
}

impl Default for RasterConfig {
    fn default() -> Self {
        Self {
            background: [0.0; 3],
            eps2d: 0.3,
            near: 0.01,
            far: 1e10,
            alpha_min: ALPHA_MIN,
            alpha_max: 0.99,
            transmittance_min: 1e-4,
            max_extent_sigma: 3.33,
            max_scale: 1e3,
        }
    }
}

impl RasterConfig {
    /// Checks that every setting is finite and in range.
    pub fn validate(&self) -> Result<(), RenderError> {
        let bad = |m: String| Err(RenderError::InvalidConfig(m));
        if self.background.iter().any(|v| !v.is_finite()) {
            return bad("background is not finite".into());
        }
        if !(self.eps2d >= 0.0 && self.eps2d.is_finite()) {
            return bad(format!("eps2d = {} must be finite and >= 0", self.eps2d));
        }
        if !(self.near > 0.0 && self.far > self.near) {
            return bad(format!(
                "need 0 < near < far (near {}, far {})",
                self.near, self.far
            ));
        }
        if !(self.alpha_min >= 0.0 && self.alpha_min < self.alpha_max && self.alpha_max < 1.0) {
            return bad(format!(
                "need 0 <= alpha_min < alpha_max < 1 (got {}, {})",
                self.alpha_min, self.alpha_max
            ));
        }
        if !(0.0..1.0).contains(&self.transmittance_min) {
            return bad(format!(
                "transmittance_min = {} must be in [0, 1)",
                self.transmittance_min
            ));
        }
        if !(self.max_extent_sigma > 0.0 && self.max_extent_sigma.is_finite()) {
            return bad("max_extent_sigma must be positive and finite".into());
        }
        if !(self.max_scale > 0.0) {
            return bad("max_scale must be positive".into());
        }
        Ok(())
    }
}

/// Camera in single precision with the projection limits precomputed.
#[derive(Debug, Clone, Copy)]
pub(crate) struct CamF32 {
    /// World-to-camera rotation, row-major.
    pub r: [[f32; 3]; 3],
    pub t: [f32; 3],
    /// Camera centre in world coordinates.
    pub centre: [f32; 3],
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
    pub width: u32,
    pub height: u32,
    /// Clamp of `x/z` and `y/z` in the EWA Jacobian (gsplat: 1.3 x the
    /// half field of view), which keeps far off-screen Gaussians from
    /// producing huge 2D covariances.
    pub lim_x_pos: f32,
    pub lim_x_neg: f32,
    pub lim_y_pos: f32,
    pub lim_y_neg: f32,
}

impl CamF32 {
    pub fn new(cam: &Camera) -> Result<Self, RenderError> {
        let k = &cam.intrinsics;
        k.validate().map_err(RenderError::InvalidCamera)?;
        if k.width > i16::MAX as u32 || k.height > i16::MAX as u32 {
            return Err(RenderError::InvalidCamera(format!(
                "image {}x{} is larger than {} pixels on a side",
                k.width,
                k.height,
                i16::MAX
            )));
        }
        let rot = cam.world_to_camera.rotation;
        let tr = cam.world_to_camera.translation;
        if !rot.is_finite() || !tr.is_finite() {
            return Err(RenderError::InvalidCamera("pose is not finite".into()));
        }
        screwsplat_math::rigid::check_rotation(&rot)
            .map_err(|e| RenderError::InvalidCamera(e.to_string()))?;
        let c = cam.center();
        let rows = [rot.row(0), rot.row(1), rot.row(2)];
        let (w, h) = (k.width as f64, k.height as f64);
        let tan_x = 0.5 * w / k.fx;
        let tan_y = 0.5 * h / k.fy;
        Ok(Self {
            r: rows.map(|r| [r.x as f32, r.y as f32, r.z as f32]),
            t: [tr.x as f32, tr.y as f32, tr.z as f32],
            centre: [c.x as f32, c.y as f32, c.z as f32],
            fx: k.fx as f32,
            fy: k.fy as f32,
            cx: k.cx as f32,
            cy: k.cy as f32,
            width: k.width,
            height: k.height,
            lim_x_pos: ((w - k.cx) / k.fx + 0.3 * tan_x) as f32,
            lim_x_neg: (k.cx / k.fx + 0.3 * tan_x) as f32,
            lim_y_pos: ((h - k.cy) / k.fy + 0.3 * tan_y) as f32,
            lim_y_neg: (k.cy / k.fy + 0.3 * tan_y) as f32,
        })
    }
}
