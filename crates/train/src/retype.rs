//! Retyping a hinge that moves its part as a slide, at the pruning step.
//!
//! A revolute screw whose axis lies far from its part turns the part
//! through small angles about a distant line, which moves it almost in a
//! straight line: on a Blender cabinet, a hinge 39 cm below a drawer
//! carried the drawer. The fold search never changes a screw's type. So
//! each hinge whose axis is far from its part, compared with the part's
//! size, is tried as a slide along the part's mean displacement, with its
//! values searched in every configuration, and becomes that slide when the
//! images are explained at least as well: of two motions that explain the
//! images equally, the slide is the simpler. A real hinge turns its part
//! about a line at or inside it, so it is never tried.

use crate::fold::{FoldViews, search_value};
use screwsplat_math::{JointKind, Screw};
use screwsplat_model::{Model, ReplicateOptions, ScrewPrimitive};
use screwsplat_render::{RasterConfig, RenderError};
use serde::{Deserialize, Serialize};

/// A hinge is tried as a slide when its axis line is at least this many
/// times the part's RMS radius from the part's centre.
pub const SLIDE_LEVER: f64 = 3.0;
/// Fewest Gaussians of a part for its hinge to be tried.
const MIN_PART: usize = 20;

/// One hinge that became a slide.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RetypeDecision {
    /// Index of the screw.
    pub screw: usize,
    /// Distance of the hinge's axis from the part's centre over the part's
    /// RMS radius.
    pub lever: f64,
    /// Fold-view loss with the hinge.
    pub loss_before: f64,
    /// Fold-view loss with the slide, its values searched.
    pub loss_after: f64,
}

/// The centre and RMS radius of the Gaussians of part `j + 1`, if it has
/// enough of them.
fn part_extent(model: &Model, j: usize) -> Option<(glam::DVec3, f64)> {
    let pts: Vec<glam::DVec3> = (0..model.gaussians.len())
        .filter(|&i| model.dominant_part(i) == j + 1)
        .map(|i| {
            let m = model.gaussians.means[i];
            glam::DVec3::new(m[0] as f64, m[1] as f64, m[2] as f64)
        })
        .collect();
    if pts.len() < MIN_PART {
        return None;
    }
    let n = pts.len() as f64;
    let centre = pts.iter().copied().sum::<glam::DVec3>() / n;
    let rms = (pts.iter().map(|p| p.distance_squared(centre)).sum::<f64>() / n).sqrt();
    Some((centre, rms))
}

/// The slide that moves `centre` as hinge `screw` does at `angles`: along
/// the largest of its displacements, valued by each displacement's
/// component along it. `None` when the hinge barely moves the centre.
fn slide_for(screw: &Screw, centre: glam::DVec3, angles: &[f64]) -> Option<(Screw, Vec<f64>)> {
    let moves: Vec<glam::DVec3> = angles
        .iter()
        .map(|&a| screw.exp(a).transform_point(centre) - centre)
        .collect();
    let far = moves
        .iter()
        .copied()
        .max_by(|a, b| a.length_squared().total_cmp(&b.length_squared()))?;
    let dir = far.try_normalize()?;
    Some((
        Screw::prismatic(dir),
        moves.iter().map(|m| m.dot(dir)).collect(),
    ))
}

/// Turns every hinge of `model` whose part the images show moving as a
/// slide into that slide (see the module documentation).
pub fn retype_slides(
    model: &mut Model,
    views: &FoldViews<'_>,
    raster: &RasterConfig,
    ropts: &ReplicateOptions,
    lambda: f32,
) -> Result<Vec<RetypeDecision>, RenderError> {
    let mut out = Vec::new();
    if views.is_empty() {
        return Ok(out);
    }
    let mut before = views.loss(model, raster, ropts, lambda)?;
    for j in 0..model.screws.len() {
        let item = model.screws.items[j];
        if item.kind != JointKind::Revolute || item.fixed_confidence {
            continue;
        }
        let Some((centre, rms)) = part_extent(model, j) else {
            continue;
        };
        let screw = item.screw();
        let lever = screw.point_nearest(centre).distance(centre) / rms.max(1e-9);
        if lever < SLIDE_LEVER {
            continue;
        }
        let angles: Vec<f64> = (0..model.n_configs())
            .map(|k| model.angles.angle(k, j))
            .collect();
        let Some((slide, values)) = slide_for(&screw, centre, &angles) else {
            continue;
        };
        let mut trial = model.clone();
        if !trial.retype_screw(j, ScrewPrimitive::new(slide, 0.5), &values) {
            continue;
        }
        for k in 0..trial.n_configs() {
            search_value(&mut trial, k, j, views, raster, ropts, lambda)?;
        }
        let after = views.loss(&trial, raster, ropts, lambda)?;
        if after <= before {
            out.push(RetypeDecision {
                screw: j,
                lever,
                loss_before: before,
                loss_after: after,
            });
            *model = trial;
            before = after;
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    #[test]
    fn a_far_hinge_becomes_the_slide_that_moves_the_centre_alike() {
        let hinge = Screw::revolute(DVec3::Y, DVec3::new(0.0, 0.0, -1.0));
        let centre = DVec3::ZERO;
        let angles = [0.0, 0.01, -0.02];
        let (slide, values) = slide_for(&hinge, centre, &angles).unwrap();
        assert_eq!(slide.kind, JointKind::Prismatic);
        for (&a, &v) in angles.iter().zip(&values) {
            let by_hinge = hinge.exp(a).transform_point(centre);
            let by_slide = slide.exp(v).transform_point(centre);
            // The arcs bend away from the chord by a few per cent of their
            // length at these angles.
            let along = by_hinge.distance(centre);
            assert!(by_hinge.distance(by_slide) <= 0.03 * along + 1e-12, "{a}");
        }
        assert!((slide.direction().x.abs() - 1.0).abs() < 1e-3, "{slide:?}");
        assert!(slide_for(&hinge, centre, &[0.0, 0.0]).is_none());
    }
}
