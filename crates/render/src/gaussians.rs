//! Rasterizer inputs and outputs in structure-of-arrays layout.

use crate::error::RenderError;
use rayon::prelude::*;

/// Number of SH coefficients per colour channel for a degree (0..=3).
pub const fn sh_coeffs_for_degree(degree: u32) -> usize {
    ((degree + 1) * (degree + 1)) as usize
}

/// Group label of every Gaussian, for the per-label weight images.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Labels {
    /// Label of each Gaussian, each below `count`.
    pub ids: Vec<u16>,
    /// Number of labels, i.e. of weight images rendered.
    pub count: usize,
}

/// A set of 3D Gaussians, one entry per Gaussian in every tensor.
///
/// Parameters are stored raw, as an optimiser sees them:
/// - `quats` are `(w, x, y, z)` and need not be unit; the rasterizer
///   normalises them and differentiates through the normalisation.
/// - `log_scales` are natural logarithms of the standard deviations along the
///   Gaussian's local axes.
/// - `opacity_logits` pass through a sigmoid; the optional `opacity_scale`
///   multiplies the result (`alpha = sigmoid(logit) * scale`), which is how
///   replicated part copies carry their part probability and screw confidence.
/// - `sh` is laid out `[gaussian][coefficient][channel]`, `sh_coeffs`
///   coefficients per channel (1, 4, 9 or 16, in the 3DGS order), of which the
///   first `(sh_degree + 1)^2` are evaluated. Colour is
///   `max(SH(d) + 0.5, 0)` as in 3DGS and gsplat.
/// - `sh_frame`, when present, holds per Gaussian a row-major rotation `R_i`
///   (local to world); the world view direction `d` is evaluated as
///   `R_i^T d`, so view-dependent colour follows a moved part. No gradient
///   flows into it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Gaussians {
    /// Centres in world coordinates.
    pub means: Vec<[f32; 3]>,
    /// Rotations as `(w, x, y, z)` quaternions, not necessarily unit.
    pub quats: Vec<[f32; 4]>,
    /// Log standard deviations along the local axes.
    pub log_scales: Vec<[f32; 3]>,
    /// Opacity before the sigmoid.
    pub opacity_logits: Vec<f32>,
    /// SH coefficients, `[gaussian][coefficient][channel]`.
    pub sh: Vec<f32>,
    /// Stored SH coefficients per channel (1, 4, 9 or 16).
    pub sh_coeffs: usize,
    /// Active SH degree (0..=3); needs `(sh_degree+1)^2 <= sh_coeffs`.
    pub sh_degree: u32,
    /// Optional non-negative opacity multiplier per Gaussian.
    pub opacity_scale: Option<Vec<f32>>,
    /// Optional row-major rotation per Gaussian for the SH view direction.
    pub sh_frame: Option<Vec<[f32; 9]>>,
    /// Optional group labels for per-label weight images.
    pub labels: Option<Labels>,
}

impl Gaussians {
    /// An empty set storing `sh_coeffs` SH coefficients per channel, with all
    /// of them active.
    pub fn empty(sh_degree: u32) -> Self {
        Self {
            sh_coeffs: sh_coeffs_for_degree(sh_degree),
            sh_degree,
            ..Self::default()
        }
    }

    /// Number of Gaussians.
    pub fn len(&self) -> usize {
        self.means.len()
    }

    /// Whether there are no Gaussians.
    pub fn is_empty(&self) -> bool {
        self.means.is_empty()
    }

    /// Appends one Gaussian; `sh` must hold `sh_coeffs * 3` values.
    pub fn push(
        &mut self,
        mean: [f32; 3],
        quat: [f32; 4],
        log_scale: [f32; 3],
        opacity_logit: f32,
        sh: &[f32],
    ) {
        assert_eq!(sh.len(), self.sh_coeffs * 3, "SH coefficient count");
        self.means.push(mean);
        self.quats.push(quat);
        self.log_scales.push(log_scale);
        self.opacity_logits.push(opacity_logit);
        self.sh.extend_from_slice(sh);
    }

    /// [`Gaussians::validate`] without the SH finiteness scan (the forward
    /// pass does that while it reads the coefficients anyway).
    pub(crate) fn validate_except_sh(&self) -> Result<(), RenderError> {
        let n = self.len();
        let len = |tensor, got| {
            if got == n {
                Ok(())
            } else {
                Err(RenderError::LengthMismatch {
                    tensor,
                    expected: n,
                    got,
                })
            }
        };
        len("quats", self.quats.len())?;
        len("log_scales", self.log_scales.len())?;
        len("opacity_logits", self.opacity_logits.len())?;
        if ![1, 4, 9, 16].contains(&self.sh_coeffs) {
            return Err(RenderError::InvalidSh(format!(
                "sh_coeffs must be 1, 4, 9 or 16, not {}",
                self.sh_coeffs
            )));
        }
        if self.sh_degree > 3 || sh_coeffs_for_degree(self.sh_degree) > self.sh_coeffs {
            return Err(RenderError::InvalidSh(format!(
                "active degree {} needs more than the {} stored coefficients",
                self.sh_degree, self.sh_coeffs
            )));
        }
        if self.sh.len() != n * self.sh_coeffs * 3 {
            return Err(RenderError::LengthMismatch {
                tensor: "sh",
                expected: n * self.sh_coeffs * 3,
                got: self.sh.len(),
            });
        }
        let finite = |tensor, bad: Option<usize>| match bad {
            Some(index) => Err(RenderError::NonFinite { tensor, index }),
            None => Ok(()),
        };
        finite(
            "means",
            first_bad(&self.means, |v| v.iter().all(|x| x.is_finite())),
        )?;
        finite(
            "quats",
            first_bad(&self.quats, |v| v.iter().all(|x| x.is_finite())),
        )?;
        finite(
            "log_scales",
            first_bad(&self.log_scales, |v| v.iter().all(|x| x.is_finite())),
        )?;
        finite(
            "opacity_logits",
            first_bad(&self.opacity_logits, |x| x.is_finite()),
        )?;
        if let Some(index) = first_bad(&self.quats, |q| {
            q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3] > 1e-20
        }) {
            return Err(RenderError::ZeroQuaternion { index });
        }
        if let Some(s) = &self.opacity_scale {
            len("opacity_scale", s.len())?;
            finite("opacity_scale", first_bad(s, |x| x.is_finite()))?;
            if let Some(index) = first_bad(s, |&x| x >= 0.0) {
                return Err(RenderError::NegativeOpacityScale {
                    index,
                    value: s[index],
                });
            }
        }
        if let Some(f) = &self.sh_frame {
            len("sh_frame", f.len())?;
            finite(
                "sh_frame",
                first_bad(f, |v| v.iter().all(|x| x.is_finite())),
            )?;
        }
        if let Some(l) = &self.labels {
            len("labels", l.ids.len())?;
            if let Some(index) = first_bad(&l.ids, |&x| (x as usize) < l.count) {
                return Err(RenderError::LabelOutOfRange {
                    index,
                    label: l.ids[index],
                    count: l.count,
                });
            }
        }
        Ok(())
    }

    /// Checks shapes and finiteness in one cheap pass. Errors name the tensor
    /// and the first bad Gaussian; tensors are checked in field order, with
    /// the SH coefficients last.
    pub fn validate(&self) -> Result<(), RenderError> {
        self.validate_except_sh()?;
        let stride = self.sh_coeffs * 3;
        match first_bad(&self.sh, |x| x.is_finite()) {
            Some(i) => Err(RenderError::NonFinite {
                tensor: "sh",
                index: i / stride,
            }),
            None => Ok(()),
        }
    }
}

/// First index failing `ok`, searched in parallel (the check runs on every
/// render, over tens of megabytes).
fn first_bad<T: Sync>(v: &[T], ok: impl Fn(&T) -> bool + Sync + Send) -> Option<usize> {
    // Whole chunks in parallel (per-item parallel search is slow), then the
    // exact index within the first bad chunk.
    const CHUNK: usize = 1 << 14;
    // A fold without early exit vectorises; bad values are the rare case.
    let c = v
        .par_chunks(CHUNK)
        .position_first(|c| !c.iter().fold(true, |a, x| a & ok(x)))?;
    let start = c * CHUNK;
    v[start..].iter().position(|x| !ok(x)).map(|i| start + i)
}

/// Gradients of a scalar loss with respect to every Gaussian parameter, in
/// the layout of [`Gaussians`]. Culled Gaussians get zeros.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Gradients {
    /// dL/d(means).
    pub means: Vec<[f32; 3]>,
    /// dL/d(quats), through the normalisation.
    pub quats: Vec<[f32; 4]>,
    /// dL/d(log_scales).
    pub log_scales: Vec<[f32; 3]>,
    /// dL/d(opacity_logits).
    pub opacity_logits: Vec<f32>,
    /// dL/d(opacity_scale); evaluated at 1 where no multiplier is given.
    pub opacity_scale: Vec<f32>,
    /// dL/d(sh), same layout as the input; inactive coefficients get zeros.
    pub sh: Vec<f32>,
    /// Norm of dL/d(projected centre) per Gaussian, in 3DGS's NDC units:
    /// the pixel-space gradient `(gx, gy)` scaled to `(gx * W/2, gy * H/2)`
    /// before taking the norm, exactly what 3DGS (and gsplat's default
    /// strategy) accumulates, so its densification threshold 0.0006 applies
    /// unchanged to the mean over the views in which a Gaussian was visible.
    pub grad2d_norm: Vec<f32>,
    /// dL/d(projected centre) in pixels, per Gaussian.
    pub mean2d: Vec<[f32; 2]>,
}

impl Gradients {
    /// Resizes every tensor for `n` Gaussians with `sh_coeffs` coefficients,
    /// keeping (not clearing) existing values.
    pub fn resize(&mut self, n: usize, sh_coeffs: usize) {
        self.means.resize(n, [0.0; 3]);
        self.quats.resize(n, [0.0; 4]);
        self.log_scales.resize(n, [0.0; 3]);
        self.opacity_logits.resize(n, 0.0);
        self.opacity_scale.resize(n, 0.0);
        self.sh.resize(n * sh_coeffs * 3, 0.0);
        self.grad2d_norm.resize(n, 0.0);
        self.mean2d.resize(n, [0.0; 2]);
    }

    /// Zero gradients for `n` Gaussians with `sh_coeffs` coefficients each.
    pub fn zeros(n: usize, sh_coeffs: usize) -> Self {
        Self {
            means: vec![[0.0; 3]; n],
            quats: vec![[0.0; 4]; n],
            log_scales: vec![[0.0; 3]; n],
            opacity_logits: vec![0.0; n],
            opacity_scale: vec![0.0; n],
            sh: vec![0.0; n * sh_coeffs * 3],
            grad2d_norm: vec![0.0; n],
            mean2d: vec![[0.0; 2]; n],
        }
    }
}
