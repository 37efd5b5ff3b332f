//! Splitting a screw that carries two parts, at the pruning step.
//!
//! Folding removes screws the images do not need; the converse failure is
//! one screw carrying two parts that move differently, such as two drawers
//! side by side that a single slide took over early in training. Such a
//! screw can only show both drawers at a compromise value, wrong for each.
//! So each screw's part is cut in two by position, the second half is
//! given a copy of the screw, and both halves' values are searched in
//! every configuration. The split stays when it lowers the image loss by
//! more than a set fraction against the unsplit screw with its values
//! searched the same way, so that a better value alone does not count. A
//! part that is one rigid body gains nothing, because both halves want the
//! same values.
//!
//! The gain of a right split shrinks with the number of parts in view: on
//! the six-drawer dresser, splitting the two middle drawers apart lowered
//! the loss by 9 %, less than the 15 % fold tolerance. Splits therefore run
//! after the fold search, which does not see them, and each split screw's
//! fold cost is its split's gain, so a joint that only a split showed is
//! flagged weak.

use crate::fold::{FoldViews, search_value};
use screwsplat_model::{Model, ReplicateOptions};
use screwsplat_render::{RasterConfig, RenderError};
use serde::{Deserialize, Serialize};

/// Fewest Gaussians of a part for a split to be tried, and fewest in
/// either half.
const MIN_HALF: usize = 40;
/// Lloyd iterations of the two-means cut.
const CUT_ITERATIONS: usize = 16;

/// One split that was applied.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SplitDecision {
    /// Index of the screw that was split.
    pub screw: usize,
    /// Index of the copy that took the second half.
    pub copy: usize,
    /// Gaussians that went to the copy.
    pub moved: usize,
    /// Loss before the split.
    pub loss_before: f64,
    /// Loss after it, with both halves' values searched.
    pub loss_after: f64,
    /// Relative loss decrease over the unsplit screw with its own values
    /// searched the same way: what folding the copy back would cost.
    pub gain: f64,
}

/// Cuts the Gaussians of part `j + 1` (those whose dominant part it is) in
/// two by a two-means clustering of their canonical centres, started from
/// the extremes along the direction of largest spread. Returns the second
/// half's membership flags, or `None` when either half would be too small.
fn cut_part(model: &Model, j: usize) -> Option<Vec<bool>> {
    let p = j + 1;
    let idx: Vec<usize> = (0..model.gaussians.len())
        .filter(|&i| model.dominant_part(i) == p)
        .collect();
    if idx.len() < 2 * MIN_HALF {
        return None;
    }
    let pts: Vec<glam::DVec3> = idx
        .iter()
        .map(|&i| {
            let m = model.gaussians.means[i];
            glam::DVec3::new(m[0] as f64, m[1] as f64, m[2] as f64)
        })
        .collect();
    let n = pts.len() as f64;
    let mean = pts.iter().copied().sum::<glam::DVec3>() / n;
    let mut cov = glam::DMat3::ZERO;
    for q in &pts {
        let d = *q - mean;
        cov += glam::DMat3::from_cols(d * d.x, d * d.y, d * d.z);
    }
    // Power iteration from a fixed start: the direction of largest spread.
    let mut dir = glam::DVec3::new(1.0, 0.7, 0.3).normalize();
    for _ in 0..50 {
        dir = (cov * dir).try_normalize()?;
    }
    let proj = |q: &glam::DVec3| (*q - mean).dot(dir);
    let lo = pts
        .iter()
        .copied()
        .min_by(|a, b| proj(a).total_cmp(&proj(b)))?;
    let hi = pts
        .iter()
        .copied()
        .max_by(|a, b| proj(a).total_cmp(&proj(b)))?;
    let mut centres = [lo, hi];
    let mut second = vec![false; pts.len()];
    for _ in 0..CUT_ITERATIONS {
        for (s, q) in second.iter_mut().zip(&pts) {
            *s = q.distance_squared(centres[1]) < q.distance_squared(centres[0]);
        }
        let mut sums = [glam::DVec3::ZERO; 2];
        let mut counts = [0usize; 2];
        for (s, q) in second.iter().zip(&pts) {
            sums[*s as usize] += *q;
            counts[*s as usize] += 1;
        }
        if counts.contains(&0) {
            return None;
        }
        centres = [sums[0] / counts[0] as f64, sums[1] / counts[1] as f64];
    }
    let moved = second.iter().filter(|&&s| s).count();
    if moved < MIN_HALF || pts.len() - moved < MIN_HALF {
        return None;
    }
    let mut members = vec![false; model.gaussians.len()];
    for (&i, &s) in idx.iter().zip(&second) {
        members[i] = s;
    }
    Some(members)
}

/// Splits every screw whose part the images show moving as two, until no
/// split lowers the loss on `views` by more than `min_gain` (relative);
/// both halves of a split are tried again. At most `max_screws` screws are
/// left. Screws with a fixed confidence (ScrewSpawn) are never split.
pub fn split_merged(
    model: &mut Model,
    views: &FoldViews<'_>,
    raster: &RasterConfig,
    ropts: &ReplicateOptions,
    min_gain: f64,
    lambda: f32,
    max_screws: usize,
) -> Result<Vec<SplitDecision>, RenderError> {
    let mut out = Vec::new();
    if views.is_empty() {
        return Ok(out);
    }
    let mut before = views.loss(model, raster, ropts, lambda)?;
    let mut todo: Vec<usize> = (0..model.screws.len()).rev().collect();
    while let Some(j) = todo.pop() {
        if model.screws.len() >= max_screws {
            break;
        }
        if model.screws.items[j].fixed_confidence {
            continue;
        }
        let Some(members) = cut_part(model, j) else {
            continue;
        };
        let mut whole = model.clone();
        for k in 0..whole.n_configs() {
            search_value(&mut whole, k, j, views, raster, ropts, lambda)?;
        }
        let reference = views.loss(&whole, raster, ropts, lambda)?.min(before);
        let mut trial = model.clone();
        let Some(copy) = trial.split_screw(j, &members) else {
            continue;
        };
        for k in 0..trial.n_configs() {
            search_value(&mut trial, k, copy, views, raster, ropts, lambda)?;
            search_value(&mut trial, k, j, views, raster, ropts, lambda)?;
        }
        let after = views.loss(&trial, raster, ropts, lambda)?;
        let gain = reference / after.max(1e-12) - 1.0;
        if gain > min_gain {
            out.push(SplitDecision {
                screw: j,
                copy,
                moved: members.iter().filter(|&&m| m).count(),
                loss_before: before,
                loss_after: after,
                gain,
            });
            *model = trial;
            before = after;
            todo.push(copy);
            todo.push(j);
        }
    }
    Ok(out)
}
