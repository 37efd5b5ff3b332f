//! A small hand-built model for the tests: a base slab, a lid on a
//! revolute screw and a drawer on a prismatic screw, a few Gaussians each.

use glam::DVec3;
use screwsplat_math::{Camera, Intrinsics, Screw};
use screwsplat_model::{JointAngles, Model, PartGaussians, ScrewPrimitive, Screws};

/// The lid's hinge: an oblique axis so that no coordinate is special.
pub fn hinge() -> Screw {
    Screw::revolute(DVec3::new(0.2, 1.0, 0.1), DVec3::new(0.05, -0.02, 0.03))
}

/// The drawer's slide.
pub fn slide() -> Screw {
    Screw::prismatic(DVec3::new(1.0, 0.2, -0.1))
}

/// 3 parts of 18 Gaussians each, SH degree 3 with every band non-zero,
/// two configurations (all zero, then lid at 0.8 rad and drawer at 0.06).
pub fn test_model() -> Model {
    let mut g = PartGaussians::empty(16, 3);
    let mut n = 0;
    for part in 0..3usize {
        let centre = [[0.0, 0.0, -0.03], [0.0, 0.0, 0.05], [0.06, 0.0, -0.06]][part];
        for ix in 0..3 {
            for iy in 0..3 {
                for iz in 0..2 {
                    let p = [
                        centre[0] + 0.03 * (ix as f32 - 1.0),
                        centre[1] + 0.03 * (iy as f32 - 1.0),
                        centre[2] + 0.02 * iz as f32,
                    ];
                    let sh: Vec<f32> = (0..48)
                        .map(|k| (((n * 7 + k * 13) % 23) as f32 - 11.0) * 0.02)
                        .collect();
                    let mut logits = [0.0f32; 3];
                    logits[part] = 5.0;
                    let q = [0.9, 0.1 * ix as f32, -0.2, 0.05 * iy as f32];
                    g.push(p, q, [-3.9, -4.1, -4.4], 2.0, &sh, &logits);
                    n += 1;
                }
            }
        }
    }
    let screws = Screws {
        items: vec![
            ScrewPrimitive::new(hinge(), 0.9),
            ScrewPrimitive::new(slide(), 0.8),
        ],
    };
    let mut angles = JointAngles::new(2, &screws.kinds());
    angles.set_angle(1, 0, 0.8);
    angles.set_angle(1, 1, 0.06);
    Model {
        gaussians: g,
        screws,
        angles,
        sh_degree: 3,
        min_confidence: screwsplat_model::ACTIVE_CONFIDENCE,
    }
}

/// A 64x48 camera looking at the object from above and aside.
pub fn test_camera() -> Camera {
    Camera::look_at(
        Intrinsics {
            fx: 70.0,
            fy: 70.0,
            cx: 32.0,
            cy: 24.0,
            width: 64,
            height: 48,
        },
        DVec3::new(0.35, 0.25, 0.25),
        DVec3::ZERO,
        DVec3::Z,
    )
}

/// Largest absolute difference.
pub fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

/// Index of the largest value (the first of ties).
pub fn argmax(v: &[f32]) -> usize {
    let mut best = 0;
    for (i, x) in v.iter().enumerate() {
        if *x > v[best] {
            best = i;
        }
    }
    best
}
