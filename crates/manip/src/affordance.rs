//! The affordance point of a moving part (paper Appendix B.3): where the
//! gripper's tip meets the part.
//!
//! - Revolute: the points in the top 10 % by distance from the axis line
//!   (a door's or lid's free edge, where the lever arm is longest).
//! - Prismatic: the points in the 20 % nearest the robot base along the axis
//!   (a drawer's front). "Nearest along the axis" is read as: orient the axis
//!   direction from the part's centroid towards the base, and take the points
//!   with the largest coordinate along it, i.e. the slab of the part facing
//!   the robot. Unlike `|(p - base) . d|` this does not pick an interior slab
//!   when the base stands beside the part rather than in front of it. If the
//!   base lies exactly in the plane through the centroid perpendicular to the
//!   axis, the screw's own direction is used.
//!
//! The affordance point is the mean of the selected points. Counts are
//! `ceil(fraction * n)`, at least one; ties keep the input order, so the
//! result is deterministic.

use glam::DVec3;
use screwsplat_math::{JointKind, Screw};
use serde::{Deserialize, Serialize};

/// Share of points, in percent, kept for a revolute part.
pub const REVOLUTE_PERCENT: usize = 10;

/// Share of points, in percent, kept for a prismatic part.
pub const PRISMATIC_PERCENT: usize = 20;

/// Why no affordance point can be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AffordanceError {
    /// The part has no points.
    #[error("the part has no points")]
    NoPoints,
    /// A point has NaN or infinite coordinates.
    #[error("point {index} is not finite: {point:?}")]
    NonFinitePoint {
        /// Index of the bad point.
        index: usize,
        /// Its coordinates.
        point: [f64; 3],
    },
    /// The screw is unusable.
    #[error("invalid screw: {0}")]
    BadScrew(String),
    /// The robot base position is not finite.
    #[error("robot base position {0:?} is not finite")]
    NonFiniteBase([f64; 3]),
}

/// An affordance point and the points that made it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Affordance {
    /// Mean of the selected points.
    pub point: DVec3,
    /// Indices of the selected points, best first.
    pub selected: Vec<usize>,
}

/// Checks that `screw` has finite parameters and a usable direction, and
/// returns it projected onto its constraint set.
pub(crate) fn valid_screw(screw: &Screw) -> Result<Screw, String> {
    if !(screw.w.is_finite() && screw.v.is_finite()) {
        return Err(format!(
            "non-finite parameters w = {:?}, v = {:?}",
            screw.w, screw.v
        ));
    }
    let dir_len = match screw.kind {
        JointKind::Revolute => screw.w.length(),
        JointKind::Prismatic => screw.v.length(),
    };
    if dir_len < 1e-9 {
        return Err(format!("{:?} screw has a zero direction", screw.kind));
    }
    Ok(screw.normalized())
}

/// The affordance point of a part with Gaussian centres `points` moving by
/// `screw`, for a robot whose base stands at `robot_base` (only used for
/// prismatic parts). See the module notes for the rule.
pub fn affordance(
    points: &[DVec3],
    screw: &Screw,
    robot_base: DVec3,
) -> Result<Affordance, AffordanceError> {
    if points.is_empty() {
        return Err(AffordanceError::NoPoints);
    }
    if let Some(index) = points.iter().position(|p| !p.is_finite()) {
        return Err(AffordanceError::NonFinitePoint {
            index,
            point: points[index].to_array(),
        });
    }
    let s = valid_screw(screw).map_err(AffordanceError::BadScrew)?;
    let n = points.len();
    // Larger key = more preferred.
    let (keys, percent): (Vec<f64>, usize) = match s.kind {
        JointKind::Revolute => {
            let w = s.w;
            let p0 = w.cross(s.v);
            let keys = points
                .iter()
                .map(|p| {
                    let r = *p - p0;
                    (r - w * r.dot(w)).length()
                })
                .collect();
            (keys, REVOLUTE_PERCENT)
        }
        JointKind::Prismatic => {
            if !robot_base.is_finite() {
                return Err(AffordanceError::NonFiniteBase(robot_base.to_array()));
            }
            let centroid = points.iter().copied().sum::<DVec3>() / n as f64;
            let d = s.v;
            let toward = d.dot(robot_base - centroid);
            let d = if toward < 0.0 { -d } else { d };
            (points.iter().map(|p| p.dot(d)).collect(), PRISMATIC_PERCENT)
        }
    };
    let k = (n * percent).div_ceil(100).clamp(1, n);
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| keys[b].total_cmp(&keys[a]));
    order.truncate(k);
    let point = order.iter().map(|&i| points[i]).sum::<DVec3>() / k as f64;
    Ok(Affordance {
        point,
        selected: order,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn revolute_picks_the_far_edge() {
        // 20 points on a lid along +x from a hinge on the y axis at x = 0.1:
        // distances 0.01..0.20; the top 10 % are the last two.
        let hinge = Screw::revolute(DVec3::Y, DVec3::new(0.1, 0.0, 0.0));
        let pts: Vec<DVec3> = (1..=20)
            .map(|i| DVec3::new(0.1 + 0.01 * i as f64, 0.05 * (i % 3) as f64, 0.0))
            .collect();
        let a = affordance(&pts, &hinge, DVec3::ZERO).unwrap();
        assert_eq!(a.selected, vec![19, 18]);
        // Points 19 and 20 (1-based): x = 0.29, 0.30; y = 0.05 (19 % 3 = 1) and 0.10 (20 % 3 = 2).
        assert!(
            a.point.abs_diff_eq(DVec3::new(0.295, 0.075, 0.0), 1e-12),
            "{:?}",
            a.point
        );
    }

    #[test]
    fn prismatic_picks_the_face_towards_the_base() {
        // A 10 x 3 block along x from 0 to 0.09; the base is at x = -1 so the
        // face at x = 0 (the 20 %: two x-layers of three points) is nearest.
        let pts: Vec<DVec3> = (0..10)
            .flat_map(|i| (0..3).map(move |j| DVec3::new(0.01 * i as f64, 0.1 * j as f64, 0.2)))
            .collect();
        let slide = Screw::prismatic(DVec3::X);
        let a = affordance(&pts, &slide, DVec3::new(-1.0, 5.0, 0.0)).unwrap();
        assert_eq!(a.selected.len(), 6);
        assert!(
            a.point.abs_diff_eq(DVec3::new(0.005, 0.1, 0.2), 1e-12),
            "{:?}",
            a.point
        );
        // The base on the other side picks the other face, whatever the axis sign.
        let b = affordance(
            &pts,
            &Screw::prismatic(-DVec3::X),
            DVec3::new(2.0, 0.0, 0.0),
        )
        .unwrap();
        assert!(
            b.point.abs_diff_eq(DVec3::new(0.085, 0.1, 0.2), 1e-12),
            "{:?}",
            b.point
        );
    }

    #[test]
    fn bad_input_is_an_error() {
        let s = Screw::prismatic(DVec3::X);
        assert_eq!(
            affordance(&[], &s, DVec3::ZERO),
            Err(AffordanceError::NoPoints)
        );
        assert!(matches!(
            affordance(&[DVec3::ZERO, DVec3::NAN], &s, DVec3::ZERO),
            Err(AffordanceError::NonFinitePoint { index: 1, .. })
        ));
        assert!(matches!(
            affordance(&[DVec3::ZERO], &s, DVec3::INFINITY),
            Err(AffordanceError::NonFiniteBase(_))
        ));
        let zero = Screw {
            kind: JointKind::Revolute,
            w: DVec3::ZERO,
            v: DVec3::X,
        };
        assert!(matches!(
            affordance(&[DVec3::ZERO], &zero, DVec3::ZERO),
            Err(AffordanceError::BadScrew(_))
        ));
        // One point is its own affordance.
        let one = affordance(&[DVec3::ONE], &s, DVec3::ZERO).unwrap();
        assert_eq!(one.point, DVec3::ONE);
    }
}
