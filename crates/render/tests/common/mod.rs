//! Shared helpers of the integration tests: random scenes and cameras.
#![allow(dead_code)]

use glam::DVec3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use screwsplat_math::{Camera, Intrinsics};
use screwsplat_render::{Gaussians, RasterConfig};

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// A camera at distance ~2 looking at the origin.
pub fn camera(width: u32, height: u32, eye: DVec3) -> Camera {
    let f = 1.2 * width as f64;
    Camera::look_at(
        Intrinsics {
            fx: f,
            fy: f * 1.05,
            cx: width as f64 * 0.52,
            cy: height as f64 * 0.47,
            width,
            height,
        },
        eye,
        DVec3::ZERO,
        DVec3::Z,
    )
}

pub fn default_camera(width: u32, height: u32) -> Camera {
    camera(width, height, DVec3::new(1.6, 0.9, 0.8))
}

pub struct SceneSpec {
    pub n: usize,
    pub extent: f32,
    pub log_scale: (f32, f32),
    pub logit: (f32, f32),
    pub sh_degree: u32,
    pub opacity_scale: bool,
    pub sh_frame: bool,
}

impl Default for SceneSpec {
    fn default() -> Self {
        Self {
            n: 150,
            extent: 0.35,
            log_scale: (0.02f32.ln(), 0.09f32.ln()),
            logit: (-1.0, 2.0),
            sh_degree: 3,
            opacity_scale: false,
            sh_frame: false,
        }
    }
}

fn random_rotation(r: &mut ChaCha8Rng) -> [f32; 9] {
    let q = glam::Quat::from_xyzw(
        r.random_range(-1.0..1.0),
        r.random_range(-1.0..1.0),
        r.random_range(-1.0..1.0),
        r.random_range(-1.0..1.0),
    )
    .normalize();
    let m = glam::Mat3::from_quat(q).transpose(); // rows
    m.to_cols_array()
}

pub fn scene(seed: u64, spec: &SceneSpec) -> Gaussians {
    let mut r = rng(seed);
    let mut g = Gaussians::empty(spec.sh_degree);
    let nc = g.sh_coeffs;
    for _ in 0..spec.n {
        let e = spec.extent;
        let mean = [0, 1, 2].map(|_| r.random_range(-e..e));
        let quat = [0, 1, 2, 3].map(|_| r.random_range(-1.0f32..1.0));
        let ls = [0, 1, 2].map(|_| r.random_range(spec.log_scale.0..spec.log_scale.1));
        let logit = r.random_range(spec.logit.0..spec.logit.1);
        let mut sh = vec![0.0f32; nc * 3];
        for (k, v) in sh.iter_mut().enumerate() {
            *v = if k < 3 {
                r.random_range(-0.8..1.2)
            } else {
                r.random_range(-0.3..0.3)
            };
        }
        g.push(mean, quat, ls, logit, &sh);
    }
    if spec.opacity_scale {
        g.opacity_scale = Some((0..spec.n).map(|_| r.random_range(0.2..1.0)).collect());
    }
    if spec.sh_frame {
        g.sh_frame = Some((0..spec.n).map(|_| random_rotation(&mut r)).collect());
    }
    g
}

/// Settings with no hard cut-off: every Gaussian reaches every pixel and
/// nothing is skipped, so the image is smooth in every parameter.
pub fn smooth_config() -> RasterConfig {
    RasterConfig {
        alpha_min: 0.0,
        max_extent_sigma: 1e3,
        transmittance_min: 0.0,
        background: [0.2, 0.5, 0.9],
        ..RasterConfig::default()
    }
}
