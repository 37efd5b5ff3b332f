//! The evaluation on a synthesised drawer and a model built by hand from
//! its ground truth: Gaussians on the surface samples of each part, one
//! prismatic screw equal to the ground-truth joint, angles equal to the
//! ground-truth values. Such a model is as right as a model can be, so its
//! motion errors must vanish and its Chamfer distances be small.

use glam::DVec3;
use screwsplat_data::Dataset;
use screwsplat_eval::metrics::PSNR_CAP_DB;
use screwsplat_eval::{
    EvalError, MetricsOptions, evaluate, read_metrics, table_header, table_row, write_metrics,
};
use screwsplat_math::{JointKind, Screw, paper_rig};
use screwsplat_model::{
    JointAngles, Model, PartGaussians, ScrewPrimitive, Screws, nearest_neighbour_log_scales,
};
use screwsplat_run::view::{BACKGROUND_LABEL, MASK_ALPHA, PALETTE, WHITE, part_colour};
use screwsplat_run::{
    MeshOptions, Pose, RunError, Selection, joints as joints_from_model, mesh_model, mesh_parts,
    read_depth_f32, render_view,
};
use screwsplat_synth::{ObjectSource, SynthOptions, load_object, synthesize};
use std::sync::OnceLock;
use std::time::Instant;

/// The drawer at 32x24 in 2 configurations (closed and open 0.16 m), 6
/// views, 2048 ground-truth samples per part.
fn dataset() -> &'static Dataset {
    static DS: OnceLock<Dataset> = OnceLock::new();
    DS.get_or_init(|| {
        let opts = SynthOptions {
            width: 32,
            height: 24,
            configs: 2,
            views: Some(6),
            samples: 2048,
            ..SynthOptions::default()
        };
        let src = ObjectSource::parse("drawer").unwrap();
        let obj = load_object(&src, &opts).unwrap();
        synthesize(&obj, &src, &opts, &|_, _| {}).unwrap().dataset
    })
}

/// The model built from the ground truth at the first configuration, with
/// angles for `n_configs` configurations (the ground-truth values relative
/// to the first, repeated past the dataset's last).
fn hand_model(ds: &Dataset, n_configs: usize) -> Model {
    let gt = ds.ground_truth.as_ref().unwrap();
    let joint = &gt.joints[0];
    assert_eq!(joint.kind, JointKind::Prismatic);
    let first = &ds.configurations[0].name;
    let points = |part: &str| -> Vec<[f32; 3]> {
        gt.samples
            .iter()
            .find(|s| &s.config == first && s.part == part)
            .unwrap()
            .points
            .iter()
            .map(|p| p.as_vec3().to_array())
            .collect()
    };
    let base = points("static");
    let moving = points("movable_1");
    let all: Vec<[f32; 3]> = base.iter().chain(&moving).copied().collect();
    let scales = nearest_neighbour_log_scales(&all);
    let mut g = PartGaussians::empty(1, 2);
    for (i, p) in all.iter().enumerate() {
        let logits = if i < base.len() {
            [8.0, -8.0]
        } else {
            [-8.0, 8.0]
        };
        g.push(
            *p,
            [1.0, 0.0, 0.0, 0.0],
            [scales[i]; 3],
            4.0,
            &[0.0; 3],
            &logits,
        );
    }
    let screws = Screws {
        items: vec![ScrewPrimitive::new(Screw::prismatic(joint.axis), 0.99)],
    };
    let mut angles = JointAngles::new(n_configs, &[JointKind::Prismatic]);
    for k in 0..n_configs {
        let v = joint.values[k.min(joint.values.len() - 1)] - joint.values[0];
        angles.set_angle(k, 0, v);
    }
    Model {
        gaussians: g,
        screws,
        angles,
        sh_degree: 0,
        min_confidence: screwsplat_model::ACTIVE_CONFIDENCE,
    }
}

/// Equal JSON up to the last bits of numbers (decimal text does not
/// round-trip every f64 exactly).
fn same_json(a: &serde_json::Value, b: &serde_json::Value) -> bool {
    use serde_json::Value::*;
    match (a, b) {
        (Number(x), Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            (x - y).abs() <= 1e-12 * x.abs().max(y.abs()).max(1e-300)
        }
        (Array(x), Array(y)) => x.len() == y.len() && x.iter().zip(y).all(|(x, y)| same_json(x, y)),
        (Object(x), Object(y)) => {
            x.len() == y.len()
                && x.iter()
                    .all(|(k, v)| y.get(k).is_some_and(|w| same_json(v, w)))
        }
        _ => a == b,
    }
}

#[test]
fn a_model_built_from_the_ground_truth_scores_near_zero() {
    let mut ds = dataset().clone();
    let model = hand_model(&ds, 2);
    let gt = ds.ground_truth.clone().unwrap();
    // Make the eval images renders of the model at the ground-truth
    // midpoint, so the appearance metric can only be near perfect if the
    // evaluation found the right neighbours and their midpoint.
    let j = &gt.joints[0];
    let mid = j.eval_values[0] - j.values[0];
    for f in &mut ds.eval[0].frames {
        let v = render_view(
            &model,
            Pose::Values(&[mid]),
            Selection::Whole,
            &f.camera,
            WHITE,
        )
        .unwrap();
        let rgb = v.rgb_image().unwrap();
        f.image = image::RgbaImage::from_fn(v.width, v.height, |x, y| {
            let p = rgb.get_pixel(x, y).0;
            image::Rgba([p[0], p[1], p[2], 255])
        });
    }
    let joints = joints_from_model(&model, 0.1);
    assert_eq!(joints.len(), 1);
    let opts = MetricsOptions {
        mesh: MeshOptions {
            width: 96,
            height: 72,
        },
        ..MetricsOptions::default()
    };
    let t = Instant::now();
    let m = evaluate(&model, &joints, &ds, None, &opts).unwrap();
    eprintln!("evaluate at 96x72: {:.2} s", t.elapsed().as_secs_f64());
    eprintln!("{}", serde_json::to_string_pretty(&m).unwrap());

    let mo = &m.motion;
    assert!(mo.count_correct && mo.failures == 0 && mo.extra_joints == 0);
    assert_eq!(mo.type_accuracy, 1.0);
    let jm = &mo.joints[0];
    assert!(jm.angle_error_deg.unwrap() < 1e-3, "{jm:?}");
    assert!(
        jm.position_error.is_none(),
        "prismatic joints have no position"
    );
    assert!(jm.value_error.unwrap() < 1e-5, "{jm:?}");

    let g = m.geometry.as_ref().unwrap();
    assert_eq!(g.configs.len(), 2);
    for (name, v) in [("CD-s", g.cd_s), ("CD-m", g.cd_m), ("CD-w", g.cd_w)] {
        let v = v.unwrap_or_else(|| panic!("{name} missing: {:?}", m.notes));
        eprintln!("{name} = {:.4} x 1e-3", v * 1e3);
        // Not zero: the splats are about 1 cm wide, and the ground truth
        // also samples surfaces no camera sees (the shut drawer's sides).
        assert!(v > 0.0 && v < 3e-3, "{name} = {v}");
    }

    let a = m.appearance.as_ref().unwrap();
    assert_eq!(a.configs.len(), 1);
    assert_eq!(a.configs[0].between, [0, 1]);
    assert_eq!(a.views, 6);
    assert!(a.psnr_db.unwrap() > 40.0, "{a:?}");
    assert!(a.ssim.unwrap() > 0.99, "{a:?}");
    assert!(a.psnr_db.unwrap() <= PSNR_CAP_DB);
    assert!(m.notes.is_empty(), "{:?}", m.notes);

    // The JSON round trip and the table row.
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("metrics.json");
    write_metrics(&p, &m).unwrap();
    let back = serde_json::to_value(read_metrics(&p).unwrap()).unwrap();
    assert!(
        same_json(&back, &serde_json::to_value(&m).unwrap()),
        "{back}"
    );
    let row = table_row("drawer", &m);
    eprintln!("{}\n{row}", table_header());
    assert_eq!(row.matches('|').count(), 11, "{row}");
    assert!(row.starts_with("| drawer | "));
}

#[test]
fn wrong_joint_values_show_in_the_metrics() {
    // The same model with the drawer left shut: the motion is still right
    // in direction, but the values and the open configuration are not.
    let ds = dataset();
    let mut model = hand_model(ds, 2);
    model.angles.set_angle(1, 0, 0.0);
    let joints = joints_from_model(&model, 0.1);
    let opts = MetricsOptions {
        mesh: MeshOptions {
            width: 96,
            height: 72,
        },
        appearance: false,
        ..MetricsOptions::default()
    };
    let m = evaluate(&model, &joints, ds, None, &opts).unwrap();
    let jm = &m.motion.joints[0];
    assert!((jm.value_error.unwrap() - 0.08).abs() < 1e-3, "{jm:?}");
    let g = m.geometry.unwrap();
    let open = g.configs[1].cd_m[0].unwrap();
    let shut = g.configs[0].cd_m[0].unwrap();
    // 0.16 m off: the squared offset dominates each direction.
    assert!(
        open > 20.0 * shut && open > 0.01,
        "open {open}, shut {shut}"
    );
    assert!(m.appearance.is_none());
}

#[test]
fn a_model_of_another_configuration_count_is_refused() {
    let ds = dataset();
    let model = hand_model(ds, 3);
    let joints = joints_from_model(&model, 0.1);
    let e = evaluate(&model, &joints, ds, None, &MetricsOptions::default()).unwrap_err();
    assert!(
        matches!(
            e,
            EvalError::ConfigCount {
                dataset: 2,
                model: 3
            }
        ),
        "{e}"
    );
    let text = e.to_string();
    assert!(
        text.contains("2 training configurations") && text.contains("3"),
        "{text}"
    );

    // Other inputs that do not belong together.
    let model = hand_model(ds, 2);
    let mut joints = joints_from_model(&model, 0.1);
    joints[0].screw = 5;
    let e = evaluate(&model, &joints, ds, None, &MetricsOptions::default()).unwrap_err();
    assert!(e.to_string().contains("screw 5"), "{e}");
    let mut no_gt = ds.clone();
    no_gt.ground_truth = None;
    let e = evaluate(&model, &[], &no_gt, None, &MetricsOptions::default()).unwrap_err();
    assert!(matches!(e, EvalError::NoGroundTruth), "{e}");
    let mut lost = ds.clone();
    lost.eval[0].name = "eval/middle".into();
    lost.eval[0].values = Some(vec![0.123]);
    let opts = MetricsOptions {
        geometry: false,
        ..MetricsOptions::default()
    };
    let e = evaluate(&model, &[], &lost, None, &opts).unwrap_err();
    assert!(e.to_string().contains("eval/middle"), "{e}");
    // Without recovered joints the ground-truth joint is a failure.
    let m = evaluate(
        &model,
        &[],
        ds,
        None,
        &MetricsOptions {
            geometry: false,
            appearance: false,
            ..MetricsOptions::default()
        },
    )
    .unwrap();
    assert_eq!(m.motion.failures, 1);
    assert!(m.motion.angle_error_deg.is_none());
    assert!(table_row("x", &m).contains("(1 failed)"));
}

#[test]
fn bad_models_and_values_are_errors() {
    let ds = dataset();
    let model = hand_model(ds, 2);
    let cam = paper_rig(32, 24)[0];
    let e = render_view(
        &model,
        Pose::Values(&[0.0, 1.0]),
        Selection::Whole,
        &cam,
        WHITE,
    );
    assert!(matches!(
        e,
        Err(RunError::ValueCount {
            expected: 1,
            got: 2
        })
    ));
    let e = render_view(
        &model,
        Pose::Values(&[f64::NAN]),
        Selection::Whole,
        &cam,
        WHITE,
    );
    assert!(matches!(e, Err(RunError::NonFiniteValue { index: 0, .. })));
    let e = render_view(&model, Pose::Config(2), Selection::Whole, &cam, WHITE);
    assert!(matches!(
        e,
        Err(RunError::ConfigIndex { index: 2, count: 2 })
    ));
    let e = render_view(&model, Pose::Config(0), Selection::Part(2), &cam, WHITE);
    assert!(matches!(e, Err(RunError::PartIndex { part: 2, count: 2 })));
    let mut broken = model.clone();
    broken.gaussians.means.pop();
    let e = render_view(&broken, Pose::Config(0), Selection::Whole, &cam, WHITE).unwrap_err();
    assert!(e.to_string().contains("invalid model"), "{e}");
    let mut broken = model.clone();
    broken.screws.items.clear();
    let e = mesh_model(&broken, &[], Selection::Whole, &MeshOptions::default()).unwrap_err();
    assert!(e.to_string().contains("parts"), "{e}");
    let e = mesh_model(
        &model,
        &[0.0],
        Selection::Whole,
        &MeshOptions {
            width: 0,
            height: 10,
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("mesh render size"), "{e}");
    // A part no Gaussian belongs to has nothing to mesh.
    let mut all_base = model.clone();
    all_base.gaussians.part_logits.fill(0.0);
    let e = mesh_model(
        &all_base,
        &[0.0],
        Selection::Part(1),
        &MeshOptions::default(),
    );
    assert!(matches!(e, Err(RunError::NothingToMesh { .. })), "{e:?}");
}

#[test]
fn meshes_come_per_part_and_whole() {
    let ds = dataset();
    let model = hand_model(ds, 2);
    let opts = MeshOptions {
        width: 160,
        height: 120,
    };
    let open = [0.16];
    let t = Instant::now();
    let whole = mesh_model(&model, &open, Selection::Whole, &opts).unwrap();
    eprintln!(
        "whole mesh at 160x120 from 48 views: {:.2} s, {} Gaussians, voxel {:.2} mm, {} triangles",
        t.elapsed().as_secs_f64(),
        whole.gaussians,
        whole.voxel_size * 1e3,
        whole.mesh.triangles.len()
    );
    let cams = paper_rig(160, 120);
    let g = screwsplat_run::posed_gaussians(&model, &open, Selection::Whole).unwrap();
    let t = Instant::now();
    for c in &cams {
        screwsplat_run::render_gaussians(&g, c, WHITE).unwrap();
    }
    eprintln!(
        "of which 48 renders at 160x120: {:.2} s",
        t.elapsed().as_secs_f64()
    );
    let opts = MeshOptions {
        width: 96,
        height: 72,
    };
    let parts = mesh_parts(&model, &open, &opts).unwrap();
    let sel: Vec<Selection> = parts.iter().map(|p| p.selection).collect();
    assert_eq!(
        sel,
        [Selection::Whole, Selection::Part(0), Selection::Part(1)]
    );
    // The open drawer sticks out along the axis by its travel.
    let axis = ds.ground_truth.as_ref().unwrap().joints[0].axis;
    let reach = |m: &screwsplat_geometry::Mesh| {
        m.vertices
            .iter()
            .map(|v| DVec3::from_array(v.map(f64::from)).dot(axis))
            .fold(f64::MIN, f64::max)
    };
    let shut = mesh_model(&model, &[0.0], Selection::Part(1), &opts).unwrap();
    let d = reach(&parts[2].mesh) - reach(&shut.mesh);
    assert!((d - 0.16).abs() < 0.01, "drawer moved {d}");
    assert!((reach(&parts[1].mesh) - reach(&parts[0].mesh)) < -0.1);
    assert!((reach(&whole.mesh) - reach(&parts[0].mesh)).abs() < 0.01);
}

#[test]
fn views_write_files_that_read_back() {
    let ds = dataset();
    let model = hand_model(ds, 2);
    let frame = &ds.configurations[1].frames[0];
    let v = render_view(
        &model,
        Pose::Config(1),
        Selection::Whole,
        &frame.camera,
        WHITE,
    )
    .unwrap();
    assert_eq!((v.width, v.height), (32, 24));
    // The segmentation agrees with the dataset's part ids.
    let truth = frame.segmentation.as_ref().unwrap();
    let (mut agree, mut both) = (0, 0);
    for (i, &l) in v.segmentation.iter().enumerate() {
        let t = truth.as_raw()[i];
        if l != BACKGROUND_LABEL && t != 255 {
            both += 1;
            agree += usize::from(l as u8 == t);
        }
    }
    // At 32x24 the part boundary covers a good share of the pixels.
    assert!(
        both > 50 && agree as f64 > 0.85 * both as f64,
        "{agree}/{both}"
    );
    assert!(v.segmentation.contains(&1) && v.segmentation.contains(&0));

    let dir = tempfile::tempdir().unwrap();
    let files = v.write_files(dir.path(), "view").unwrap();
    let rgb = image::open(&files.rgb).unwrap().to_rgb8();
    assert_eq!(rgb, v.rgb_image().unwrap());
    let depth = image::open(&files.depth_png).unwrap().to_luma16();
    let masked = v.masked_depth();
    for (d, m) in depth.as_raw().iter().zip(&masked) {
        assert_eq!(*d, (m * 1000.0).round() as u16);
    }
    assert!(
        masked.iter().any(|&d| d > 0.5 && d < 1.5),
        "depths near the rig radius"
    );
    assert_eq!(read_depth_f32(&files.depth_f32, 32, 24).unwrap(), masked);
    assert!(read_depth_f32(&files.depth_f32, 32, 25).is_err());
    let parts = image::open(&files.parts).unwrap().to_rgb8();
    for (i, p) in parts.pixels().enumerate() {
        assert_eq!(p.0, part_colour(v.segmentation[i]));
        assert!(
            p.0 == [0, 0, 0] || PALETTE.contains(&p.0),
            "colour {:?}",
            p.0
        );
        if v.alpha[i] < MASK_ALPHA {
            assert_eq!(masked[i], 0.0);
        }
    }
    assert!(v.write_files(dir.path(), "a/b").is_err());
    let ids = v.part_id_image().unwrap();
    assert!(ids.as_raw().iter().all(|&i| i <= 1 || i == 255));
    let mut short = v.clone();
    short.segmentation.pop();
    let e = short.write_files(dir.path(), "short").unwrap_err();
    assert!(e.to_string().contains("segmentation has 767 values"), "{e}");
    // Rendered at the training configuration, the model looks like the
    // part layout of the dataset image: opaque where the object is.
    let target = frame.rgb_over_white();
    assert_eq!(target.len(), v.rgb.len());
}
