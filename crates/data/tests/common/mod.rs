//! Helpers shared by the integration tests: the shared sample folder, a
//! small in-memory dataset, and writers of small files in other layouts.

#![allow(dead_code)]

use glam::DVec3;
use image::{GrayImage, Luma, Rgba, RgbaImage};
use screwsplat_data::npy::{NpyArray, NpyWriteType, write_npy};
use screwsplat_data::*;
use screwsplat_math::{Camera, Intrinsics, JointKind};
use std::path::{Path, PathBuf};

/// The shared sample datasets. The tests that call this are ignored where
/// `../shared` was absent at build time; a test that runs without them
/// (`SCREWSPLAT_REQUIRE_SHARED=1`) fails saying what is missing.
pub fn shared_datasets(test: &str) -> PathBuf {
    let p = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/datasets"
    ));
    assert!(
        p.is_dir(),
        "{test} needs the shared sample datasets at {}, which are missing",
        p.display()
    );
    p
}

pub const W: u32 = 8;
pub const H: u32 = 6;

pub fn intrinsics() -> Intrinsics {
    Intrinsics {
        fx: 10.0,
        fy: 11.0,
        cx: 4.0,
        cy: 3.0,
        width: W,
        height: H,
    }
}

/// A frame whose content depends on `(seed, view)`.
pub fn frame(seed: u32, view: u32, with_extras: bool) -> Frame {
    let a = view as f64 * 2.1 + seed as f64 * 0.3;
    let eye = DVec3::new(a.cos(), a.sin(), 0.4 + 0.1 * view as f64);
    let camera = Camera::look_at(intrinsics(), eye, DVec3::ZERO, DVec3::Z);
    let image = RgbaImage::from_fn(W, H, |x, y| {
        let v = (x * 31 + y * 17 + view * 7 + seed * 3) as u8;
        Rgba([
            v,
            v.wrapping_mul(3),
            255 - v,
            if (x + y) % 3 == 0 { 0 } else { 200 + x as u8 },
        ])
    });
    let depth = (0..W * H)
        .map(|i| {
            if i % 5 == 0 {
                0.0
            } else {
                0.3 + 0.0123 * i as f32 + 0.1 * view as f32
            }
        })
        .collect();
    let segmentation = GrayImage::from_fn(W, H, |x, y| {
        Luma([[0, 1, 255][((x + y + view) % 3) as usize]])
    });
    Frame {
        name: format!("image_{view:03}"),
        camera,
        image,
        mask: None,
        depth: with_extras.then_some(depth),
        segmentation: with_extras.then_some(segmentation),
    }
}

/// 2 training configurations x 3 frames of 8x6 images with depth and
/// segmentation, one eval configuration, a revolute joint and samples.
pub fn small_dataset() -> Dataset {
    let config = |name: &str, seed: u32, value: f64| Configuration {
        name: name.into(),
        values: Some(vec![value]),
        frames: (0..3).map(|v| frame(seed, v, true)).collect(),
    };
    let pts = |k: f64| {
        (0..10)
            .map(|i| DVec3::new(0.01 * i as f64, -0.2 * k, 0.123456 + k))
            .collect()
    };
    Dataset {
        source: PathBuf::new(),
        format: Format::Memory,
        configurations: vec![config("0", 0, -0.5), config("1", 1, 0.7)],
        eval: vec![config("0.5", 2, 0.1)],
        ground_truth: Some(GroundTruth {
            joints: vec![GtJoint {
                name: "hinge".into(),
                kind: JointKind::Revolute,
                axis: DVec3::new(0.0, 0.6, 0.8),
                point: DVec3::new(0.1, -0.2, 0.3),
                values: vec![-0.5, 0.7],
                eval_values: vec![0.1],
                limits: [-0.5, 0.7],
            }],
            samples: vec![
                SurfaceSamples {
                    config: "0".into(),
                    part: "static".into(),
                    joint: None,
                    points: pts(0.0),
                },
                SurfaceSamples {
                    config: "0".into(),
                    part: "movable_1".into(),
                    joint: Some(0),
                    points: pts(1.0),
                },
                SurfaceSamples {
                    config: "0.5".into(),
                    part: "whole".into(),
                    joint: None,
                    points: pts(2.0),
                },
            ],
        }),
        capture: None,
        left_out: Vec::new(),
    }
}

/// `small_dataset` with a copy of training configuration 1 as eval
/// configuration `1.0`, as the official layout keeps the training
/// configurations' surface samples.
pub fn small_dataset_with_train_copy() -> Dataset {
    let mut ds = small_dataset();
    let mut copy = ds.configurations[1].clone();
    copy.name = "1.0".into();
    ds.eval.push(copy);
    ds.ground_truth.as_mut().unwrap().joints[0].eval_values = vec![0.1, 0.7];
    ds
}

/// Writes `ds` in the official layout under `root` (`train/<k>`, `eval/<name>`,
/// `gt.json`), as the sample does.
pub fn write_official(ds: &Dataset, root: &Path) {
    let write_config = |c: &Configuration, dir: &Path| {
        std::fs::create_dir_all(dir.join("images")).unwrap();
        std::fs::create_dir_all(dir.join("extrinsics")).unwrap();
        std::fs::create_dir_all(dir.join("depths")).unwrap();
        let k = c.frames[0].camera.intrinsics.matrix_rows();
        let k = NpyArray::new(vec![3, 3], k.iter().flatten().copied().collect()).unwrap();
        write_npy(&dir.join("intrinsic.npy"), &k, NpyWriteType::F8).unwrap();
        for f in &c.frames {
            let id = f.name.strip_prefix("image_").unwrap();
            f.image
                .save(dir.join(format!("images/image_{id}.png")))
                .unwrap();
            let m = f.camera.world_to_camera.to_rows();
            let m = NpyArray::new(vec![4, 4], m.iter().flatten().copied().collect()).unwrap();
            write_npy(
                &dir.join(format!("extrinsics/image_{id}.npy")),
                &m,
                NpyWriteType::F8,
            )
            .unwrap();
            if let Some(d) = &f.depth {
                let mm: Vec<u16> = d.iter().map(|v| (v * 1000.0).round() as u16).collect();
                let img = image::ImageBuffer::<Luma<u16>, _>::from_raw(W, H, mm).unwrap();
                img.save(dir.join(format!("depths/depth_{id}.png")))
                    .unwrap();
            }
        }
        if let Some(v) = &c.values {
            let t = NpyArray::new(vec![v.len()], v.clone()).unwrap();
            write_npy(&dir.join("theta.npy"), &t, NpyWriteType::F4).unwrap();
        }
    };
    let mut train = Vec::new();
    for (i, c) in ds.configurations.iter().enumerate() {
        let d = format!("train/{i}");
        write_config(c, &root.join(&d));
        train.push(serde_json::json!({"dir": d, "theta": c.values}));
    }
    let mut eval = Vec::new();
    for c in &ds.eval {
        let d = format!("eval/{}", c.name);
        write_config(c, &root.join(&d));
        eval.push(serde_json::json!({"dir": d, "theta": c.values, "is_train_config": false}));
    }
    let gt = ds.ground_truth.as_ref().unwrap();
    for s in &gt.samples {
        let dir = if ds.eval.iter().any(|c| c.name == s.config) {
            format!("eval/{}", s.config)
        } else {
            format!("train/{}", s.config)
        };
        let a = NpyArray::new(
            vec![s.points.len(), 3],
            s.points.iter().flat_map(|p| p.to_array()).collect(),
        )
        .unwrap();
        write_npy(
            &root.join(dir).join(format!("point_cloud_{}.npy", s.part)),
            &a,
            NpyWriteType::F8,
        )
        .unwrap();
    }
    let joints: Vec<_> = gt
        .joints
        .iter()
        .map(|j| {
            serde_json::json!({
                "name": j.name, "type": j.kind.as_str(), "articulated": true,
                "axis": j.axis.to_array(), "point_closest_to_object_center": j.point.to_array(),
                "train_values": j.values, "eval_values": j.eval_values, "limits": j.limits,
            })
        })
        .collect();
    let gt_json = serde_json::json!({"train": train, "eval": eval, "joints": joints});
    std::fs::write(
        root.join("gt.json"),
        serde_json::to_string_pretty(&gt_json).unwrap(),
    )
    .unwrap();
}

/// Largest difference between two cameras' poses and intrinsics.
pub fn camera_diff(a: &Camera, b: &Camera) -> f64 {
    let ra = a.world_to_camera.to_rows();
    let rb = b.world_to_camera.to_rows();
    let pose = ra
        .iter()
        .flatten()
        .zip(rb.iter().flatten())
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    let (ka, kb) = (a.intrinsics, b.intrinsics);
    assert_eq!((ka.width, ka.height), (kb.width, kb.height));
    pose.max((ka.fx - kb.fx).abs())
        .max((ka.fy - kb.fy).abs())
        .max((ka.cx - kb.cx).abs())
        .max((ka.cy - kb.cy).abs())
}

/// Asserts that `err`'s message mentions every piece of `needles`.
pub fn assert_mentions(err: &DataError, needles: &[&str]) {
    let msg = err.to_string();
    for n in needles {
        assert!(
            msg.contains(n),
            "expected {n:?} in the error message: {msg}"
        );
    }
}

/// The error of a result that must have failed (without printing a whole
/// dataset when it did not).
pub fn expect_err<T>(r: Result<T, DataError>) -> DataError {
    match r {
        Ok(_) => panic!("expected an error, but the call succeeded"),
        Err(e) => e,
    }
}
