//! Synthesised datasets written to disk and read back: cameras, ground truth
//! and pixels must agree (this catches camera-convention errors).

use screwsplat_data::{Dataset, read_dataset, write_dataset};
use screwsplat_synth::{ConfigMode, ObjectSource, SynthOptions, load_object, synthesize};

fn make(object: &str, opts: &SynthOptions) -> (Dataset, tempfile::TempDir) {
    let src = ObjectSource::parse(object).unwrap();
    let obj = load_object(&src, opts).unwrap();
    let made = synthesize(&obj, &src, opts, &|_, _| {}).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ds");
    write_dataset(&made.dataset, &out, &made.meta).unwrap();
    let back = read_dataset(&out).unwrap();
    assert_eq!(back.configurations.len(), made.dataset.configurations.len());
    for (a, b) in made.dataset.configurations.iter().zip(&back.configurations) {
        assert_eq!(a.name, b.name);
        assert_eq!(a.frames.len(), b.frames.len());
        for (fa, fb) in a.frames.iter().zip(&b.frames) {
            let (ra, rb) = (fa.camera.world_to_camera, fb.camera.world_to_camera);
            assert!(ra.rotation.abs_diff_eq(rb.rotation, 1e-9));
            assert!(ra.translation.abs_diff_eq(rb.translation, 1e-9));
            assert_eq!(fa.camera.intrinsics, fb.camera.intrinsics);
            assert_eq!(fa.image, fb.image, "{} {}", a.name, fa.name);
            assert_eq!(fa.segmentation, fb.segmentation);
        }
    }
    let (ga, gb) = (
        made.dataset.ground_truth.as_ref().unwrap(),
        back.ground_truth.as_ref().unwrap(),
    );
    assert_eq!(ga.joints.len(), gb.joints.len());
    for (ja, jb) in ga.joints.iter().zip(&gb.joints) {
        assert_eq!(ja.kind, jb.kind);
        assert!(ja.axis.abs_diff_eq(jb.axis, 1e-12));
        assert!(ja.point.abs_diff_eq(jb.point, 1e-12));
        for (va, vb) in ja.values.iter().zip(&jb.values) {
            assert!((va - vb).abs() < 1e-12, "{va} vs {vb}");
        }
    }
    assert_eq!(ga.samples.len(), gb.samples.len());
    (back, dir)
}

/// Projects every training configuration's surface samples through its
/// cameras: points land on object pixels, points at the rendered depth carry
/// the part id of their own part.
fn check_projection(ds: &Dataset) {
    let gt = ds.ground_truth.as_ref().unwrap();
    let (mut inside, mut on_object, mut visible, mut right_part) = (0usize, 0usize, 0usize, 0usize);
    for c in &ds.configurations {
        for s in gt
            .samples
            .iter()
            .filter(|s| s.config == c.name && s.part != "whole")
        {
            let part_id = s.joint.map(|j| j as u8 + 1).unwrap_or(0);
            for f in &c.frames {
                let depth = f.depth.as_ref().unwrap();
                let seg = f.segmentation.as_ref().unwrap();
                let w = f.camera.intrinsics.width;
                for p in &s.points {
                    let Some((x, y)) = f.camera.project_to_pixel(*p) else {
                        continue;
                    };
                    inside += 1;
                    if f.image.get_pixel(x, y).0[3] > 0 {
                        on_object += 1;
                    }
                    let z = f.camera.to_camera(*p).z;
                    let d = depth[(y * w + x) as usize] as f64;
                    // Depth PNGs hold whole millimetres.
                    if d > 0.0 && (z - d).abs() < 1.5e-3 {
                        visible += 1;
                        if seg.get_pixel(x, y).0[0] == part_id {
                            right_part += 1;
                        }
                    }
                }
            }
        }
    }
    assert!(inside > 10_000, "too few projected points ({inside})");
    let on = on_object as f64 / inside as f64;
    assert!(
        on > 0.98,
        "only {:.1}% of projected samples hit object pixels",
        on * 100.0
    );
    // Most samples are hidden (insides of boxes, back faces of thin plates),
    // so only a minority can sit at the rendered depth.
    assert!(
        visible > 500,
        "only {visible} samples are at the rendered depth"
    );
    let rp = right_part as f64 / visible as f64;
    assert!(
        rp > 0.97,
        "only {:.1}% of visible samples carry their part id",
        rp * 100.0
    );
}

fn small(configs: usize) -> SynthOptions {
    SynthOptions {
        width: 96,
        height: 72,
        configs,
        views: Some(12),
        samples: 1024,
        ..SynthOptions::default()
    }
}

#[test]
fn laptop_round_trip_and_projection() {
    let (ds, _dir) = make("laptop", &small(3));
    assert_eq!(ds.configurations.len(), 3);
    assert_eq!(ds.eval.len(), 2);
    check_projection(&ds);
}

#[test]
fn storage3_round_trip_and_projection() {
    let opts = SynthOptions {
        mode: ConfigMode::Random,
        ..small(3)
    };
    let (ds, _dir) = make("storage-3", &opts);
    let gt = ds.ground_truth.as_ref().unwrap();
    assert_eq!(gt.joints.len(), 3);
    check_projection(&ds);
}

#[test]
#[cfg_attr(
    shared_missing,
    ignore = "needs the sample data in ../shared beside the repository"
)]
fn partnet_storage_round_trip_and_projection() {
    let urdf = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/partnet-mobility/storage-40147/mobility.urdf"
    );
    assert!(
        std::path::Path::new(urdf).exists(),
        "this test needs {urdf}, which is missing"
    );
    let (ds, _dir) = make(urdf, &small(2));
    let gt = ds.ground_truth.as_ref().unwrap();
    assert_eq!(gt.joints.len(), 2);
    // Prismatic values are in world units: the drawer's 0.6 URDF units of
    // travel shrink with the automatic scale.
    let drawer = gt
        .joints
        .iter()
        .find(|j| j.kind == screwsplat_math::JointKind::Prismatic)
        .unwrap();
    assert!(
        drawer.limits[1] < 0.6 && drawer.limits[1] > 0.05,
        "{:?}",
        drawer.limits
    );
    check_projection(&ds);
}

#[test]
fn same_seed_same_dataset() {
    let opts = SynthOptions {
        views: Some(4),
        ..small(2)
    };
    let src = ObjectSource::parse("drawer").unwrap();
    let obj = load_object(&src, &opts).unwrap();
    let a = synthesize(&obj, &src, &opts, &|_, _| {}).unwrap().dataset;
    let b = synthesize(&obj, &src, &opts, &|_, _| {}).unwrap().dataset;
    for (ca, cb) in a.configurations.iter().zip(&b.configurations) {
        for (fa, fb) in ca.frames.iter().zip(&cb.frames) {
            assert_eq!(fa.image, fb.image);
        }
    }
    assert_eq!(a.ground_truth, b.ground_truth);
}

#[test]
fn one_configuration_is_refused() {
    let src = ObjectSource::parse("laptop").unwrap();
    let opts = small(1);
    let obj = load_object(&src, &opts).unwrap();
    let err = synthesize(&obj, &src, &opts, &|_, _| {})
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("at least 2"), "{err}");
}
