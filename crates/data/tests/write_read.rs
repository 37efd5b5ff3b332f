//! Writing our layout and reading it back, atomic writes, and the small
//! file formats (npy, ply) through real files.

mod common;

use common::{camera_diff, small_dataset, small_dataset_with_train_copy, write_official};
use glam::DVec3;
use screwsplat_data::npy::{NpyArray, NpyWriteType, read_npy, write_npy};
use screwsplat_data::ply::{read_ply, write_ply};
use screwsplat_data::*;
use screwsplat_math::Camera;
use std::path::Path;

fn meta() -> WriteMeta {
    WriteMeta {
        object: "test-hinge".into(),
        placement: serde_json::json!({"scale": 0.25}),
        extra: serde_json::json!({"note": "made in a test"}),
        overwrite: false,
    }
}

/// (configuration, part) of each set of surface samples, in order.
fn sample_parts(gt: &GroundTruth) -> Vec<(&str, &str)> {
    gt.samples
        .iter()
        .map(|s| (s.config.as_str(), s.part.as_str()))
        .collect()
}

/// Asserts that `b` (read back) holds the content of `a` (in memory).
fn assert_same_content(a: &Dataset, b: &Dataset, depth_tol: f32) {
    let pairs = a
        .configurations
        .iter()
        .zip(&b.configurations)
        .chain(a.eval.iter().zip(&b.eval));
    assert_eq!(a.configurations.len(), b.configurations.len());
    assert_eq!(a.eval.len(), b.eval.len());
    for (ca, cb) in pairs {
        assert_eq!(ca.values, cb.values);
        assert_eq!(ca.frames.len(), cb.frames.len());
        for (fa, fb) in ca.frames.iter().zip(&cb.frames) {
            assert_eq!(fa.name, fb.name);
            assert!(
                camera_diff(&fa.camera, &fb.camera) < 1e-9,
                "camera of {}",
                fa.name
            );
            assert_eq!(fa.image, fb.image, "image of {}", fa.name);
            assert_eq!(fa.mask, fb.mask);
            // The official layout has no segmentation.
            if b.format != Format::Official {
                assert_eq!(fa.segmentation, fb.segmentation);
            }
            let (da, db) = (fa.depth.as_ref().unwrap(), fb.depth.as_ref().unwrap());
            for (x, y) in da.iter().zip(db) {
                assert!((x - y).abs() <= depth_tol, "depth {x} vs {y}");
            }
        }
    }
}

#[test]
fn round_trip_through_our_layout() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("hinge");
    let ds = small_dataset();
    write_dataset(&ds, &dir, &meta()).unwrap();
    for f in [
        "articulation.json",
        "train/0/transforms.json",
        "train/1/images/image_002.png",
        "train/1/depths/depth_002.png",
        "train/0/segmentation/seg_000.png",
        "train/0/points/static.ply",
        "train/0/points/movable_1.ply",
        "eval/0.5/transforms.json",
        "eval/0.5/points/whole.ply",
    ] {
        assert!(dir.join(f).is_file(), "{f} was not written");
    }
    let back = read_dataset(&dir).unwrap();
    assert_eq!(back.format, Format::Screwsplat);
    let names: Vec<&str> = back
        .configurations
        .iter()
        .map(|c| c.name.as_str())
        .collect();
    assert_eq!(names, ["train/0", "train/1"]);
    assert_eq!(back.eval[0].name, "eval/0.5");
    assert_same_content(&ds, &back, 0.0005);

    let (ga, gb) = (
        ds.ground_truth.as_ref().unwrap(),
        back.ground_truth.as_ref().unwrap(),
    );
    assert_eq!(ga.joints, gb.joints);
    assert_eq!(ga.samples.len(), gb.samples.len());
    let renamed = ["train/0", "train/0", "eval/0.5"];
    for ((sa, sb), config) in ga.samples.iter().zip(&gb.samples).zip(renamed) {
        assert_eq!(sb.config, config);
        assert_eq!((&sa.part, sa.joint), (&sb.part, sb.joint));
        for (p, q) in sa.points.iter().zip(&sb.points) {
            assert!((*p - *q).abs().max_element() < 1e-6);
        }
    }
    let (_, m) = read_screwsplat_with_meta(&dir).unwrap();
    assert_eq!(m, meta());

    // A dataset read back writes again to the same content, and the
    // transforms.json of each configuration opens on its own.
    let again = tmp.path().join("again");
    write_dataset(&back, &again, &meta()).unwrap();
    let third = read_dataset(&again.join("articulation.json")).unwrap();
    assert_same_content(&back, &third, 0.0);
    assert_eq!(third.ground_truth, back.ground_truth);
    let single = read_dataset(&again.join("train/1")).unwrap();
    assert_eq!(single.format, Format::Nerfstudio);
    assert_eq!(single.configurations[0].name, "1");
    // A lone transforms.json knows nothing of joint values.
    let mut expected = back.configurations[1].clone();
    expected.values = None;
    let expected = Dataset {
        configurations: vec![expected],
        eval: vec![],
        ..back.clone()
    };
    assert_same_content(&expected, &single, 0.0);
    assert!(summary(&back).contains("train/1: 3 views, 8x6"));
}

#[test]
fn transforms_json_is_plain_nerfstudio() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = small_dataset();
    write_dataset(&ds, &tmp.path().join("d"), &meta()).unwrap();
    let text = std::fs::read_to_string(tmp.path().join("d/train/0/transforms.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["camera_model"], "OPENCV");
    assert_eq!(v["fl_x"], 10.0);
    assert_eq!(v["fl_y"], 11.0);
    assert_eq!((v["w"].as_u64(), v["h"].as_u64()), (Some(8), Some(6)));
    for k in ["k1", "k2", "p1", "p2"] {
        assert_eq!(v[k], 0.0);
    }
    assert_eq!(v["depth_unit_scale_factor"], 0.001);
    let f = &v["frames"][1];
    assert_eq!(f["file_path"], "images/image_001.png");
    assert_eq!(f["depth_file_path"], "depths/depth_001.png");
    assert_eq!(f["segmentation_path"], "segmentation/seg_001.png");
    // camera-to-world in OpenGL axes: the camera looks down its -z.
    let m = &f["transform_matrix"];
    let col = |c: usize| {
        DVec3::new(
            m[0][c].as_f64().unwrap(),
            m[1][c].as_f64().unwrap(),
            m[2][c].as_f64().unwrap(),
        )
    };
    let cam = &ds.configurations[0].frames[1].camera;
    assert!((col(3) - cam.center()).length() < 1e-12);
    assert!(((-col(2)).dot(-cam.center().normalize()) - 1.0).abs() < 1e-9);
}

#[test]
fn frames_without_depth_or_segmentation_omit_them() {
    let tmp = tempfile::tempdir().unwrap();
    let mut ds = small_dataset();
    for c in ds.configurations.iter_mut().chain(ds.eval.iter_mut()) {
        for f in &mut c.frames {
            f.depth = None;
            f.segmentation = None;
        }
    }
    ds.ground_truth = None;
    let dir = tmp.path().join("plain");
    write_dataset(&ds, &dir, &meta()).unwrap();
    assert!(!dir.join("train/0/depths").exists());
    assert!(!dir.join("train/0/segmentation").exists());
    let text = std::fs::read_to_string(dir.join("train/0/transforms.json")).unwrap();
    assert!(!text.contains("depth_file_path") && !text.contains("segmentation_path"));
    let back = read_dataset(&dir).unwrap();
    assert!(back.ground_truth.is_none());
    assert!(
        back.configurations[0]
            .frames
            .iter()
            .all(|f| f.depth.is_none() && f.segmentation.is_none())
    );
}

#[test]
fn official_layout_written_by_hand_reads_back() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = small_dataset();
    write_official(&ds, tmp.path());
    let back = read_dataset(tmp.path()).unwrap();
    assert_eq!(back.format, Format::Official);
    assert_same_content(&ds, &back, 0.0005);
    let gt = back.ground_truth.unwrap();
    assert_eq!(gt.joints, ds.ground_truth.as_ref().unwrap().joints);
    assert_eq!(
        sample_parts(&gt),
        [
            ("train/0", "movable_1"),
            ("train/0", "static"),
            ("eval/0.5", "whole")
        ]
    );

    // Without gt.json the folders are found by scanning, and theta.npy
    // (single precision) gives the values.
    std::fs::remove_file(tmp.path().join("gt.json")).unwrap();
    let scanned = read_dataset(tmp.path()).unwrap();
    assert_eq!(scanned.configurations.len(), 2);
    assert_eq!(scanned.eval[0].name, "eval/0.5");
    assert!((scanned.configurations[1].values.as_ref().unwrap()[0] - 0.7).abs() < 1e-6);
    assert_eq!(scanned.unseen_eval().len(), 1);
}

/// Eval folders rendered without images (the renderer's
/// `--eval-images none`) are no eval configurations, but the surface
/// samples they hold for their training configurations are still read.
#[test]
fn official_eval_folders_without_images_lend_their_samples() {
    let tmp = tempfile::tempdir().unwrap();
    let mut ds = small_dataset_with_train_copy();
    let gt = ds.ground_truth.as_mut().unwrap();
    let mut lent = gt.samples[0].clone();
    lent.config = "1.0".into();
    gt.samples.push(lent.clone());
    write_official(&ds, tmp.path());
    // An empty images folder for one eval configuration and none at all
    // for the other.
    for e in std::fs::read_dir(tmp.path().join("eval/1.0/images")).unwrap() {
        std::fs::remove_file(e.unwrap().path()).unwrap();
    }
    std::fs::remove_dir_all(tmp.path().join("eval/0.5/images")).unwrap();
    let back = read_dataset(tmp.path()).unwrap();
    assert!(back.eval.is_empty());
    let gt = back.ground_truth.unwrap();
    assert!(gt.joints[0].eval_values.is_empty());
    assert_eq!(
        sample_parts(&gt),
        [
            ("train/0", "movable_1"),
            ("train/0", "static"),
            ("train/1", "static"),
        ]
    );
    let back_lent = gt.samples.iter().find(|s| s.config == "train/1").unwrap();
    assert_eq!(back_lent.points, lent.points);
    // A training folder without images is still an error.
    std::fs::remove_dir_all(tmp.path().join("train/1/images")).unwrap();
    let e = read_dataset(tmp.path()).unwrap_err().to_string();
    assert!(e.contains("train/1"), "{e}");
}

/// A joint held fixed while rendering (`"articulated": false`) still has a
/// value in every configuration's theta; the reader keeps the values of
/// the joints it reads.
#[test]
fn official_theta_of_fixed_joints_is_dropped() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = small_dataset();
    write_official(&ds, tmp.path());
    let path = tmp.path().join("gt.json");
    let mut gt: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    // The fixed joint comes first in theta.
    for list in ["train", "eval"] {
        for c in gt[list].as_array_mut().unwrap() {
            let v = c["theta"][0].clone();
            c["theta"] = serde_json::json!([0.0, v]);
        }
    }
    gt["joints"][0]["index_in_theta"] = 1.into();
    let mut fixed = gt["joints"][0].clone();
    fixed["name"] = "drawer_locked".into();
    fixed["articulated"] = false.into();
    fixed["index_in_theta"] = 0.into();
    gt["joints"].as_array_mut().unwrap().insert(0, fixed);
    std::fs::write(&path, serde_json::to_string(&gt).unwrap()).unwrap();
    let back = read_dataset(tmp.path()).unwrap();
    let gt = back.ground_truth.unwrap();
    assert_eq!(gt.joints.len(), 1);
    assert_eq!(gt.joints[0].name, "hinge");
    let values: Vec<Vec<f64>> = back
        .configurations
        .iter()
        .map(|c| c.values.clone().unwrap())
        .collect();
    assert_eq!(values, [vec![-0.5], vec![0.7]]);
    assert_eq!(back.eval[0].values, Some(vec![0.1]));
}

fn entries(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn writes_are_atomic() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("data");
    let ds = small_dataset();
    write_dataset(&ds, &dir, &meta()).unwrap();
    let before = std::fs::read(dir.join("articulation.json")).unwrap();

    // No overwrite: refused, old dataset untouched, nothing left behind.
    let mut changed = small_dataset();
    changed.configurations[0].values = Some(vec![-0.4]);
    changed.ground_truth.as_mut().unwrap().joints[0].values[0] = -0.4;
    let err = common::expect_err(write_dataset(&changed, &dir, &meta()));
    common::assert_mentions(&err, &["data", "not empty", "overwrite"]);
    assert_eq!(
        std::fs::read(dir.join("articulation.json")).unwrap(),
        before
    );
    assert_eq!(entries(tmp.path()), ["data"]);

    // A write that fails half-way (a depth that does not fit 16 bits)
    // leaves the old dataset intact, even with overwrite.
    let mut broken = changed.clone();
    broken.configurations[1].frames[2].depth.as_mut().unwrap()[3] = 70.0;
    let over = WriteMeta {
        overwrite: true,
        ..meta()
    };
    let err = common::expect_err(write_dataset(&broken, &dir, &over));
    common::assert_mentions(&err, &["depth_002.png", "16-bit"]);
    assert_eq!(
        std::fs::read(dir.join("articulation.json")).unwrap(),
        before
    );
    assert_eq!(entries(tmp.path()), ["data"]);
    assert_eq!(
        read_dataset(&dir).unwrap().configurations[0].values,
        Some(vec![-0.5])
    );

    // With overwrite a good dataset replaces the old one completely.
    write_dataset(&changed, &dir, &over).unwrap();
    assert_eq!(
        read_dataset(&dir).unwrap().configurations[0].values,
        Some(vec![-0.4])
    );
    assert_eq!(entries(tmp.path()), ["data"]);

    // An empty existing folder is simply filled.
    let empty = tmp.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    write_dataset(&ds, &empty, &meta()).unwrap();
    assert!(read_dataset(&empty).is_ok());
}

#[test]
fn leftover_partial_folders_are_not_datasets() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = small_dataset();
    // What an interrupted write leaves: the hidden temporary folder, with
    // or without articulation.json (it is written last).
    let done = tmp.path().join("done");
    write_dataset(&ds, &done, &meta()).unwrap();
    let partial = tmp.path().join(".target.partial-4242");
    std::fs::rename(&done, &partial).unwrap();
    let err = common::expect_err(read_dataset(&partial));
    common::assert_mentions(&err, &[".target.partial-4242", "unfinished"]);
    let err = common::expect_err(read_dataset(&partial.join("articulation.json")));
    common::assert_mentions(&err, &["unfinished"]);
    // The target itself was never created.
    let err = common::expect_err(read_dataset(&tmp.path().join("target")));
    common::assert_mentions(&err, &["target", "not found"]);
    // Even renamed, a folder without articulation.json is no dataset.
    std::fs::remove_file(partial.join("articulation.json")).unwrap();
    let renamed = tmp.path().join("renamed");
    std::fs::rename(&partial, &renamed).unwrap();
    let err = common::expect_err(read_dataset(&renamed));
    common::assert_mentions(&err, &["renamed", "no dataset found", "articulation.json"]);
    // A later write to the same target does not trip over leftovers.
    std::fs::create_dir(
        tmp.path()
            .join(format!(".target.partial-{}", std::process::id())),
    )
    .unwrap();
    write_dataset(&ds, &tmp.path().join("target"), &meta()).unwrap();
    assert_eq!(entries(tmp.path()), ["renamed", "target"]);
}

#[test]
fn npy_files_round_trip() {
    let tmp = tempfile::tempdir().unwrap();
    let a = NpyArray::new(
        vec![2, 2, 3],
        (0..12).map(|i| i as f64 * 0.1 - 0.35).collect(),
    )
    .unwrap();
    for (ty, tol) in [(NpyWriteType::F8, 0.0), (NpyWriteType::F4, 1e-7)] {
        let p = tmp.path().join(format!("{ty:?}.npy"));
        write_npy(&p, &a, ty).unwrap();
        let b = read_npy(&p).unwrap();
        assert_eq!(b.shape, a.shape);
        for (x, y) in a.data.iter().zip(&b.data) {
            assert!((x - y).abs() <= tol);
        }
    }
    let err = common::expect_err(read_npy(&tmp.path().join("absent.npy")));
    common::assert_mentions(&err, &["absent.npy", "not found"]);
}

#[test]
fn ply_files_round_trip() {
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("points.ply");
    let pts: Vec<DVec3> = (0..100)
        .map(|i| {
            DVec3::new(
                (i as f64 * 0.37).sin(),
                (i as f64).cos() * 0.5,
                i as f64 * 1e-3,
            )
        })
        .collect();
    write_ply(&p, &pts).unwrap();
    let back = read_ply(&p).unwrap();
    assert_eq!(back.len(), pts.len());
    for (a, b) in pts.iter().zip(&back) {
        assert!((*a - *b).abs().max_element() < 1e-6);
    }
    std::fs::write(&p, b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n1 1 1\n").unwrap();
    let err = common::expect_err(read_ply(&p));
    common::assert_mentions(&err, &["points.ply", "ends early"]);
}

#[test]
fn reads_blender_synthetic_transforms() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    std::fs::create_dir(dir.join("train")).unwrap();
    let f = common::frame(0, 0, false);
    f.image.save(dir.join("train/r_0.png")).unwrap();
    image::DynamicImage::ImageRgba8(f.image.clone())
        .to_rgb8()
        .save(dir.join("train/r_1.jpg"))
        .unwrap();
    let gl = f.camera.to_opengl_c2w().to_rows();
    let json = serde_json::json!({
        "camera_angle_x": 0.6911112070083618,
        "frames": [
            {"file_path": "./train/r_0", "rotation": 0.01, "transform_matrix": gl},
            {"file_path": "./train/r_1", "transform_matrix": gl, "fl_x": 12.5},
        ]
    });
    std::fs::write(dir.join("transforms_train.json"), json.to_string()).unwrap();
    let ds = read_dataset(dir).unwrap();
    assert_eq!(ds.format, Format::Nerfstudio);
    let frames = &ds.configurations[0].frames;
    let k = frames[0].camera.intrinsics;
    let fx = 0.5 * 8.0 / (0.5f64 * 0.6911112070083618).tan();
    assert!((k.fx - fx).abs() < 1e-12 && (k.fy - fx).abs() < 1e-12);
    assert_eq!((k.cx, k.cy, k.width, k.height), (4.0, 3.0, 8, 6));
    assert!(camera_diff(&frames[0].camera, &Camera::new(k, f.camera.world_to_camera)) < 1e-12);
    assert_eq!(frames[0].image, f.image);
    // JPEG: opaque, and the per-frame focal length wins.
    assert_eq!(frames[1].name, "r_1");
    assert!(frames[1].image.pixels().all(|p| p[3] == 255));
    assert_eq!(frames[1].camera.intrinsics.fx, 12.5);
}
