//! Invariants of the rasterizer and rejection of bad inputs.

mod common;

use common::*;
use glam::DVec3;
use screwsplat_math::Rigid;
use screwsplat_render::{
    CpuBackend, Gaussians, ImageGrads, Labels, RasterBackend, RasterConfig, RenderError,
};

fn cfg() -> RasterConfig {
    RasterConfig {
        background: [0.25, 0.5, 1.0],
        ..RasterConfig::default()
    }
}

#[test]
fn empty_scene_gives_background() {
    let g = Gaussians::empty(3);
    let cam = default_camera(37, 21);
    let r = CpuBackend.forward(&g, &cam, &cfg()).unwrap();
    assert!(r.images.rgb.chunks(3).all(|p| p == [0.25, 0.5, 1.0]));
    assert!(r.images.alpha.iter().all(|&a| a == 0.0));
    assert!(r.images.depth.iter().all(|&d| d == 0.0));
    let grad = vec![1.0; 37 * 21 * 3];
    let gr = CpuBackend
        .backward(
            &g,
            &cam,
            &cfg(),
            &r,
            &ImageGrads {
                rgb: &grad,
                alpha: None,
                depth: None,
            },
        )
        .unwrap();
    assert!(gr.means.is_empty());
}

#[test]
fn gaussian_behind_camera_contributes_nothing() {
    let cam = default_camera(32, 32);
    let mut g = Gaussians::empty(0);
    // Large and opaque, just behind the camera centre.
    let behind = cam.center() * 1.3;
    g.push(
        behind.as_vec3().to_array(),
        [1.0, 0.0, 0.0, 0.0],
        [-1.0; 3],
        5.0,
        &[2.0, 2.0, 2.0],
    );
    let r = CpuBackend.forward(&g, &cam, &cfg()).unwrap();
    assert_eq!(r.stats.visible, 0);
    assert_eq!(r.radii, vec![0]);
    assert!(r.images.rgb.chunks(3).all(|p| p == [0.25, 0.5, 1.0]));
    let grad = vec![1.0; 32 * 32 * 3];
    let gr = CpuBackend
        .backward(
            &g,
            &cam,
            &cfg(),
            &r,
            &ImageGrads {
                rgb: &grad,
                alpha: None,
                depth: None,
            },
        )
        .unwrap();
    assert_eq!(gr.means[0], [0.0; 3]);
    assert_eq!(gr.opacity_logits[0], 0.0);
}

#[test]
fn translating_camera_and_scene_together_changes_nothing() {
    let g = scene(
        3,
        &SceneSpec {
            n: 200,
            sh_frame: true,
            ..SceneSpec::default()
        },
    );
    let cam = default_camera(48, 40);
    let a = CpuBackend.forward(&g, &cam, &cfg()).unwrap();
    let d = DVec3::new(0.3, -0.2, 0.15);
    let mut moved = g.clone();
    for m in &mut moved.means {
        *m = [m[0] + d.x as f32, m[1] + d.y as f32, m[2] + d.z as f32];
    }
    let mut cam2 = cam;
    let w2c = cam.world_to_camera;
    cam2.world_to_camera = Rigid::new(w2c.rotation, w2c.translation - w2c.rotation * d);
    let b = CpuBackend.forward(&moved, &cam2, &cfg()).unwrap();
    let worst = a
        .images
        .rgb
        .iter()
        .zip(&b.images.rgb)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f32, f32::max);
    assert!(worst < 1e-4, "max difference {worst}");
}

#[test]
fn colour_follows_a_rotated_part_through_its_sh_frame() {
    // Rotating the scene, its SH frames and the camera about the origin
    // together leaves the image unchanged.
    let g = scene(
        6,
        &SceneSpec {
            n: 120,
            ..SceneSpec::default()
        },
    );
    let cam = default_camera(40, 40);
    let a = CpuBackend.forward(&g, &cam, &cfg()).unwrap();
    let q = glam::Quat::from_axis_angle(glam::Vec3::new(0.3, -0.5, 0.8).normalize(), 0.9);
    let rot = glam::Mat3::from_quat(q);
    let mut moved = g.clone();
    for (m, quat) in moved.means.iter_mut().zip(&mut moved.quats) {
        *m = (rot * glam::Vec3::from_array(*m)).to_array();
        let qi = glam::Quat::from_xyzw(quat[1], quat[2], quat[3], quat[0]);
        let qo = q * qi;
        *quat = [qo.w, qo.x, qo.y, qo.z];
    }
    moved.sh_frame = Some(vec![rot.transpose().to_cols_array(); g.len()]);
    let mut cam2 = cam;
    let r64 = glam::DMat3::from_quat(q.as_dquat());
    let w2c = cam.world_to_camera;
    cam2.world_to_camera = Rigid::new(w2c.rotation * r64.transpose(), w2c.translation);
    let b = CpuBackend.forward(&moved, &cam2, &cfg()).unwrap();
    let worst = a
        .images
        .rgb
        .iter()
        .zip(&b.images.rgb)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f32, f32::max);
    assert!(worst < 1e-4, "max difference {worst}");
    // Without the frames the view-dependent colour would differ.
    moved.sh_frame = None;
    let c = CpuBackend.forward(&moved, &cam2, &cfg()).unwrap();
    let diff = a
        .images
        .rgb
        .iter()
        .zip(&c.images.rgb)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f32, f32::max);
    assert!(diff > 1e-3);
}

#[test]
fn label_weights_sum_to_alpha() {
    let mut g = scene(
        8,
        &SceneSpec {
            n: 150,
            ..SceneSpec::default()
        },
    );
    g.labels = Some(Labels {
        ids: (0..g.len()).map(|i| (i % 3) as u16).collect(),
        count: 3,
    });
    let (w, h) = (40, 30);
    let r = CpuBackend
        .forward(&g, &default_camera(w, h), &cfg())
        .unwrap();
    let lw = r.images.label_weights.as_ref().unwrap();
    let n = (w * h) as usize;
    assert_eq!(lw.len(), 3 * n);
    for i in 0..n {
        let s = lw[i] + lw[n + i] + lw[2 * n + i];
        assert!((s - r.images.alpha[i]).abs() < 1e-5);
    }
    assert!((0..3).all(|l| lw[l * n..(l + 1) * n].iter().any(|&v| v > 0.01)));
}

#[test]
fn rejects_non_finite_and_degenerate_inputs() {
    let cam = default_camera(16, 16);
    let base = scene(
        1,
        &SceneSpec {
            n: 5,
            ..SceneSpec::default()
        },
    );
    let fwd = |g: &Gaussians| CpuBackend.forward(g, &cam, &cfg()).map(|_| ());

    let mut g = base.clone();
    g.means[3][1] = f32::NAN;
    assert_eq!(
        fwd(&g),
        Err(RenderError::NonFinite {
            tensor: "means",
            index: 3
        })
    );
    let mut g = base.clone();
    g.log_scales[2][0] = f32::INFINITY;
    assert_eq!(
        fwd(&g),
        Err(RenderError::NonFinite {
            tensor: "log_scales",
            index: 2
        })
    );
    let mut g = base.clone();
    g.sh[g.sh_coeffs * 3 * 4 + 5] = f32::NEG_INFINITY;
    assert_eq!(
        fwd(&g),
        Err(RenderError::NonFinite {
            tensor: "sh",
            index: 4
        })
    );
    // The forward pass checks SH while projecting; same verdict as validate.
    assert_eq!(fwd(&g), g.validate());
    let mut g = base.clone();
    g.opacity_logits[1] = f32::NAN;
    assert_eq!(
        fwd(&g),
        Err(RenderError::NonFinite {
            tensor: "opacity_logits",
            index: 1
        })
    );
    let mut g = base.clone();
    g.quats[0] = [0.0; 4];
    assert_eq!(fwd(&g), Err(RenderError::ZeroQuaternion { index: 0 }));
    let mut g = base.clone();
    g.opacity_scale = Some(vec![1.0, 1.0, -0.5, 1.0, 1.0]);
    assert!(matches!(
        fwd(&g),
        Err(RenderError::NegativeOpacityScale { index: 2, .. })
    ));
    let mut g = base.clone();
    g.quats.pop();
    assert!(matches!(
        fwd(&g),
        Err(RenderError::LengthMismatch {
            tensor: "quats",
            ..
        })
    ));
    let mut g = base.clone();
    g.sh_degree = 3;
    g.sh_coeffs = 9;
    assert!(matches!(fwd(&g), Err(RenderError::InvalidSh(_))));
    let mut bad_cam = cam;
    bad_cam.intrinsics.fx = f64::NAN;
    assert!(matches!(
        CpuBackend.forward(&base, &bad_cam, &cfg()),
        Err(RenderError::InvalidCamera(_))
    ));
}

#[test]
fn huge_scales_are_culled_and_counted() {
    let cam = default_camera(24, 24);
    let mut g = scene(
        2,
        &SceneSpec {
            n: 30,
            ..SceneSpec::default()
        },
    );
    let clean = CpuBackend.forward(&g, &cam, &cfg()).unwrap();
    g.log_scales[4] = [20.0, 0.0, 0.0];
    g.log_scales[9] = [0.0, 60.0, 0.0]; // overflows to a huge f32, still finite input
    let r = CpuBackend.forward(&g, &cam, &cfg()).unwrap();
    assert_eq!(r.stats.culled_huge_scale, 2);
    assert_eq!(r.radii[4], 0);
    assert!(r.images.rgb.iter().all(|v| v.is_finite()));
    // The culled ones were not visible in the clean render either way, or
    // the rest of the image is unchanged where they were absent.
    assert!(r.stats.visible <= clean.stats.visible);
    let grad = vec![1.0; 24 * 24 * 3];
    let gr = CpuBackend
        .backward(
            &g,
            &cam,
            &cfg(),
            &r,
            &ImageGrads {
                rgb: &grad,
                alpha: None,
                depth: None,
            },
        )
        .unwrap();
    assert!(gr.means.iter().flatten().all(|v| v.is_finite()));
    assert_eq!(gr.log_scales[4], [0.0; 3]);
}

#[test]
fn backward_rejects_mismatched_or_bad_gradients() {
    let cam = default_camera(16, 16);
    let g = scene(
        1,
        &SceneSpec {
            n: 20,
            ..SceneSpec::default()
        },
    );
    let r = CpuBackend.forward(&g, &cam, &cfg()).unwrap();
    let short = vec![0.0; 10];
    let grads = ImageGrads {
        rgb: &short,
        alpha: None,
        depth: None,
    };
    assert!(matches!(
        CpuBackend.backward(&g, &cam, &cfg(), &r, &grads),
        Err(RenderError::ImageSize { .. })
    ));
    let mut nan = vec![0.0; 16 * 16 * 3];
    nan[5] = f32::NAN;
    let grads = ImageGrads {
        rgb: &nan,
        alpha: None,
        depth: None,
    };
    assert!(matches!(
        CpuBackend.backward(&g, &cam, &cfg(), &r, &grads),
        Err(RenderError::NonFinite { .. })
    ));
    let ok = vec![0.0; 16 * 16 * 3];
    let grads = ImageGrads {
        rgb: &ok,
        alpha: None,
        depth: None,
    };
    let other = default_camera(16, 17);
    assert!(matches!(
        CpuBackend.backward(&g, &other, &cfg(), &r, &grads),
        Err(RenderError::StateMismatch(_))
    ));
}
