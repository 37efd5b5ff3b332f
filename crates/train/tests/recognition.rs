//! End to end: the fast preset recognises the joint of small built-in
//! objects from their images alone (64x48, 24 views, 5 configurations).

use screwsplat_data::Dataset;
use screwsplat_eval::{JointLine, compare_joints};
use screwsplat_math::JointKind;
use screwsplat_synth::{ObjectSource, SynthOptions, load_object, synthesize};
use screwsplat_train::{FitOptions, TrainConfig, fit};

fn tiny(object: &str) -> Dataset {
    let opts = SynthOptions {
        width: 64,
        height: 48,
        views: Some(24),
        samples: 64,
        ..SynthOptions::default()
    };
    let src = ObjectSource::parse(object).unwrap();
    let obj = load_object(&src, &opts).unwrap();
    synthesize(&obj, &src, &opts, &|_, _| {}).unwrap().dataset
}

/// Fits `object` with the default (fast) configuration and checks that
/// exactly one joint of type `kind` comes out, with its axis within 5
/// degrees and, for a revolute joint, its axis line within 2 cm.
fn recognises(object: &str, kind: JointKind) {
    let ds = tiny(object);
    let dir = tempfile::tempdir().unwrap();
    let opts = FitOptions {
        config: TrainConfig::default(),
        run_dir: dir.path().to_path_buf(),
        resume: false,
        force: true,
        dataset_path: object.into(),
        stop_after: None,
        init: None,
        given: Vec::new(),
    };
    let rep = fit(&ds, &opts, &mut |_| {}).unwrap();
    let gt = &ds.ground_truth.as_ref().unwrap().joints;
    assert_eq!(gt.len(), 1);
    assert_eq!(
        rep.joints.len(),
        1,
        "{object}: expected exactly one joint, got {:#?}",
        rep.joints
    );
    let line = |revolute, axis: [f64; 3], point: [f64; 3]| JointLine {
        revolute,
        axis: glam::DVec3::from_array(axis),
        point: glam::DVec3::from_array(point),
    };
    let truth: Vec<_> = gt
        .iter()
        .map(|g| {
            line(
                g.kind == JointKind::Revolute,
                g.axis.to_array(),
                g.point.to_array(),
            )
        })
        .collect();
    let rec: Vec<_> = rep
        .joints
        .iter()
        .map(|j| line(j.kind == JointKind::Revolute, j.axis, j.origin))
        .collect();
    let c = compare_joints(
        &truth,
        &gt.iter().map(|g| g.values.clone()).collect::<Vec<_>>(),
        &rec,
        &rep.joints
            .iter()
            .map(|j| j.angles.clone())
            .collect::<Vec<_>>(),
    );
    let m = &c[0].matched;
    assert!(
        m.type_correct,
        "{object}: wrong joint type {:?}",
        rep.joints[0].kind
    );
    assert!(
        m.angle_error_deg < 5.0,
        "{object}: axis error {:.2} deg",
        m.angle_error_deg
    );
    if kind == JointKind::Revolute {
        let p = m.position_error.unwrap();
        assert!(
            p < 0.02,
            "{object}: axis position error {:.1} mm",
            p * 1000.0
        );
    }
    eprintln!(
        "{object}: axis error {:.2} deg, position error {:?}, value error {:.4}, {:.0} s",
        m.angle_error_deg, m.position_error, c[0].value_error, rep.seconds
    );
}

#[test]
fn laptop_hinge_is_one_revolute_joint() {
    recognises("laptop", JointKind::Revolute);
}

#[test]
fn drawer_slide_is_one_prismatic_joint() {
    recognises("drawer", JointKind::Prismatic);
}
