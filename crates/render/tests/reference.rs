//! The fast rasterizer against the brute-force f64 reference.

mod common;

use common::*;
use screwsplat_render::reference::{Gaussians64, render_reference};
use screwsplat_render::{CpuBackend, Gaussians, RasterBackend, RasterConfig};

fn compare(g: &Gaussians, w: u32, h: u32, cfg: &RasterConfig) -> (f64, f64) {
    let cam = default_camera(w, h);
    let fast = CpuBackend.forward(g, &cam, cfg).unwrap();
    let refi = render_reference(&Gaussians64::from(g), &cam, cfg);
    let img = &fast.images;
    let mut worst = 0.0f64;
    for (a, b) in img.rgb.iter().zip(&refi.rgb) {
        worst = worst.max((*a as f64 - b).abs());
    }
    for (a, b) in img.alpha.iter().zip(&refi.alpha) {
        worst = worst.max((*a as f64 - b).abs());
    }
    // Expected depth divides by alpha: compare relatively where alpha matters.
    let mut worst_depth = 0.0f64;
    for i in 0..img.depth.len() {
        if refi.alpha[i] > 0.05 {
            worst_depth =
                worst_depth.max((img.depth[i] as f64 - refi.depth[i]).abs() / refi.depth[i]);
        }
    }
    assert!(fast.stats.visible > 0);
    (worst, worst_depth)
}

#[test]
fn matches_reference_on_random_scenes() {
    for seed in 0..4u64 {
        let spec = SceneSpec {
            n: 120 + 40 * seed as usize,
            opacity_scale: seed % 2 == 1,
            sh_frame: seed >= 2,
            sh_degree: seed as u32 % 4,
            ..SceneSpec::default()
        };
        let g = scene(seed, &spec);
        let cfg = RasterConfig {
            background: [0.1, 0.3 * seed as f32 / 3.0, 1.0],
            ..RasterConfig::default()
        };
        // Widths not a multiple of 16 exercise partial tiles.
        let (d, dd) = compare(&g, 70, 45, &cfg);
        assert!(d < 1e-4, "seed {seed}: max abs difference {d}");
        assert!(dd < 1e-4, "seed {seed}: max relative depth difference {dd}");
    }
}

#[test]
fn matches_reference_with_saturation_and_early_stop() {
    // Dense, opaque Gaussians: alpha clamps at 0.99 and most pixels stop at
    // the transmittance threshold.
    let spec = SceneSpec {
        n: 400,
        extent: 0.25,
        logit: (2.0, 6.0),
        log_scale: (0.03f32.ln(), 0.12f32.ln()),
        ..SceneSpec::default()
    };
    let g = scene(11, &spec);
    let (d, dd) = compare(&g, 64, 48, &RasterConfig::default());
    assert!(d < 1e-4, "max abs difference {d}");
    assert!(dd < 1e-4, "max relative depth difference {dd}");
}

#[test]
fn matches_reference_with_smooth_cutoffs() {
    let g = scene(
        5,
        &SceneSpec {
            n: 40,
            ..SceneSpec::default()
        },
    );
    let (d, _) = compare(&g, 40, 33, &smooth_config());
    assert!(d < 1e-4, "max abs difference {d}");
}

#[test]
fn matches_reference_with_gaussians_off_screen_and_close() {
    // Gaussians near the camera and far outside the field of view exercise
    // the clamped Jacobian and the near plane.
    let mut g = scene(
        7,
        &SceneSpec {
            n: 100,
            extent: 1.2,
            ..SceneSpec::default()
        },
    );
    g.means.push([1.5, 0.85, 0.75]); // right at the camera
    g.quats.push([1.0, 0.0, 0.0, 0.0]);
    g.log_scales.push([-3.0; 3]);
    g.opacity_logits.push(1.0);
    g.sh.extend(std::iter::repeat_n(0.1, g.sh_coeffs * 3));
    let (d, dd) = compare(&g, 48, 48, &RasterConfig::default());
    assert!(d < 1e-4, "max abs difference {d}");
    assert!(dd < 1e-4, "max relative depth difference {dd}");
}
