//! End to end through the real rasterizer: the screw, angle and confidence
//! gradients of a rendered image loss against finite differences of renders.

mod common;

use common::*;
use glam::DVec3;
use rand::Rng;
use screwsplat_math::{Camera, Intrinsics, Screw};
use screwsplat_model::*;
use screwsplat_render::{CpuBackend, ImageGrads, RasterBackend, RasterConfig};

fn camera(width: u32, height: u32) -> Camera {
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
        DVec3::new(1.6, 0.9, 0.8),
        DVec3::ZERO,
        DVec3::Z,
    )
}

/// The rasterizer's smooth test settings: no hard cut-off anywhere.
fn smooth_config() -> RasterConfig {
    RasterConfig {
        alpha_min: 0.0,
        max_extent_sigma: 1e3,
        transmittance_min: 0.0,
        background: [0.2, 0.5, 0.9],
        ..RasterConfig::default()
    }
}

struct Scene {
    g: PartGaussians,
    screws: Screws,
    angles: JointAngles,
    cam: Camera,
    cfg: RasterConfig,
    opts: ReplicateOptions,
    weights: Vec<f32>,
}

impl Scene {
    fn loss(&self, screws: &Screws, angles: &JointAngles) -> f64 {
        let (gs, _, _) = replicate(&self.g, screws, angles, 0, &self.opts);
        let fwd = CpuBackend.forward(&gs, &self.cam, &self.cfg).unwrap();
        fwd.images
            .rgb
            .iter()
            .zip(&self.weights)
            .map(|(&c, &w)| c as f64 * w as f64)
            .sum()
    }

    fn grads(&self) -> ModelGrads {
        let (gs, map, cache) = replicate(&self.g, &self.screws, &self.angles, 0, &self.opts);
        let fwd = CpuBackend.forward(&gs, &self.cam, &self.cfg).unwrap();
        let img = ImageGrads {
            rgb: &self.weights,
            alpha: None,
            depth: None,
        };
        let rg = CpuBackend
            .backward(&gs, &self.cam, &self.cfg, &fwd, &img)
            .unwrap();
        backward(&self.g, &self.screws, &self.angles, 0, &map, &cache, &rg)
    }
}

fn scene() -> Scene {
    let mut r = rng(21);
    // SH degree 0: the SH frame is not differentiated, so view-dependent
    // colour would make the rotation gradients inexact by design.
    let mut g = gaussians(&mut r, 20, 1, 3, 0.3);
    for l in &mut g.log_scales {
        *l = [0, 1, 2].map(|_| r.random_range(0.05f32.ln()..0.12f32.ln()));
    }
    // One colour for every Gaussian: blending is then independent of the
    // depth order, so the image has no jumps when overlapping copies swap
    // places and finite differences are meaningful.
    for c in g.sh.chunks_exact_mut(3) {
        c.copy_from_slice(&[0.3, -0.2, 0.1]);
    }
    let screws = Screws {
        items: vec![
            ScrewPrimitive::new(
                Screw::revolute(DVec3::new(0.2, 0.3, 0.9), DVec3::new(0.1, -0.05, 0.0)),
                0.8,
            ),
            ScrewPrimitive::new(Screw::prismatic(DVec3::new(0.6, -0.3, 0.2)), 0.7),
        ],
    };
    // Raw parameters off the unit sphere and away from the nearest point.
    let mut screws = screws;
    let r0 = &mut screws.items[0];
    r0.point = (DVec3::from_array(r0.point) + DVec3::from_array(r0.dir) * 0.2).to_array();
    r0.dir = r0.dir.map(|x| 0.7 * x);
    screws.items[1].dir = screws.items[1].dir.map(|x| 1.6 * x);
    let mut angles = JointAngles::for_screws(1, &screws);
    angles.set_angle(0, 0, 0.5);
    angles.set_angle(0, 1, 0.08);
    let (w, h) = (32, 24);
    let weights = (0..w * h * 3)
        .map(|_| r.random_range(-1.0f32..1.0))
        .collect();
    Scene {
        g,
        screws,
        angles,
        cam: camera(w, h),
        cfg: smooth_config(),
        // No alpha cut in the rasterizer, so none in the replication either.
        opts: ReplicateOptions {
            min_alpha: 0.0,
            ..ReplicateOptions::default()
        },
        weights,
    }
}

/// Central difference of `f` at 0 with the largest step in `steps` over
/// which `f` is smooth. The image is only piecewise smooth in the
/// parameters: when two overlapping Gaussians swap depth order it jumps. A
/// step is accepted when its forward and backward differences agree, i.e.
/// no swap happened inside it.
fn smooth_central_difference(f: impl Fn(f64) -> f64, steps: &[f64]) -> f64 {
    let f0 = f(0.0);
    for &h in steps {
        let (fp, fm) = (f(h), f(-h));
        let (fwd, bwd) = ((fp - f0) / h, (f0 - fm) / h);
        if (fwd - bwd).abs() <= 0.1 * fwd.abs().max(bwd.abs()) + 2e-3 {
            return (fp - fm) / (2.0 * h);
        }
    }
    panic!("no step without a depth-order swap");
}

const STEPS: [f64; 6] = [2e-3, 1.4e-3, 9e-4, 6e-4, 4e-4, 2.5e-4];

fn close(analytic: f64, fd: f64, floor: f64, what: &str) {
    let tol = 5e-2 * fd.abs().max(floor);
    assert!(
        (analytic - fd).abs() <= tol,
        "{what}: analytic {analytic} vs finite difference {fd}"
    );
}

#[test]
fn screw_and_angle_gradients_through_the_renderer() {
    let s = scene();
    let (gs, _, _) = replicate(&s.g, &s.screws, &s.angles, 0, &s.opts);
    assert_eq!(gs.len(), 60);
    assert!(gs.sh_frame.is_some() && gs.labels.as_ref().unwrap().count == 3);
    let grads = s.grads();
    let mut fds = Vec::new();

    // Joint angles (raw f32 values; rounding the perturbed raw value to f32
    // changes the quotient by about 1e-4 relative).
    let angle_steps = STEPS.map(|h| 3.0 * h);
    for j in 0..2 {
        let fd = smooth_central_difference(
            |d| {
                let mut a = s.angles.clone();
                a.raw[j] += d as f32;
                s.loss(&s.screws, &a)
            },
            &angle_steps,
        );
        fds.push((fd, grads.angles_raw[j] as f64, format!("angle {j}")));
    }
    // Raw screw directions (both), the revolute point and confidences.
    let screw_fd = |f: &dyn Fn(&mut Screws, f64)| {
        smooth_central_difference(
            |d| {
                let mut p = s.screws.clone();
                f(&mut p, d);
                s.loss(&p, &s.angles)
            },
            &STEPS,
        )
    };
    for a in 0..3 {
        let fd = screw_fd(&|sc, d| sc.items[0].point[a] += d);
        fds.push((fd, grads.screw_point[0][a], format!("point[{a}]")));
        for j in 0..2 {
            let fd = screw_fd(&|sc, d| sc.items[j].dir[a] += d);
            fds.push((fd, grads.screw_dir[j][a], format!("screw {j} dir[{a}]")));
        }
    }
    assert_eq!(grads.screw_point[1], [0.0; 3], "prismatic point unused");
    for j in 0..2 {
        let fd = screw_fd(&|sc, d| sc.items[j].gamma_logit += d as f32);
        fds.push((fd, grads.gamma_logits[j] as f64, format!("gamma logit {j}")));
    }
    let floor = 0.02 * fds.iter().fold(0.0f64, |m, x| m.max(x.0.abs()));
    assert!(floor > 1e-3, "the loss does not depend on the screws");
    for (fd, a, what) in &fds {
        close(*a, *fd, floor, what);
    }
}
