//! Folding redundant screws at the pruning step.
//!
//! The paper's pruning keeps every screw whose confidence and angle range
//! clear a threshold. With a short schedule, parsimony has less time to push
//! confidences down, and two kinds of extra screw survive: a duplicate of a
//! real joint that holds part of its Gaussians, and a screw carrying a few
//! Gaussians through a small motion. Both are visible as screws the images
//! do not need: folding the screw's Gaussians into a parallel screw of the
//! same type, or into the base, leaves the image loss almost unchanged. A
//! real joint cannot be folded without a large loss increase, because its
//! part moves visibly between configurations.
//!
//! So each screw is tried against every such target on a fixed set of
//! training views, the cheapest fold is applied when its relative loss
//! increase is below a tolerance, and this repeats until no fold is cheap.

use crate::fit::target_rgb;
use screwsplat_data::Dataset;
use screwsplat_model::{FoldTarget, Model, ReplicateOptions, replicate};
use screwsplat_render::{CpuBackend, RasterBackend, RasterConfig, RenderError, ssim};
use serde::{Deserialize, Serialize};

/// Settings of the fold search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FoldConfig {
    /// Largest relative increase of the image loss a fold may cause.
    pub tolerance: f64,
    /// Screws whose axes are further apart than this (degrees) are not
    /// tried as targets of one another.
    pub max_axis_deg: f64,
    /// Weight of D-SSIM in the loss.
    pub lambda_dssim: f32,
}

impl Default for FoldConfig {
    fn default() -> Self {
        Self {
            tolerance: 0.15,
            max_axis_deg: 30.0,
            lambda_dssim: 0.2,
        }
    }
}

/// One fold that was applied.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FoldDecision {
    /// Index of the folded screw at the time of the fold.
    pub screw: usize,
    /// Where its Gaussians went (indices at the time of the fold).
    pub target: FoldTarget,
    /// Loss before the fold.
    pub loss_before: f64,
    /// Loss after the fold.
    pub loss_after: f64,
}

/// The measured views with their targets composited over white.
pub struct FoldViews<'a> {
    dataset: &'a Dataset,
    views: Vec<(usize, usize, Vec<f32>)>,
}

impl<'a> FoldViews<'a> {
    /// Up to `per_config` views of every configuration, spread evenly.
    pub fn new(dataset: &'a Dataset, per_config: usize) -> Self {
        let mut views = Vec::new();
        for (ci, c) in dataset.configurations.iter().enumerate() {
            let n = c.frames.len();
            let take = per_config.min(n).max(1);
            for t in 0..take {
                let fi = t * n / take;
                if fi < n {
                    views.push((ci, fi, target_rgb(&c.frames[fi].image)));
                }
            }
        }
        Self { dataset, views }
    }

    /// Number of views.
    pub fn len(&self) -> usize {
        self.views.len()
    }

    /// Whether there are no views.
    pub fn is_empty(&self) -> bool {
        self.views.is_empty()
    }

    /// Mean `(1 - lambda) L1 + lambda (1 - SSIM)` of `model` over the views.
    pub fn loss(
        &self,
        model: &Model,
        raster: &RasterConfig,
        ropts: &ReplicateOptions,
        lambda: f32,
    ) -> Result<f64, RenderError> {
        let mut sum = 0.0;
        for (ci, fi, target) in &self.views {
            let frame = &self.dataset.configurations[*ci].frames[*fi];
            let cam = frame.camera;
            let (w, h) = (
                cam.intrinsics.width as usize,
                cam.intrinsics.height as usize,
            );
            let (gs, _, _) = replicate(&model.gaussians, &model.screws, &model.angles, *ci, ropts);
            let out = CpuBackend.forward(&gs, &cam, raster)?;
            let rgb = &out.images.rgb;
            let l1 = rgb
                .iter()
                .zip(target)
                .map(|(a, b)| (a - b).abs() as f64)
                .sum::<f64>()
                / target.len().max(1) as f64;
            let s = ssim(rgb, target, w, h)? as f64;
            sum += (1.0 - lambda as f64) * l1 + lambda as f64 * (1.0 - s);
        }
        Ok(sum / self.views.len().max(1) as f64)
    }
}

/// The configuration holding screw `j`'s median angle.
fn median_config(model: &Model, j: usize) -> usize {
    let k = model.n_configs();
    let mut order: Vec<usize> = (0..k).collect();
    order.sort_by(|&a, &b| {
        model
            .angles
            .angle(a, j)
            .total_cmp(&model.angles.angle(b, j))
            .then(a.cmp(&b))
    });
    order[(k - 1) / 2]
}

/// Every fold worth trying for screw `j`.
fn candidates(model: &Model, j: usize, max_axis_deg: f64) -> Vec<FoldTarget> {
    let config = median_config(model, j);
    let mut out = vec![FoldTarget::Base { config }];
    let sj = model.screws.screw(j);
    let cos_min = max_axis_deg.to_radians().cos();
    for t in 0..model.screws.len() {
        let s = &model.screws.items[t];
        if t == j || s.kind != model.screws.items[j].kind {
            continue;
        }
        let st = model.screws.screw(t);
        if st.direction().dot(sj.direction()).abs() >= cos_min {
            out.push(FoldTarget::Screw { screw: t, config });
        }
    }
    out
}

/// What [`fold_redundant`] did and measured.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FoldSearch {
    /// Folds applied, in order.
    pub applied: Vec<FoldDecision>,
    /// For every screw left (in its final order), the relative loss
    /// increase of its cheapest fold: how clearly the images need it.
    pub kept_costs: Vec<f64>,
}

/// Folds screws the images do not need, cheapest first, until every fold
/// would raise the loss on `views` by more than `cfg.tolerance` (relative).
/// Screws with a fixed confidence (ScrewSpawn) are never folded.
pub fn fold_redundant(
    model: &mut Model,
    views: &FoldViews<'_>,
    raster: &RasterConfig,
    ropts: &ReplicateOptions,
    cfg: &FoldConfig,
) -> Result<FoldSearch, RenderError> {
    let mut out = FoldSearch::default();
    if views.is_empty() {
        return Ok(out);
    }
    loop {
        let before = views.loss(model, raster, ropts, cfg.lambda_dssim)?;
        let mut best: Option<(f64, usize, FoldTarget, Model)> = None;
        let mut costs = vec![f64::INFINITY; model.screws.len()];
        for (j, cost) in costs.iter_mut().enumerate() {
            if model.screws.items[j].fixed_confidence {
                continue;
            }
            for target in candidates(model, j, cfg.max_axis_deg) {
                let mut trial = model.clone();
                if !trial.fold_screw(j, target) {
                    continue;
                }
                let loss = views.loss(&trial, raster, ropts, cfg.lambda_dssim)?;
                *cost = cost.min(loss / before.max(1e-12) - 1.0);
                if best.as_ref().is_none_or(|b| loss < b.0) {
                    best = Some((loss, j, target, trial));
                }
            }
        }
        match best {
            Some((loss, j, target, trial)) if loss <= before * (1.0 + cfg.tolerance) => {
                out.applied.push(FoldDecision {
                    screw: j,
                    target,
                    loss_before: before,
                    loss_after: loss,
                });
                *model = trial;
            }
            _ => {
                out.kept_costs = costs;
                return Ok(out);
            }
        }
    }
}
