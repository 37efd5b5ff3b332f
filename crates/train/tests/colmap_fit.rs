//! End to end from a COLMAP model: a synthetic drawer's cameras moved into
//! another frame and scale (as a COLMAP run leaves them), written by
//! pycolmap with the images in one folder per configuration, read back and
//! fitted; the report's `capture_joints` give the slide in the capture's
//! frame and units.
//!
//! Needs `python3` with `pycolmap`: where it is missing the test says so and
//! passes, unless `SCREWSPLAT_REQUIRE_PYTHON=1` is set (CI sets it).

use glam::{DMat3, DQuat, DVec3};
use screwsplat_data::read_colmap;
use screwsplat_eval::{JointLine, compare_joints};
use screwsplat_math::{JointKind, Rigid};
use screwsplat_synth::{ObjectSource, SynthOptions, load_object, synthesize};
use screwsplat_train::{FitOptions, TrainConfig, fit};
use serde_json::json;

#[path = "../../data/tests/colmap/pycolmap.rs"]
mod pycolmap;

#[test]
fn a_drawer_captured_in_another_frame_comes_back_in_that_frame() {
    if !pycolmap::available("a_drawer_captured_in_another_frame_comes_back_in_that_frame") {
        return;
    }
    let opts = SynthOptions {
        width: 64,
        height: 48,
        views: Some(24),
        samples: 64,
        ..SynthOptions::default()
    };
    let src = ObjectSource::parse("drawer").unwrap();
    let obj = load_object(&src, &opts).unwrap();
    let ds = synthesize(&obj, &src, &opts, &|_, _| {}).unwrap().dataset;
    // The capture: scene = s0 * r0 * (capture - c0), a capture unit being
    // about 3 scene units, its axes turned and its origin elsewhere.
    let s0 = 0.3;
    let r0 = DMat3::from_rotation_x(2.0) * DMat3::from_rotation_z(0.6);
    let c0 = DVec3::new(2.0, -1.0, 5.0);
    let to_capture = |w2c: &Rigid| {
        let r = w2c.rotation * r0;
        Rigid::new(r, w2c.translation / s0 - r * c0)
    };
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("capture");
    let k = ds.configurations[0].frames[0].camera.intrinsics;
    let mut images = Vec::new();
    for (ci, c) in ds.configurations.iter().enumerate() {
        for f in &c.frames {
            let name = format!("config_{ci}/{}.png", f.name);
            let p = root.join("images").join(&name);
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            f.image.save(&p).unwrap();
            let pose = to_capture(&f.camera.world_to_camera);
            let q = DQuat::from_mat3(&pose.rotation);
            images.push(json!({
                "id": images.len() + 1, "camera_id": 1, "name": name,
                "qvec": [q.w, q.x, q.y, q.z], "tvec": pose.translation.to_array(),
            }));
        }
    }
    let spec = json!({
        "cameras": [{"id": 1, "model": "PINHOLE", "width": k.width, "height": k.height,
                     "params": [k.fx, k.fy, k.cx, k.cy]}],
        "images": images,
        "points": [],
    });
    let written = tmp.path().join("written");
    pycolmap::write_model(&spec.to_string(), &written);
    std::fs::rename(written.join("binary"), root.join("sparse")).unwrap();

    let read = read_colmap(&root).unwrap();
    assert_eq!(read.configurations.len(), ds.configurations.len());
    let dir = tempfile::tempdir().unwrap();
    let fit_opts = FitOptions {
        config: TrainConfig::default(),
        run_dir: dir.path().to_path_buf(),
        resume: false,
        force: true,
        dataset_path: root.display().to_string(),
        stop_after: None,
        init: None,
        given: Vec::new(),
    };
    let rep = fit(&read, &fit_opts, &mut |_| {}).unwrap();
    assert!(rep.capture.is_some());
    assert_eq!(rep.capture_joints.len(), rep.joints.len());
    assert_eq!(rep.joints.len(), 1, "{:#?}", rep.joints);
    let j = &rep.capture_joints[0];
    assert_eq!(j.kind, JointKind::Prismatic);
    // The truth in the capture's frame and units.
    let gt = &ds.ground_truth.as_ref().unwrap().joints[0];
    let truth = JointLine {
        revolute: false,
        axis: r0.transpose() * gt.axis,
        point: r0.transpose() * (gt.point / s0) + c0,
    };
    let truth_values: Vec<f64> = gt.values.iter().map(|v| v / s0).collect();
    let rec = JointLine {
        revolute: false,
        axis: DVec3::from_array(j.axis),
        point: DVec3::from_array(j.origin),
    };
    let c = compare_joints(
        &[truth],
        std::slice::from_ref(&truth_values),
        &[rec],
        std::slice::from_ref(&j.angles),
    );
    let m = &c[0].matched;
    assert!(
        m.angle_error_deg < 5.0,
        "axis {:.2} deg off",
        m.angle_error_deg
    );
    // Values within a tenth of the drawer's travel, in capture units.
    let travel = truth_values.iter().cloned().fold(f64::MIN, f64::max)
        - truth_values.iter().cloned().fold(f64::MAX, f64::min);
    assert!(
        c[0].value_error < 0.1 * travel,
        "values {:?} vs {truth_values:?}",
        j.angles
    );
    eprintln!(
        "capture frame: axis {:.3} deg off, values within {:.4} capture units (travel {travel:.3}), {:.0} s",
        m.angle_error_deg, c[0].value_error, rep.seconds
    );
    // The saved report says the same (to the last digits JSON keeps).
    let saved = screwsplat_run::read_report(&dir.path().join("report.json")).unwrap();
    let (a, b) = (saved.capture.unwrap(), rep.capture.unwrap());
    assert!((a.scale - b.scale).abs() < 1e-12 && a.centre.distance(b.centre) < 1e-12);
    let s = &saved.capture_joints[0];
    let close = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12);
    assert!(close(&s.axis, &j.axis) && close(&s.origin, &j.origin) && close(&s.angles, &j.angles));
}
