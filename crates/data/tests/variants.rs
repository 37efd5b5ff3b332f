//! Variants of a dataset: fewer configurations and one-sided views, with
//! the ground truth kept consistent.

mod common;

use common::{frame, small_dataset};
use screwsplat_data::variant::{SPARSE_HALF_WIDTH_DEG, select_views};
use screwsplat_data::*;
use screwsplat_math::paper_rig;

/// Five configurations of the paper's 48-camera rig (tiny images), with a
/// revolute joint and samples at every configuration.
fn rig_dataset() -> Dataset {
    let mut ds = small_dataset();
    let rig = paper_rig(8, 6);
    ds.configurations = (0..5)
        .map(|k| Configuration {
            name: format!("train/{k}"),
            values: Some(vec![0.3 * k as f64]),
            frames: rig
                .iter()
                .enumerate()
                .map(|(v, cam)| Frame {
                    camera: *cam,
                    ..frame(k, v as u32, false)
                })
                .collect(),
        })
        .collect();
    let gt = ds.ground_truth.as_mut().unwrap();
    gt.joints[0].values = (0..5).map(|k| 0.3 * k as f64).collect();
    let s = gt.samples[0].clone();
    gt.samples = (0..5)
        .map(|k| SurfaceSamples {
            config: format!("train/{k}"),
            ..s.clone()
        })
        .collect();
    ds
}

#[test]
fn variants_parse_and_print_back() {
    for s in [
        "all",
        "k2:ends",
        "k2:1,3",
        "k3:0,2,4",
        "views:16",
        "views:16@180",
        "views:8@0/45",
    ] {
        let v: Variant = s.parse().unwrap();
        assert_eq!(v.to_string(), s);
        assert_eq!(v.to_string().parse::<Variant>().unwrap(), v);
    }
    assert_eq!("k2:1,3".parse::<Variant>().unwrap().tag(), "k2-1-3");
    assert_eq!("views:16".parse::<Variant>().unwrap().tag(), "views16");
    for bad in [
        "",
        "k2",
        "k2:1",
        "k2:1,1",
        "k1:0",
        "k2:a,b",
        "views:",
        "views:0",
        "views:16@x",
        "views:16@0/0",
        "sparse",
    ] {
        let e = bad.parse::<Variant>().unwrap_err();
        assert!(e.contains("variant"), "{bad}: {e}");
    }
}

#[test]
fn two_configurations_keep_their_values_and_samples() {
    let ds = rig_dataset();
    let v = "k2:1,3"
        .parse::<Variant>()
        .unwrap()
        .apply(&ds, 0.0)
        .unwrap();
    let names: Vec<&str> = v.configurations.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["train/1", "train/3"]);
    let gt = v.ground_truth.as_ref().unwrap();
    assert_eq!(gt.joints[0].values, vec![0.3, 0.3 * 3.0]);
    assert!(gt.joints[0].eval_values.is_empty());
    assert!(v.eval.is_empty());
    let sample_configs: Vec<&str> = gt.samples.iter().map(|s| s.config.as_str()).collect();
    assert_eq!(sample_configs, ["train/1", "train/3"]);
    let ends = Variant::Ends.apply(&ds, 0.0).unwrap();
    assert_eq!(ends.configurations[1].name, "train/4");
    assert_eq!(ends.ground_truth.unwrap().joints[0].values, vec![0.0, 1.2]);
    let e = "k2:1,7"
        .parse::<Variant>()
        .unwrap()
        .apply(&ds, 0.0)
        .unwrap_err();
    assert!(
        e.to_string().contains("configuration 7 does not exist"),
        "{e}"
    );
}

#[test]
fn one_sided_views_are_the_same_views_in_every_configuration() {
    let ds = rig_dataset();
    for front in [0.0, 180.0] {
        let v = select_views(&ds, 16, front, SPARSE_HALF_WIDTH_DEG).unwrap();
        let first: Vec<&str> = v.configurations[0]
            .frames
            .iter()
            .map(|f| f.name.as_str())
            .collect();
        assert_eq!(first.len(), 16);
        for c in &v.configurations {
            let names: Vec<&str> = c.frames.iter().map(|f| f.name.as_str()).collect();
            assert_eq!(names, first);
        }
        for f in &v.configurations[0].frames {
            let p = f.camera.center();
            let az = p.y.atan2(p.x).to_degrees();
            let gap = ((az - front + 180.0).rem_euclid(360.0) - 180.0).abs();
            assert!(gap <= 90.0 + 1e-6, "view {} at azimuth {az}", f.name);
        }
        // Original order is kept.
        let mut sorted = first.clone();
        sorted.sort();
        assert_eq!(sorted, first);
    }
    // The paper's rig has 4 elevations x 12 azimuths: 7 azimuths lie within
    // 90 degrees (inclusive) of a rig azimuth, so 28 views at most.
    let e = select_views(&ds, 29, 0.0, 90.0).unwrap_err();
    assert!(e.to_string().contains("only 28 views"), "{e}");
    let v: Variant = "views:16".parse().unwrap();
    assert_eq!(
        v.apply(&ds, 180.0).unwrap().configurations[0].frames.len(),
        16
    );
}
