//! COLMAP models written by pycolmap, COLMAP's own bindings (an independent
//! writer), read back: the same cameras in text and binary, poses within
//! 1e-6 once the normalisation is undone, configurations from subfolders or
//! `configurations.json`, masks, undistortion, and bad input refused.
//!
//! The pycolmap tests need `python3` with `pycolmap` (`pip install
//! pycolmap`). Where it is missing they say so and pass, unless
//! `SCREWSPLAT_REQUIRE_PYTHON=1` is set, as CI sets it: then they fail.

use glam::{DMat3, DQuat, DVec3};
use image::{GrayImage, Luma, Rgba, RgbaImage};
use screwsplat_data::colmap::{normalisation, read_sparse, seed_points, sparse_dir};
use screwsplat_data::{DataError, Format, read_colmap, read_dataset};
use screwsplat_math::{Camera, Intrinsics, Rigid};
use serde_json::json;
use std::path::{Path, PathBuf};

#[path = "colmap/pycolmap.rs"]
mod pycolmap;

const W: u32 = 40;
const H: u32 = 30;

/// A capture: cameras 4 units from (1, 2, 3) on a ring, the capture's up
/// being -y, as COLMAP frames often are.
fn poses(n: usize) -> Vec<Rigid> {
    let k = pinhole();
    let centre = DVec3::new(1.0, 2.0, 3.0);
    (0..n)
        .map(|i| {
            let a = i as f64 / n as f64 * std::f64::consts::TAU;
            let eye = centre + 4.0 * DVec3::new(a.cos(), -0.6, a.sin()).normalize();
            Camera::look_at(k, eye, centre, -DVec3::Y).world_to_camera
        })
        .collect()
}

fn pinhole() -> Intrinsics {
    Intrinsics {
        fx: 45.0,
        fy: 47.0,
        cx: 20.5,
        cy: 14.0,
        width: W,
        height: H,
    }
}

fn qvec(r: &DMat3) -> [f64; 4] {
    let q = DQuat::from_mat3(r);
    [q.w, q.x, q.y, q.z]
}

fn pattern(seed: u32) -> RgbaImage {
    RgbaImage::from_fn(W, H, |x, y| {
        Rgba([
            (x * 6 + seed * 10) as u8,
            (y * 8) as u8,
            ((x + y) * 3) as u8,
            if x < 2 { 0 } else { 255 },
        ])
    })
}

/// A dataset root with `sparse/0` from `model` (pycolmap's text or binary
/// output) and the images of two configurations, `closed` and `open`, three
/// views each; camera 2 is SIMPLE_RADIAL with no distortion.
fn capture(tmp: &Path, kind: &str) -> (PathBuf, Vec<Rigid>) {
    let poses = poses(6);
    let k = pinhole();
    let images: Vec<serde_json::Value> = poses
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let config = if i < 3 { "closed" } else { "open" };
            json!({
                "id": i + 1,
                "camera_id": if i % 2 == 0 { 1 } else { 2 },
                "name": format!("{config}/view_{i}.png"),
                "qvec": qvec(&p.rotation),
                "tvec": p.translation.to_array(),
            })
        })
        .collect();
    let spec = json!({
        "cameras": [
            {"id": 1, "model": "PINHOLE", "width": W, "height": H,
             "params": [k.fx, k.fy, k.cx, k.cy]},
            {"id": 2, "model": "SIMPLE_RADIAL", "width": W, "height": H,
             "params": [k.fx, k.cx, k.cy, 0.0]},
        ],
        "images": images,
        "points": [{"xyz": [1.0, 2.5, 3.0], "rgb": [255, 0, 51]}],
    });
    let written = tmp.join("written");
    pycolmap::write_model(&spec.to_string(), &written);
    let root = tmp.join(format!("root-{kind}"));
    std::fs::create_dir_all(root.join("sparse")).unwrap();
    copy_dir(&written.join(kind), &root.join("sparse/0"));
    for (i, _) in poses.iter().enumerate() {
        let config = if i < 3 { "closed" } else { "open" };
        let p = root
            .join("images")
            .join(config)
            .join(format!("view_{i}.png"));
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        pattern(i as u32).save(&p).unwrap();
    }
    (root, poses)
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
}

#[test]
fn pycolmap_models_read_back_with_the_same_cameras_in_text_and_binary() {
    if !pycolmap::available("pycolmap_models_read_back_with_the_same_cameras_in_text_and_binary") {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let mut read = Vec::new();
    for kind in ["text", "binary"] {
        let (root, poses) = capture(tmp.path(), kind);
        let ds = read_dataset(&root).unwrap();
        assert_eq!(ds.format, Format::Colmap);
        let names: Vec<&str> = ds.configurations.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["closed", "open"]);
        let capture = ds
            .capture
            .expect("COLMAP datasets record their normalisation");
        let frames: Vec<_> = ds.configurations.iter().flat_map(|c| &c.frames).collect();
        assert_eq!(frames.len(), 6);
        for (i, (f, p)) in frames.iter().zip(&poses).enumerate() {
            assert_eq!(f.name, format!("view_{i}"));
            // Camera 2 is SIMPLE_RADIAL: one focal length.
            let k = if i % 2 == 0 {
                pinhole()
            } else {
                Intrinsics {
                    fy: pinhole().fx,
                    ..pinhole()
                }
            };
            assert_eq!(f.camera.intrinsics, k, "{kind} frame {i}");
            assert_eq!(
                f.image,
                pattern(i as u32),
                "no distortion: the image as it was"
            );
            // The capture's camera centre and axes, back through the
            // normalisation.
            let c2w = f.camera.camera_to_world();
            let centre = capture.point_from(c2w.translation);
            let truth = Camera::new(k, *p).camera_to_world();
            assert!(
                centre.distance(truth.translation) < 1e-6,
                "{kind} frame {i}: centre {centre} vs {}",
                truth.translation
            );
            for axis in [DVec3::X, DVec3::Y, DVec3::Z] {
                let d = capture.direction_from(c2w.rotation * axis);
                assert!(
                    (d - truth.rotation * axis).length() < 1e-6,
                    "{kind} frame {i}"
                );
            }
        }
        // Normalised: centred on what the cameras look at, a unit away, z up.
        let centres: Vec<DVec3> = frames
            .iter()
            .map(|f| f.camera.camera_to_world().translation)
            .collect();
        let mean = centres.iter().map(|c| c.length()).sum::<f64>() / 6.0;
        assert!((mean - 1.0).abs() < 1e-9, "{mean}");
        assert!(
            centres.iter().all(|c| c.z > 0.0),
            "cameras above the object"
        );
        let model = read_sparse(&sparse_dir(&root).unwrap()).unwrap();
        let seeds = seed_points(&model, &capture);
        assert_eq!(seeds.len(), 1);
        assert!(
            (capture.point_from(DVec3::from_array(seeds[0].0)) - DVec3::new(1.0, 2.5, 3.0))
                .length()
                < 1e-9
        );
        assert_eq!(seeds[0].1, [1.0, 0.0, 0.2]);
        read.push(frames.iter().map(|f| f.camera).collect::<Vec<_>>());
    }
    assert_eq!(read[0], read[1], "text and binary give the same cameras");
}

#[test]
fn configurations_json_assigns_images_and_masks_take_out_the_background() {
    if !pycolmap::available("configurations_json_assigns_images_and_masks_take_out_the_background")
    {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let (root, _) = capture(tmp.path(), "binary");
    // Every view in one configuration but view 5, left out.
    let names: Vec<String> = (0..5)
        .map(|i| format!("{}/view_{i}.png", if i < 3 { "closed" } else { "open" }))
        .collect();
    std::fs::write(
        root.join("configurations.json"),
        serde_json::to_vec(&json!({"configurations": [
            {"name": "b", "images": [names[3], names[4], names[0]]},
            {"name": "a", "images": [names[1], names[2]]},
        ]}))
        .unwrap(),
    )
    .unwrap();
    for name in &names {
        let p = root.join("masks").join(format!("{name}.png"));
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        GrayImage::from_fn(W, H, |x, _| Luma([if x < 20 { 0 } else { 255 }]))
            .save(&p)
            .unwrap();
    }
    let p = root.join("masks/open/view_4.png.png");
    std::fs::remove_file(&p).unwrap();
    let err = read_colmap(&root).map(|_| ()).unwrap_err().to_string();
    assert!(err.contains("view_4.png"), "view 4 has no mask: {err}");
    // A mask named as the image without its extension does as well.
    GrayImage::from_fn(W, H, |x, _| Luma([if x < 20 { 0 } else { 255 }]))
        .save(root.join("masks/open/view_4.png"))
        .unwrap();
    let ds = read_colmap(&root).unwrap();
    let got: Vec<(String, Vec<String>)> = ds
        .configurations
        .iter()
        .map(|c| {
            (
                c.name.clone(),
                c.frames.iter().map(|f| f.name.clone()).collect(),
            )
        })
        .collect();
    assert_eq!(
        got,
        [
            (
                "b".into(),
                vec!["view_0".into(), "view_3".into(), "view_4".into()]
            ),
            ("a".into(), vec!["view_1".into(), "view_2".into()]),
        ]
    );
    let f = &ds.configurations[0].frames[0];
    let rgb = f.rgb_over_white();
    assert_eq!(&rgb[..3], &[1.0, 1.0, 1.0], "masked out: white");
    let i = 25 * 3;
    assert!(rgb[i..i + 3] != [1.0, 1.0, 1.0], "kept");
}

#[test]
fn photos_left_out_are_named_and_a_misspelt_or_unregistered_configuration_refused() {
    let name = "photos_left_out_are_named_and_a_misspelt_or_unregistered_configuration_refused";
    if !pycolmap::available(name) {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let (root, _) = capture(tmp.path(), "text");
    assert_eq!(read_colmap(&root).unwrap().warnings(), Vec::<String>::new());

    // A photo of `open` that COLMAP did not register.
    pattern(9)
        .save(root.join("images/open/view_9.png"))
        .unwrap();
    let warnings = read_colmap(&root).unwrap().warnings();
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(
        warnings[0].contains("`open`") && warnings[0].contains("open/view_9.png"),
        "{warnings:?}"
    );

    // A configuration none of whose photos COLMAP registered.
    std::fs::create_dir_all(root.join("images/ajar")).unwrap();
    pattern(10)
        .save(root.join("images/ajar/view_10.png"))
        .unwrap();
    let err = read_colmap(&root).map(|_| ()).unwrap_err().to_string();
    assert!(
        err.contains("`ajar`") && err.contains("no registered image"),
        "{err}"
    );
    std::fs::remove_dir_all(root.join("images/ajar")).unwrap();

    // configurations.json: a registered view it leaves out, an unregistered
    // photo it names, and a name that is nowhere.
    let assign = |extra: &str| {
        std::fs::write(
            root.join("configurations.json"),
            serde_json::to_vec(&json!({"configurations": [
                {"name": "closed", "images": ["closed/view_0.png", "closed/view_1.png", "closed/view_2.png"]},
                {"name": "open", "images": ["open/view_3.png", "open/view_4.png", extra]},
            ]}))
            .unwrap(),
        )
        .unwrap();
    };
    assign("open/view_9.png");
    let warnings = read_colmap(&root).unwrap().warnings();
    assert_eq!(warnings.len(), 2, "{warnings:?}");
    assert!(
        warnings
            .iter()
            .any(|w| w.contains("`open`") && w.contains("open/view_9.png")),
        "{warnings:?}"
    );
    assert!(
        warnings
            .iter()
            .any(|w| w.contains("no configuration") && w.contains("open/view_5.png")),
        "{warnings:?}"
    );
    assign("open/veiw_9.png");
    let err = read_colmap(&root).map(|_| ()).unwrap_err().to_string();
    assert!(
        err.contains("veiw_9.png") && err.contains("misspelt"),
        "{err}"
    );
}

#[test]
fn distorted_images_are_undistorted_to_the_pinhole_camera() {
    if !pycolmap::available("distorted_images_are_undistorted_to_the_pinhole_camera") {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let k = pinhole();
    let k1 = 0.6;
    let poses = poses(2);
    let spec = json!({
        "cameras": [{"id": 1, "model": "SIMPLE_RADIAL", "width": W, "height": H,
                     "params": [k.fx, k.cx, k.cy, k1]}],
        "images": poses.iter().enumerate().map(|(i, p)| json!({
            "id": i + 1, "camera_id": 1, "name": format!("c{i}/v.png"),
            "qvec": qvec(&p.rotation), "tvec": p.translation.to_array()})).collect::<Vec<_>>(),
        "points": [],
    });
    let written = tmp.path().join("w");
    pycolmap::write_model(&spec.to_string(), &written);
    let root = tmp.path().join("root");
    copy_dir(&written.join("text"), &root.join("sparse"));
    // A smooth picture of the undistorted plane (intensity linear in the
    // normalised coordinates), drawn through the lens: the distorted pixel
    // (u, v) shows the undistorted point that maps onto it.
    let value = |x: f64, y: f64| 128.0 + 250.0 * x + 200.0 * y;
    let undistort = |xd: f64, yd: f64| {
        let (mut x, mut y) = (xd, yd);
        for _ in 0..50 {
            let s = 1.0 + k1 * (x * x + y * y);
            (x, y) = (xd / s, yd / s);
        }
        (x, y)
    };
    let distorted = RgbaImage::from_fn(W, H, |u, v| {
        let xd = (u as f64 + 0.5 - k.cx) / k.fx;
        let yd = (v as f64 + 0.5 - k.cy) / k.fx;
        let (x, y) = undistort(xd, yd);
        let g = value(x, y).round().clamp(0.0, 255.0) as u8;
        Rgba([g, g, g, 255])
    });
    for i in 0..2 {
        let p = root.join(format!("images/c{i}/v.png"));
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        distorted.save(&p).unwrap();
    }
    let ds = read_colmap(&root).unwrap();
    let f = &ds.configurations[0].frames[0];
    let ks = Intrinsics { fy: k.fx, ..k };
    assert_eq!(f.camera.intrinsics, ks);
    // Inside the image the undistorted picture is the plane's intensity at
    // the pinhole coordinates, within interpolation and rounding.
    let mut worst: f64 = 0.0;
    for v in 4..H - 4 {
        for u in 4..W - 4 {
            let x = (u as f64 + 0.5 - ks.cx) / ks.fx;
            let y = (v as f64 + 0.5 - ks.cy) / ks.fy;
            let want = value(x, y);
            if !(5.0..250.0).contains(&want) {
                continue;
            }
            let got = f.image.get_pixel(u, v)[0] as f64;
            worst = worst.max((got - want).abs());
        }
    }
    assert!(worst <= 2.0, "worst {worst}");
    // The image as it was is off by far more there.
    let mut raw: f64 = 0.0;
    for v in 4..H - 4 {
        for u in 4..W - 4 {
            let x = (u as f64 + 0.5 - ks.cx) / ks.fx;
            let y = (v as f64 + 0.5 - ks.cy) / ks.fy;
            if (5.0..250.0).contains(&value(x, y)) {
                raw = raw.max((distorted.get_pixel(u, v)[0] as f64 - value(x, y)).abs());
            }
        }
    }
    assert!(
        raw > 4.0 * worst.max(1.0),
        "the distortion is too weak to test: {raw} vs {worst}"
    );
}

#[test]
fn bad_models_are_refused_naming_what_is_wrong() {
    if !pycolmap::available("bad_models_are_refused_naming_what_is_wrong") {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let (root, _) = capture(tmp.path(), "binary");
    let sparse = root.join("sparse/0");
    let expect = |what: &str, f: &dyn Fn(&Path)| {
        let copy = tmp.path().join(format!("bad-{}", what.replace(' ', "-")));
        copy_dir(&sparse, &copy.join("sparse/0"));
        copy_dir_all(&root.join("images"), &copy.join("images"));
        f(&copy);
        let err: DataError = read_colmap(&copy).map(|_| ()).unwrap_err();
        let text = err.to_string();
        assert!(text.contains(what), "expected `{what}` in: {text}");
    };
    expect("truncated", &|r| {
        let p = r.join("sparse/0/images.bin");
        let b = std::fs::read(&p).unwrap();
        std::fs::write(&p, &b[..b.len() - 5]).unwrap();
    });
    expect("needs more than", &|r| {
        let p = r.join("sparse/0/cameras.bin");
        let mut b = std::fs::read(&p).unwrap();
        b[..8].copy_from_slice(&u64::MAX.to_le_bytes());
        std::fs::write(&p, &b).unwrap();
    });
    expect("view_4.png", &|r| {
        std::fs::remove_file(r.join("images/open/view_4.png")).unwrap();
    });
    expect("not in a configuration subfolder", &|r| {
        let p = r.join("sparse/0/images.bin");
        let b = std::fs::read(&p).unwrap();
        let at = b.windows(7).position(|w| w == b"closed/").unwrap();
        let mut b = b;
        b[at + 6] = b'_';
        std::fs::write(&p, &b).unwrap();
    });
    // Text files: a model that is not supported, and a rotation that is not one.
    let images = std::fs::read_to_string(tmp.path().join("written/text/images.txt")).unwrap();
    let text_root = |name: &str, cameras: &str, images: &str| {
        let r = tmp.path().join(name);
        std::fs::create_dir_all(r.join("sparse")).unwrap();
        copy_dir_all(&root.join("images"), &r.join("images"));
        std::fs::write(r.join("sparse/cameras.txt"), cameras).unwrap();
        std::fs::write(r.join("sparse/images.txt"), images).unwrap();
        read_colmap(&r).map(|_| ()).unwrap_err().to_string()
    };
    let two = "2 SIMPLE_PINHOLE 40 30 45 20 14\n";
    let one = images.as_str();
    let err = text_root(
        "fisheye",
        &format!("1 OPENCV_FISHEYE 40 30 45 47 20 14 0 0 0 0\n{two}"),
        one,
    );
    assert!(
        err.contains("OPENCV_FISHEYE") && err.contains("image_undistorter"),
        "{err}"
    );
    let err = text_root(
        "skew",
        "1 PINHOLE 40 30 45 47 20 14\n",
        "1 2 0 0 0 0 0 5 1 closed/view_0.png\n\n",
    );
    assert!(err.contains("norm 2") && err.contains("line 1"), "{err}");
    let err = text_root("nan", &format!("1 PINHOLE 40 30 NaN 47 20 14\n{two}"), one);
    assert!(err.contains("not finite"), "{err}");
    let err = text_root("params", &format!("1 PINHOLE 40 30 45 47 20\n{two}"), one);
    assert!(err.contains("PINHOLE has 4 parameters, found 3"), "{err}");
}

fn copy_dir_all(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        if e.file_type().unwrap().is_dir() {
            copy_dir_all(&e.path(), &to.join(e.file_name()));
        } else {
            std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
        }
    }
}

#[test]
fn the_normalisation_needs_cameras_that_look_at_something_together() {
    let k = pinhole();
    // Parallel optical axes: nothing in common to centre on.
    let parallel: Vec<Rigid> = (0..3)
        .map(|i| {
            Camera::look_at(
                k,
                DVec3::new(i as f64, 0.0, 0.0),
                DVec3::new(i as f64, 0.0, 5.0),
                -DVec3::Y,
            )
            .world_to_camera
        })
        .collect();
    assert!(normalisation(&parallel).unwrap_err().contains("parallel"));
    assert!(normalisation(&poses(4)).is_ok());
}
