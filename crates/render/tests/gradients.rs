//! Analytic gradients of the fast path against central finite differences of
//! the f64 reference renderer.

mod common;

use common::*;
use rand::Rng;
use screwsplat_math::Camera;
use screwsplat_render::reference::{Gaussians64, render_reference};
use screwsplat_render::{
    CpuBackend, Gaussians, Gradients, ImageGrads, RasterBackend, RasterConfig,
};

/// Random per-pixel weights defining the scalar `L = sum w . image`.
struct Weights {
    rgb: Vec<f32>,
    alpha: Vec<f32>,
    depth: Vec<f32>,
}

fn weights(seed: u64, w: u32, h: u32) -> Weights {
    let mut r = rng(seed);
    let n = (w * h) as usize;
    Weights {
        rgb: (0..n * 3).map(|_| r.random_range(-1.0..1.0)).collect(),
        alpha: (0..n).map(|_| r.random_range(-1.0..1.0)).collect(),
        depth: (0..n).map(|_| r.random_range(-0.3..0.3)).collect(),
    }
}

fn objective(g: &Gaussians64, cam: &Camera, cfg: &RasterConfig, wts: &Weights) -> f64 {
    let img = render_reference(g, cam, cfg);
    let dot = |a: &[f64], b: &[f32]| a.iter().zip(b).map(|(x, &y)| x * y as f64).sum::<f64>();
    dot(&img.rgb, &wts.rgb) + dot(&img.alpha, &wts.alpha) + dot(&img.depth, &wts.depth)
}

fn analytic(g: &Gaussians, cam: &Camera, cfg: &RasterConfig, wts: &Weights) -> Gradients {
    let fwd = CpuBackend.forward(g, cam, cfg).unwrap();
    CpuBackend
        .backward(
            g,
            cam,
            cfg,
            &fwd,
            &ImageGrads {
                rgb: &wts.rgb,
                alpha: Some(&wts.alpha),
                depth: Some(&wts.depth),
            },
        )
        .unwrap()
}

/// Compares every scalar of one tensor; `get` addresses a scalar of the f64
/// parameters and `grad` the same scalar's analytic gradient.
struct Checker<'a> {
    g64: Gaussians64,
    cam: &'a Camera,
    cfg: &'a RasterConfig,
    wts: &'a Weights,
    h: f64,
}

impl Checker<'_> {
    fn check(
        &mut self,
        name: &str,
        count: usize,
        get: impl Fn(&mut Gaussians64, usize) -> &mut f64,
        grad: impl Fn(usize) -> f32,
    ) {
        let mut fd = Vec::with_capacity(count);
        for k in 0..count {
            let orig = *get(&mut self.g64, k);
            *get(&mut self.g64, k) = orig + self.h;
            let lp = objective(&self.g64, self.cam, self.cfg, self.wts);
            *get(&mut self.g64, k) = orig - self.h;
            let lm = objective(&self.g64, self.cam, self.cfg, self.wts);
            *get(&mut self.g64, k) = orig;
            fd.push((lp - lm) / (2.0 * self.h));
        }
        let scale = fd.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        assert!(scale > 1e-6, "{name}: gradient is identically zero");
        for (k, &f) in fd.iter().enumerate() {
            let a = grad(k) as f64;
            let err = (a - f).abs();
            assert!(
                err <= 2e-3 * f.abs() + 1e-3 * scale,
                "{name}[{k}]: analytic {a:e} vs finite difference {f:e} (scale {scale:e})"
            );
        }
    }
}

fn check_all(g: &Gaussians, cfg: &RasterConfig, w: u32, h: u32, step: f64, seed: u64) {
    let cam = default_camera(w, h);
    let wts = weights(seed, w, h);
    let ga = analytic(g, &cam, cfg, &wts);
    let mut c = Checker {
        g64: Gaussians64::from(g),
        cam: &cam,
        cfg,
        wts: &wts,
        h: step,
    };
    let n = g.len();
    c.check(
        "means",
        n * 3,
        |g, k| &mut g.means[k / 3][k % 3],
        |k| ga.means[k / 3][k % 3],
    );
    c.check(
        "quats",
        n * 4,
        |g, k| &mut g.quats[k / 4][k % 4],
        |k| ga.quats[k / 4][k % 4],
    );
    c.check(
        "log_scales",
        n * 3,
        |g, k| &mut g.log_scales[k / 3][k % 3],
        |k| ga.log_scales[k / 3][k % 3],
    );
    c.check(
        "opacity_logits",
        n,
        |g, k| &mut g.opacity_logits[k],
        |k| ga.opacity_logits[k],
    );
    if g.opacity_scale.is_some() {
        c.check(
            "opacity_scale",
            n,
            |g, k| &mut g.opacity_scale.as_mut().unwrap()[k],
            |k| ga.opacity_scale[k],
        );
    }
    // Every SH coefficient of every active degree, separately per degree.
    let stride = g.sh_coeffs * 3;
    for deg in 0..=g.sh_degree as usize {
        let (k0, k1) = (deg * deg, (deg + 1) * (deg + 1));
        let per = (k1 - k0) * 3;
        let idx = move |k: usize| (k / per) * stride + k0 * 3 + k % per;
        c.check(
            &format!("sh degree {deg}"),
            n * per,
            |g, k| &mut g.sh[idx(k)],
            |k| ga.sh[idx(k)],
        );
    }
}

#[test]
fn gradients_match_finite_differences_smooth() {
    let spec = SceneSpec {
        n: 6,
        extent: 0.2,
        logit: (-1.0, 1.5),
        opacity_scale: true,
        sh_frame: true,
        ..SceneSpec::default()
    };
    let g = scene(21, &spec);
    check_all(&g, &smooth_config(), 24, 20, 1e-6, 1);
}

#[test]
fn gradients_match_finite_differences_hard_cutoffs() {
    // With gsplat's cut-offs the image is only piecewise smooth; a tiny step
    // keeps the differences away from the jumps on this scene.
    let spec = SceneSpec {
        n: 8,
        extent: 0.2,
        sh_degree: 2,
        ..SceneSpec::default()
    };
    let g = scene(4, &spec);
    let cfg = RasterConfig {
        background: [1.0, 1.0, 1.0],
        ..RasterConfig::default()
    };
    check_all(&g, &cfg, 32, 24, 1e-7, 2);
}

#[test]
fn gradients_with_saturated_alpha_and_clamped_jacobian() {
    // One nearly opaque Gaussian (alpha clamps at its centre) and one far to
    // the side of the view (its Jacobian is clamped) in the smooth setting.
    let spec = SceneSpec {
        n: 4,
        extent: 0.15,
        sh_degree: 1,
        ..SceneSpec::default()
    };
    let mut g = scene(8, &spec);
    // An opacity multiplier above 1 makes alpha clamp over a whole disc.
    g.opacity_logits[0] = 3.0;
    g.opacity_scale = Some(vec![1.5, 1.0, 0.8, 1.0]);
    g.log_scales[0] = [-1.6, -1.5, -1.7];
    let cam = default_camera(24, 20);
    let right = cam.world_to_camera.rotation.row(0);
    let p = (cam.center() * 0.4 + right * 1.2).as_vec3();
    g.means[1] = p.to_array();
    g.log_scales[1] = [-0.9, -1.0, -0.8];
    let fwd = CpuBackend.forward(&g, &cam, &smooth_config()).unwrap();
    assert!(
        fwd.images.alpha.iter().any(|&a| a > 0.985),
        "alpha never clamps"
    );
    check_all(&g, &smooth_config(), 24, 20, 1e-6, 3);
}

#[test]
fn screen_space_gradient_matches_principal_point_shift() {
    // Moving cx shifts every projected centre by the same amount, so
    // dL/dcx = sum over Gaussians of dL/d(mean2d.x) (likewise for cy).
    let g = scene(
        9,
        &SceneSpec {
            n: 10,
            extent: 0.2,
            ..SceneSpec::default()
        },
    );
    let cfg = smooth_config();
    let (w, h) = (24, 20);
    let cam = default_camera(w, h);
    let wts = weights(4, w, h);
    let ga = analytic(&g, &cam, &cfg, &wts);
    let g64 = Gaussians64::from(&g);
    let step = 1e-5;
    for axis in 0..2 {
        let shifted = |d: f64| {
            let mut c = cam;
            if axis == 0 {
                c.intrinsics.cx += d;
            } else {
                c.intrinsics.cy += d;
            }
            objective(&g64, &c, &cfg, &wts)
        };
        let fd = (shifted(step) - shifted(-step)) / (2.0 * step);
        let an: f64 = ga.mean2d.iter().map(|m| m[axis] as f64).sum();
        assert!(
            (fd - an).abs() < 2e-3 * fd.abs().max(1e-3),
            "axis {axis}: {an} vs {fd}"
        );
    }
    let (sx, sy) = (w as f32 / 2.0, h as f32 / 2.0);
    for (m, n) in ga.mean2d.iter().zip(&ga.grad2d_norm) {
        assert!(
            (((m[0] * sx).powi(2) + (m[1] * sy).powi(2)).sqrt() - n).abs() <= 1e-6 * n.max(1.0)
        );
    }
}

#[test]
fn backward_is_deterministic_across_thread_counts() {
    let g = scene(
        13,
        &SceneSpec {
            n: 300,
            ..SceneSpec::default()
        },
    );
    let cfg = RasterConfig::default();
    let (w, h) = (64, 48);
    let cam = default_camera(w, h);
    let wts = weights(5, w, h);
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| analytic(&g, &cam, &cfg, &wts))
    };
    let a = run(1);
    let b = run(3);
    let c = run(3);
    assert_eq!(a, b);
    assert_eq!(b, c);
}
