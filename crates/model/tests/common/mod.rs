//! Shared helpers of the integration tests: small random models.
#![allow(dead_code)]

use glam::DVec3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use screwsplat_math::{JointKind, Screw};
use screwsplat_model::{JointAngles, PartGaussians, ScrewPrimitive, Screws};

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// Random Gaussians in `[-extent, extent]^3` with moderate scales and
/// opacities.
pub fn gaussians(
    r: &mut ChaCha8Rng,
    n: usize,
    sh_coeffs: usize,
    n_parts: usize,
    extent: f32,
) -> PartGaussians {
    let mut g = PartGaussians::empty(sh_coeffs, n_parts);
    for _ in 0..n {
        let mean = [0, 1, 2].map(|_| r.random_range(-extent..extent));
        let quat = [0, 1, 2, 3].map(|_| r.random_range(-1.0f32..1.0));
        let ls = [0, 1, 2].map(|_| r.random_range(0.03f32.ln()..0.08f32.ln()));
        let logit = r.random_range(-0.5f32..2.0);
        let sh: Vec<f32> = (0..sh_coeffs * 3)
            .map(|k| {
                if k < 3 {
                    r.random_range(-0.8..0.8)
                } else {
                    r.random_range(-0.3..0.3)
                }
            })
            .collect();
        let parts: Vec<f32> = (0..n_parts).map(|_| r.random_range(-1.0..1.0)).collect();
        g.push(mean, quat, ls, logit, &sh, &parts);
    }
    g
}

/// Four screws: an active revolute, an active prismatic, an inactive
/// revolute (confidence 0.05) and a prismatic with fixed confidence. The raw
/// directions are not unit and the revolute point is not the axis point
/// nearest the origin, so gradients see the whole raw-to-unit map.
pub fn four_screws() -> Screws {
    let raw = |mut p: ScrewPrimitive, scale: f64, along: f64| {
        let d = DVec3::from_array(p.dir);
        if p.kind == JointKind::Revolute {
            p.point = (DVec3::from_array(p.point) + d * along).to_array();
        }
        p.dir = (d * scale).to_array();
        p
    };
    Screws {
        items: vec![
            raw(
                ScrewPrimitive::new(
                    Screw::revolute(DVec3::new(0.3, -0.5, 0.8), DVec3::new(0.1, 0.2, -0.1)),
                    0.8,
                ),
                0.6,
                0.25,
            ),
            raw(
                ScrewPrimitive::new(Screw::prismatic(DVec3::new(-0.2, 0.9, 0.3)), 0.6),
                1.7,
                0.0,
            ),
            ScrewPrimitive::new(Screw::revolute(DVec3::X, DVec3::ZERO), 0.05),
            raw(
                ScrewPrimitive::fixed(Screw::prismatic(DVec3::new(0.5, 0.1, -0.7))),
                0.4,
                0.0,
            ),
        ],
    }
}

/// Two configurations; configuration 1 has non-trivial angles.
pub fn angles_for(screws: &Screws, values: &[f64]) -> JointAngles {
    let mut a = JointAngles::for_screws(2, screws);
    for (j, &v) in values.iter().enumerate() {
        a.set_angle(1, j, v);
    }
    a
}
