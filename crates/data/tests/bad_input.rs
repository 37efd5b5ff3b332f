//! Bad input never panics: each error names the file (and the frame or
//! field) and says what is wrong.

mod common;

use common::{
    assert_mentions, expect_err, small_dataset, small_dataset_with_train_copy, write_official,
};
use screwsplat_data::npy::{NpyArray, NpyWriteType, write_npy};
use screwsplat_data::*;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use tempfile::TempDir;

/// A small dataset in our layout in a fresh temporary folder.
fn ours() -> (TempDir, PathBuf) {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("ds");
    write_dataset(&small_dataset(), &dir, &WriteMeta::default()).unwrap();
    (tmp, dir)
}

/// A small dataset in the official layout in a fresh temporary folder.
fn official() -> (TempDir, PathBuf) {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("off");
    write_official(&small_dataset(), &dir);
    (tmp, dir)
}

fn edit_json(path: &Path, f: impl FnOnce(&mut Value)) {
    let mut v: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    f(&mut v);
    std::fs::write(path, serde_json::to_string_pretty(&v).unwrap()).unwrap();
}

fn npy(path: &Path, shape: Vec<usize>, data: Vec<f64>) {
    write_npy(path, &NpyArray::new(shape, data).unwrap(), NpyWriteType::F8).unwrap();
}

#[test]
fn missing_folders_and_files() {
    let tmp = tempfile::tempdir().unwrap();
    let err = expect_err(read_dataset(&tmp.path().join("nope")));
    assert_mentions(&err, &["nope", "not found"]);

    let (_t, dir) = ours();
    std::fs::remove_file(dir.join("train/0/images/image_001.png")).unwrap();
    let err = expect_err(read_dataset(&dir));
    assert_mentions(
        &err,
        &[
            "images/image_001.png",
            "not found",
            "frame 1",
            "transforms.json",
        ],
    );

    let (_t, dir) = ours();
    std::fs::remove_dir_all(dir.join("train/1")).unwrap();
    let err = expect_err(read_dataset(&dir));
    assert_mentions(&err, &["train/1/transforms.json", "not found"]);

    let (_t, dir) = ours();
    std::fs::remove_file(dir.join("train/0/points/static.ply")).unwrap();
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &["static.ply", "not found"],
    );

    let (_t, dir) = ours();
    std::fs::remove_file(dir.join("train/0/depths/depth_002.png")).unwrap();
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &["depth_002.png", "not found", "depth_file_path"],
    );

    let (_t, dir) = official();
    std::fs::remove_file(dir.join("train/0/extrinsics/image_002.npy")).unwrap();
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &["extrinsics/image_002.npy", "not found"],
    );

    let (_t, dir) = official();
    std::fs::remove_dir_all(dir.join("eval/0.5")).unwrap();
    assert_mentions(&expect_err(read_dataset(&dir)), &["eval/0.5", "not found"]);

    let (_t, dir) = official();
    std::fs::remove_file(dir.join("train/1/intrinsic.npy")).unwrap();
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &["train/1/intrinsic.npy", "not found"],
    );

    // Without gt.json to list them, the numbered folders are the
    // configurations: one without its camera matrix is an error, not skipped.
    let (_t, dir) = official();
    std::fs::remove_file(dir.join("gt.json")).unwrap();
    std::fs::remove_file(dir.join("train/1/intrinsic.npy")).unwrap();
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &[
            "train/1/intrinsic.npy",
            "not found",
            "configuration folder train/1",
        ],
    );

    let empty = tmp.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let err = expect_err(read_dataset(&empty));
    assert_mentions(
        &err,
        &[
            "empty",
            "no dataset found",
            "articulation.json",
            "start/ and end/",
            "gt.json",
            "transforms.json",
        ],
    );

    let other = tmp.path().join("notes.txt");
    std::fs::write(&other, "hello").unwrap();
    assert_mentions(
        &expect_err(read_dataset(&other)),
        &["notes.txt", "not a dataset file"],
    );
}

#[test]
fn unreadable_images() {
    let (_t, dir) = ours();
    std::fs::write(dir.join("train/0/images/image_000.png"), b"not an image").unwrap();
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &["train/0/images/image_000.png", "cannot decode"],
    );

    let (_t, dir) = official();
    std::fs::write(
        dir.join("train/1/images/image_001.png"),
        [0x89, b'P', b'N', b'G', 0, 0],
    )
    .unwrap();
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &["train/1/images/image_001.png", "cannot decode"],
    );

    // Depth must be 16-bit and segmentation 8-bit grey: other encodings
    // would silently change the values.
    let (_t, dir) = ours();
    image::GrayImage::new(common::W, common::H)
        .save(dir.join("train/0/depths/depth_001.png"))
        .unwrap();
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &["depth_001.png", "16-bit"],
    );

    let (_t, dir) = ours();
    image::RgbImage::new(common::W, common::H)
        .save(dir.join("train/1/segmentation/seg_000.png"))
        .unwrap();
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &["seg_000.png", "8-bit greyscale"],
    );

    let (_t, dir) = ours();
    image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::new(4, 4)
        .save(dir.join("train/1/depths/depth_000.png"))
        .unwrap();
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &["depth_000.png", "depth is 4x4", "8x6"],
    );
}

#[test]
fn malformed_json() {
    let (_t, dir) = ours();
    let path = dir.join("train/0/transforms.json");
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, &text[..text.len() / 2]).unwrap();
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &["train/0/transforms.json", "invalid JSON", "line"],
    );

    let (_t, dir) = ours();
    std::fs::write(
        dir.join("articulation.json"),
        "{\n  \"format\": \"screwsplat-articulation/1\",\n  \"configurations\": [,]\n}\n",
    )
    .unwrap();
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &["articulation.json", "invalid JSON", "line 3 column"],
    );

    let (_t, dir) = ours();
    edit_json(&dir.join("train/1/transforms.json"), |v| {
        v["frames"][2]["transform_matrix"] = json!([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]])
    });
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &[
            "train/1/transforms.json",
            "unexpected JSON content",
            "length 3",
            "line",
        ],
    );

    let (_t, dir) = ours();
    edit_json(&dir.join("articulation.json"), |v| {
        v["format"] = json!("screwsplat-articulation/9")
    });
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &[
            "articulation.json",
            "screwsplat-articulation/9",
            "not supported",
        ],
    );

    let (_t, dir) = ours();
    edit_json(&dir.join("articulation.json"), |v| {
        v["configurations"][0]["dir"] = json!("../elsewhere")
    });
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &[
            "articulation.json",
            "configurations[0].dir",
            "not a relative path",
        ],
    );

    let (_t, dir) = official();
    std::fs::write(dir.join("gt.json"), "{\"train\": [{\"dir\": \"train/0\"}").unwrap();
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &["gt.json", "invalid JSON", "line 1"],
    );
}

#[test]
fn cameras_that_are_not_rigid() {
    let (_t, dir) = ours();
    edit_json(&dir.join("train/0/transforms.json"), |v| {
        let m = &mut v["frames"][1]["transform_matrix"];
        for r in 0..3 {
            for c in 0..3 {
                m[r][c] = json!(m[r][c].as_f64().unwrap() * 2.0);
            }
        }
    });
    let err = expect_err(read_dataset(&dir));
    assert_mentions(
        &err,
        &[
            "train/0/transforms.json",
            "frame 1",
            "image_001",
            "not a rigid transform",
            "orthonormal",
        ],
    );

    let (_t, dir) = ours();
    edit_json(&dir.join("eval/0.5/transforms.json"), |v| {
        v["frames"][0]["transform_matrix"][3] = json!([0, 0, 1, 1])
    });
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &["eval/0.5/transforms.json", "frame 0", "bottom row"],
    );

    // Finite but absurd translations, in both kinds of file.
    let (_t, dir) = ours();
    edit_json(&dir.join("train/1/transforms.json"), |v| {
        v["frames"][2]["transform_matrix"][0][3] = json!(1e30)
    });
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &["train/1", "image_002", "1.000e30 scene units", "broken"],
    );
    let (_t, dir) = official();
    let mut m: Vec<f64> = screwsplat_math::Rigid::IDENTITY
        .to_rows()
        .iter()
        .flatten()
        .copied()
        .collect();
    m[11] = 1e300;
    npy(&dir.join("train/0/extrinsics/image_001.npy"), vec![4, 4], m);
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &["train/0", "image_001", "1.000e300 scene units"],
    );

    // JSON cannot carry NaN, .npy can.
    let (_t, dir) = official();
    let mut m: Vec<f64> = screwsplat_math::Rigid::IDENTITY
        .to_rows()
        .iter()
        .flatten()
        .copied()
        .collect();
    m[6] = f64::NAN;
    npy(&dir.join("train/1/extrinsics/image_001.npy"), vec![4, 4], m);
    let err = expect_err(read_dataset(&dir));
    assert_mentions(
        &err,
        &[
            "train/1/extrinsics/image_001.npy",
            "not a rigid",
            "non-finite",
            "row 1, column 2",
        ],
    );

    let (_t, dir) = official();
    let mut m: Vec<f64> = screwsplat_math::Rigid::IDENTITY
        .to_rows()
        .iter()
        .flatten()
        .copied()
        .collect();
    m[0] = 1.5;
    npy(&dir.join("train/0/extrinsics/image_000.npy"), vec![4, 4], m);
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &["image_000.npy", "orthonormal"],
    );

    let (_t, dir) = official();
    npy(
        &dir.join("train/0/extrinsics/image_000.npy"),
        vec![3, 4],
        vec![0.0; 12],
    );
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &["image_000.npy", "expected shape (4, 4), found (3, 4)"],
    );

    let (_t, dir) = official();
    npy(
        &dir.join("train/0/intrinsic.npy"),
        vec![3, 3],
        vec![10.0, 0.0, 4.0, 0.0, f64::NAN, 3.0, 0.0, 0.0, 1.0],
    );
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &["train/0/intrinsic.npy", "non-finite"],
    );

    let (_t, dir) = ours();
    edit_json(&dir.join("train/0/transforms.json"), |v| {
        v["k1"] = json!(0.1)
    });
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &["transforms.json", "distortion k1"],
    );

    let (_t, dir) = ours();
    edit_json(&dir.join("train/0/transforms.json"), |v| {
        v["camera_model"] = json!("OPENCV_FISHEYE")
    });
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &["transforms.json", "OPENCV_FISHEYE", "not supported"],
    );
}

#[test]
fn npy_layouts_that_are_not_supported() {
    let header = |descr: &str, fortran: &str| {
        let h = format!("{{'descr': '{descr}', 'fortran_order': {fortran}, 'shape': (4, 4), }}\n");
        let mut b = b"\x93NUMPY\x01\x00".to_vec();
        b.extend_from_slice(&(h.len() as u16).to_le_bytes());
        b.extend_from_slice(h.as_bytes());
        b.extend_from_slice(&[0u8; 128]);
        b
    };
    for (bytes, expect) in [
        (header("<f8", "True"), "fortran_order"),
        (header(">f8", "False"), "big-endian"),
        (header("|O", "False"), "pickled"),
        (b"garbage".to_vec(), "not a .npy file"),
    ] {
        let (_t, dir) = official();
        std::fs::write(dir.join("train/0/extrinsics/image_001.npy"), bytes).unwrap();
        assert_mentions(&expect_err(read_dataset(&dir)), &["image_001.npy", expect]);
    }
}

/// A PNG that is only a signature, a header declaring `w` x `h` and the
/// first bytes of its pixels: no decoder can get past the header, so an error about its size proves the
/// header was read first.
fn png_header_only(path: &Path, w: u32, h: u32) {
    let mut ihdr = b"IHDR".to_vec();
    ihdr.extend(w.to_be_bytes());
    ihdr.extend(h.to_be_bytes());
    ihdr.extend([8, 6, 0, 0, 0]);
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    png.extend(13u32.to_be_bytes());
    png.extend(&ihdr);
    png.extend(crc32fast::hash(&ihdr).to_be_bytes());
    // The start of the pixel data (the decoder reads up to it for the
    // header), then nothing.
    let idat = b"IDAT\x78\x9c".to_vec();
    png.extend(2u32.to_be_bytes());
    png.extend(&idat);
    png.extend(crc32fast::hash(&idat).to_be_bytes());
    std::fs::write(path, png).unwrap();
}

#[test]
fn image_sizes_are_checked_from_the_header_before_decoding() {
    let (_t, dir) = official();
    png_header_only(&dir.join("train/0/images/image_002.png"), 9000, 9000);
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &["image_002.png", "9000x9000", "one intrinsic.npy"],
    );

    let (_t, dir) = ours();
    png_header_only(&dir.join("train/1/images/image_001.png"), 9000, 9000);
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &["image_001.png", "9000x9000", "w = 8, h = 6"],
    );

    // Beyond any sane size, whatever the intrinsics say.
    let (_t, dir) = official();
    png_header_only(&dir.join("train/0/images/image_000.png"), 40000, 6);
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &["image_000.png", "40000x6", "larger than 16384"],
    );
}

#[cfg(unix)]
#[test]
fn links_that_loop_or_dangle_say_so() {
    let (_t, dir) = ours();
    let image = dir.join("train/0/images/image_001.png");
    std::fs::remove_file(&image).unwrap();
    std::os::unix::fs::symlink("image_001.png", &image).unwrap();
    let err = expect_err(read_dataset(&dir));
    assert_mentions(&err, &["image_001.png", "symbolic links"]);
    assert!(!err.to_string().contains("not found"), "{err}");

    let (_t, dir) = ours();
    let image = dir.join("train/0/images/image_001.png");
    std::fs::remove_file(&image).unwrap();
    std::os::unix::fs::symlink("elsewhere.png", &image).unwrap();
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &[
            "image_001.png",
            "a symbolic link to elsewhere.png, which does not exist",
        ],
    );

    let tmp = tempfile::tempdir().unwrap();
    let looped = tmp.path().join("loop");
    std::os::unix::fs::symlink("loop", &looped).unwrap();
    let err = expect_err(read_dataset(&looped));
    assert_mentions(&err, &["loop", "symbolic links"]);
}

#[test]
fn images_without_alpha_or_mask_are_warned_about() {
    let (_t, dir) = ours();
    assert_eq!(read_dataset(&dir).unwrap().warnings(), Vec::<String>::new());
    for i in 0..2 {
        let path = dir.join(format!("train/0/images/image_00{i}.png"));
        let rgb = image::open(&path).unwrap().to_rgb8();
        rgb.save(&path).unwrap();
    }
    let ds = read_dataset(&dir).unwrap();
    assert_eq!(ds.unmasked_frames(), 2);
    let warnings = ds.warnings();
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(warnings[0].starts_with("2 of "), "{}", warnings[0]);
    assert!(warnings[0].contains("no alpha channel"), "{}", warnings[0]);
}

#[test]
fn image_sizes_that_disagree_with_intrinsics() {
    let (_t, dir) = ours();
    edit_json(&dir.join("train/1/transforms.json"), |v| v["w"] = json!(16));
    let err = expect_err(read_dataset(&dir));
    assert_mentions(&err, &["train/1/images/image_000.png", "8x6", "w = 16"]);

    let (_t, dir) = ours();
    edit_json(&dir.join("train/0/transforms.json"), |v| {
        v["frames"][2]["h"] = json!(5)
    });
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &["train/0/images/image_002.png", "h = 5"],
    );

    let (_t, dir) = official();
    image::RgbaImage::new(10, 6)
        .save(dir.join("train/0/images/image_002.png"))
        .unwrap();
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &["train/0/images/image_002.png", "10x6", "one intrinsic.npy"],
    );

    let mut ds = small_dataset();
    ds.source = PathBuf::from("memory");
    ds.configurations[1].frames[0].camera.intrinsics.width = 9;
    let err = expect_err(validate(&ds));
    assert_mentions(&err, &["memory/1", "image_000", "8x6", "9x6"]);
}

#[test]
fn configurations_without_frames() {
    let (_t, dir) = ours();
    edit_json(&dir.join("train/1/transforms.json"), |v| {
        v["frames"] = json!([])
    });
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &["train/1/transforms.json", "no frames"],
    );

    // One eval folder without images while another has them is damage
    // (without any, it is the layout of eval folders that hold surface
    // samples alone).
    let tmp = tempfile::tempdir().unwrap();
    write_official(&small_dataset_with_train_copy(), tmp.path());
    for e in std::fs::read_dir(tmp.path().join("eval/0.5/images")).unwrap() {
        std::fs::remove_file(e.unwrap().path()).unwrap();
    }
    assert_mentions(
        &expect_err(read_dataset(tmp.path())),
        &["eval/0.5/images", "no frames", "other eval folders"],
    );

    let tmp = tempfile::tempdir().unwrap();
    for s in ["start", "end"] {
        std::fs::create_dir_all(tmp.path().join(s).join("train")).unwrap();
        std::fs::write(
            tmp.path().join(s).join("camera_train.json"),
            r#"{"K": [[10, 0, 4], [0, 10, 3], [0, 0, 1]]}"#,
        )
        .unwrap();
    }
    assert_mentions(
        &expect_err(read_dataset(tmp.path())),
        &["start/camera_train.json", "no frames"],
    );

    let mut ds = small_dataset();
    ds.source = PathBuf::from("memory");
    ds.eval[0].frames.clear();
    assert_mentions(&expect_err(validate(&ds)), &["memory/0.5", "has no frames"]);
    ds.configurations.clear();
    assert_mentions(
        &expect_err(validate(&ds)),
        &["memory", "no training configurations"],
    );
}

#[test]
fn unknown_joint_types() {
    let (_t, dir) = ours();
    edit_json(&dir.join("articulation.json"), |v| {
        v["joints"][0]["type"] = json!("screw")
    });
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &[
            "articulation.json",
            "joints[0]",
            "hinge",
            "unknown joint type \"screw\"",
        ],
    );

    let (_t, dir) = official();
    edit_json(&dir.join("gt.json"), |v| {
        v["joints"][0]["type"] = json!("helical")
    });
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &["gt.json", "joints[0]", "unknown joint type \"helical\""],
    );

    let tmp = tempfile::tempdir().unwrap();
    let trans = tmp.path().join("trans.json");
    std::fs::write(
        &trans,
        r#"{"trans_info": {"axis": {"o": [0, 0, 0], "d": [0, 0, 1]}, "type": "twist"}}"#,
    )
    .unwrap();
    assert_mentions(
        &expect_err(read_paris(tmp.path())),
        &["trans.json", "unknown joint type \"twist\""],
    );
}

#[test]
fn joint_value_counts_that_do_not_match() {
    let (_t, dir) = ours();
    edit_json(&dir.join("articulation.json"), |v| {
        v["joints"][0]["values"] = json!([0.1])
    });
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &[
            "articulation.json",
            "hinge",
            "1 values",
            "2 training configurations",
        ],
    );

    let (_t, dir) = ours();
    edit_json(&dir.join("articulation.json"), |v| {
        v["joints"][0]["eval_values"] = json!([0.1, 0.2, 0.3])
    });
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &[
            "articulation.json",
            "3 eval values",
            "1 eval configurations",
        ],
    );

    let (_t, dir) = ours();
    edit_json(&dir.join("articulation.json"), |v| {
        v["configurations"][1]["values"] = json!([0.1, 0.2])
    });
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &["train/1", "2 joint values", "1 ground-truth joints"],
    );

    let (_t, dir) = official();
    edit_json(&dir.join("gt.json"), |v| {
        v["joints"][0]["train_values"] = json!([0.0, 0.1, 0.2])
    });
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &["gt.json", "3 values", "2 training configurations"],
    );

    let (_t, dir) = ours();
    edit_json(&dir.join("articulation.json"), |v| {
        v["joints"][0]["axis"] = json!([0, 2, 0])
    });
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &["articulation.json", "axis", "not a finite unit vector"],
    );

    let (_t, dir) = ours();
    edit_json(&dir.join("articulation.json"), |v| {
        v["samples"][0]["config"] = json!("train/7")
    });
    assert_mentions(
        &expect_err(read_dataset(&dir)),
        &[
            "articulation.json",
            "train/7",
            "configuration the dataset does not have",
        ],
    );
}

#[test]
fn datasets_that_cannot_be_written() {
    let tmp = tempfile::tempdir().unwrap();
    let mut ds = small_dataset();
    ds.configurations[0].frames[1].name = "image_000".into();
    let err = expect_err(write_dataset(
        &ds,
        &tmp.path().join("a"),
        &WriteMeta::default(),
    ));
    assert_mentions(
        &err,
        &["transforms.json", "two frames are named \"image_000\""],
    );

    let mut ds = small_dataset();
    ds.configurations[0].frames[1].name = "../escape".into();
    let err = expect_err(write_dataset(
        &ds,
        &tmp.path().join("b"),
        &WriteMeta::default(),
    ));
    assert_mentions(&err, &["\"../escape\"", "cannot be a file name"]);

    let mut ds = small_dataset();
    ds.ground_truth.as_mut().unwrap().samples[0].config = "missing".into();
    let err = expect_err(write_dataset(
        &ds,
        &tmp.path().join("c"),
        &WriteMeta::default(),
    ));
    assert_mentions(
        &err,
        &["\"missing\"", "configuration the dataset does not have"],
    );

    let err = expect_err(write_dataset(
        &small_dataset(),
        &tmp.path().join("no/such/parent/d"),
        &WriteMeta::default(),
    ));
    assert_mentions(&err, &["no/such/parent", "not found"]);
    // Nothing was left behind by the failed writes.
    assert_eq!(std::fs::read_dir(tmp.path()).unwrap().count(), 0);
}
