//! The shared sample renders: the official layout, its conventions checked
//! by projection, and the PARIS copy of the same renders.

mod common;

use common::shared_datasets;
use screwsplat_data::*;
use screwsplat_math::JointKind;
use std::path::Path;

fn official(root: &Path) -> Dataset {
    read_dataset(&root.join("laptop-10040-blender-160x120")).expect("official sample reads")
}

#[test]
#[cfg_attr(
    shared_missing,
    ignore = "needs the sample data in ../shared beside the repository"
)]
fn reads_the_official_sample() {
    let root = shared_datasets("reads_the_official_sample");
    let ds = official(&root);
    assert_eq!(ds.format, Format::Official);
    assert_eq!(ds.configurations.len(), 5);
    for (k, c) in ds.configurations.iter().enumerate() {
        assert_eq!(c.name, format!("train/{k}"));
        assert_eq!(c.frames.len(), 48);
        for f in &c.frames {
            let i = f.camera.intrinsics;
            assert_eq!((i.width, i.height), (160, 120));
            assert_eq!(f.image.dimensions(), (160, 120));
            assert!((i.fx - 151.425).abs() < 1e-3 && (i.fy - 151.425).abs() < 1e-3);
            assert_eq!((i.cx, i.cy), (80.0, 60.0));
            assert_eq!(f.depth.as_ref().map(Vec::len), Some(160 * 120));
        }
        assert_eq!(c.frames[0].name, "image_000");
        assert_eq!(c.frames[47].name, "image_047");
    }
    let gt = ds.ground_truth.as_ref().expect("ground truth");
    assert_eq!(gt.joints.len(), 1);
    let j = &gt.joints[0];
    assert_eq!(j.kind, JointKind::Revolute);
    assert!(
        (j.axis - glam::DVec3::Y).length() < 1e-9,
        "axis {:?}",
        j.axis
    );
    assert_eq!(j.values.len(), 5);
    assert!((j.values[0] + 2.3387411976724017).abs() < 1e-12);
    assert_eq!(j.eval_values.len(), 9);
    assert!((j.point - glam::DVec3::new(0.026425, -0.002002, -0.029351)).length() < 1e-5);
    let values: Vec<f64> = ds
        .configurations
        .iter()
        .map(|c| c.values.as_ref().unwrap()[0])
        .collect();
    assert_eq!(values, j.values);

    // Eval folders: all nine are listed, five coincide with training states.
    assert_eq!(ds.eval.len(), 9);
    assert_eq!(ds.eval[0].name, "eval/0.0");
    assert_eq!(ds.eval[1].name, "eval/0.5");
    assert_eq!(
        ds.eval.iter().map(|c| c.frames.len()).sum::<usize>(),
        9 * 48
    );
    let unseen: Vec<&str> = ds.unseen_eval().iter().map(|c| c.name.as_str()).collect();
    assert_eq!(unseen, ["eval/0.5", "eval/1.5", "eval/2.5", "eval/3.5"]);

    // 27 sets in the nine eval folders, and the five training
    // configurations' copies of those in eval/<k>.0 (same joint values).
    assert_eq!(gt.samples.len(), 27 + 15);
    for s in &gt.samples {
        assert!(s.config.starts_with("eval/") || s.config.starts_with("train/"));
        assert_eq!(s.points.len(), 2048);
        let expect = if s.part == "movable_1" { Some(0) } else { None };
        assert_eq!(s.joint, expect, "{}", s.part);
    }
    let parts: Vec<&str> = gt
        .samples
        .iter()
        .filter(|s| s.config == "eval/0.0")
        .map(|s| s.part.as_str())
        .collect();
    assert_eq!(parts, ["movable_1", "static", "whole"]);
    for k in 0..5 {
        let train = format!("train/{k}");
        let copy = format!("eval/{k}.0");
        for part in ["movable_1", "static", "whole"] {
            let find = |c: &str| {
                gt.samples
                    .iter()
                    .find(|s| s.config == c && s.part == part)
                    .map(|s| &s.points)
            };
            assert!(find(&train).is_some(), "{train} {part}");
            assert_eq!(find(&train), find(&copy), "{train} {part}");
        }
    }

    let text = summary(&ds);
    println!("{text}");
    for needle in [
        "format: official",
        "train/0: 48 views, 160x120",
        "fx 151.425",
        "revolute",
        "-134.00°",
        "eval/0.5",
        "4 unseen",
        "whole (2048 points)",
    ] {
        assert!(
            text.contains(needle),
            "{needle:?} missing from the summary:\n{text}"
        );
    }
}

/// The conventions (world-to-camera OpenCV extrinsics, pixel centres at
/// +0.5, millimetre depth) agree with the geometry: surface samples taken at
/// the state of train/0 project onto object pixels, and the nearest sample
/// per pixel lies on (or, hidden, behind) the rendered depth. With pixel
/// centres at integers instead, under 5 % of those samples are within 2 mm.
#[test]
#[cfg_attr(
    shared_missing,
    ignore = "needs the sample data in ../shared beside the repository"
)]
fn official_sample_projects_consistently() {
    let root = shared_datasets("official_sample_projects_consistently");
    let ds = official(&root);
    let gt = ds.ground_truth.as_ref().unwrap();
    let whole = gt
        .samples
        .iter()
        .find(|s| s.config == "eval/0.0" && s.part == "whole")
        .expect("whole samples of eval/0.0");
    // eval/0.0 is the state of train/0.
    assert!(ds.is_training_state(ds.configuration("eval/0.0").unwrap()));
    let (mut inside, mut on_object) = (0usize, 0usize);
    let (mut with_depth, mut not_in_front, mut visible) = (0usize, 0usize, 0usize);
    for f in &ds.configurations[0].frames {
        let k = f.camera.intrinsics;
        let depth = f.depth.as_ref().unwrap();
        let at = |x: i64, y: i64| {
            if x < 0 || y < 0 || x >= k.width as i64 || y >= k.height as i64 {
                0.0
            } else {
                depth[(y * k.width as i64 + x) as usize] as f64
            }
        };
        // Per pixel, the nearest sample (the others are hidden behind it)
        // with its depth and the depth map interpolated at its position.
        let mut nearest = vec![(f64::INFINITY, 0.0); (k.width * k.height) as usize];
        for &p in &whole.points {
            let Some((u, v)) = f.camera.project_to_pixel(p) else {
                continue;
            };
            inside += 1;
            if f.image.get_pixel(u, v)[3] > 0 {
                on_object += 1;
            }
            let (uv, z) = f.camera.project(p).unwrap();
            let slot = &mut nearest[(v * k.width + u) as usize];
            if z >= slot.0 {
                continue;
            }
            // Depth is rendered at pixel centres (i + 0.5, j + 0.5).
            let (x, y) = (uv.x - 0.5, uv.y - 0.5);
            let (x0, y0) = (x.floor() as i64, y.floor() as i64);
            let (tx, ty) = (x - x0 as f64, y - y0 as f64);
            let c = [
                at(x0, y0),
                at(x0 + 1, y0),
                at(x0, y0 + 1),
                at(x0 + 1, y0 + 1),
            ];
            // Next to the silhouette interpolation would mix in background.
            let d = if c.iter().any(|&d| d <= 0.0) {
                0.0
            } else {
                (c[0] * (1.0 - tx) + c[1] * tx) * (1.0 - ty) + (c[2] * (1.0 - tx) + c[3] * tx) * ty
            };
            *slot = (z, d);
        }
        for &(z, d) in &nearest {
            if z.is_finite() && d > 0.0 {
                with_depth += 1;
                if z >= d - 0.002 {
                    not_in_front += 1;
                }
                if (z - d).abs() <= 0.002 {
                    visible += 1;
                }
            }
        }
    }
    let frac = |n: usize, of: usize| n as f64 / of as f64;
    println!(
        "object pixels {:.4}, behind or on the surface {:.4}, within 2 mm {:.4}",
        frac(on_object, inside),
        frac(not_in_front, with_depth),
        frac(visible, with_depth)
    );
    assert!(frac(on_object, inside) >= 0.95);
    assert!(frac(not_in_front, with_depth) >= 0.90);
    assert!(frac(visible, with_depth) >= 0.30);
}

#[test]
#[cfg_attr(
    shared_missing,
    ignore = "needs the sample data in ../shared beside the repository"
)]
fn reads_the_paris_sample_with_the_official_cameras() {
    let root = shared_datasets("reads_the_paris_sample_with_the_official_cameras");
    let ds = read_dataset(&root.join("laptop-10040-paris-160x120")).expect("PARIS sample reads");
    assert_eq!(ds.format, Format::Paris);
    let names: Vec<&str> = ds.configurations.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["start", "end"]);
    assert!(ds.eval.is_empty());
    let gt = ds.ground_truth.as_ref().unwrap();
    let j = &gt.joints[0];
    assert_eq!(j.kind, JointKind::Revolute);
    assert!((j.values[0] - (-89.7f64).to_radians()).abs() < 1e-9);
    assert!((j.values[1] - (-1.1f64).to_radians()).abs() < 1e-9);
    assert_eq!(ds.configurations[0].values, Some(vec![j.values[0]]));

    // The PARIS sample holds configurations 1 and 3 of the official renders.
    let off = official(&root);
    let oj = &off.ground_truth.as_ref().unwrap().joints[0];
    assert!((j.axis - oj.axis).length() < 1e-9);
    assert!((j.point - oj.point).length() < 1e-9);
    for (c, k) in ds.configurations.iter().zip([1, 3]) {
        assert_eq!(c.frames.len(), 48);
        let o = &off.configurations[k];
        assert!((c.values.as_ref().unwrap()[0] - o.values.as_ref().unwrap()[0]).abs() < 1e-9);
        for (f, g) in c.frames.iter().zip(&o.frames) {
            assert!(
                (f.camera.center() - g.camera.center()).length() < 1e-9,
                "frame {} of {}",
                f.name,
                c.name
            );
            assert!(common::camera_diff(&f.camera, &g.camera) < 1e-9);
        }
        // Same renders: the object masks agree.
        let a = c.frames[0].image.pixels().map(|p| p[3] > 0);
        let b = o.frames[0].image.pixels().map(|p| p[3] > 0);
        let differ = a.zip(b).filter(|(x, y)| x != y).count();
        assert!(differ < 50, "{differ} mask pixels differ");
    }
    assert!(summary(&ds).contains("-89.70°"));
}

#[test]
#[cfg_attr(
    shared_missing,
    ignore = "needs the sample data in ../shared beside the repository"
)]
fn single_configurations_of_the_sample_read_alone() {
    let root = shared_datasets("single_configurations_of_the_sample_read_alone");
    let folder = root.join("laptop-10040-blender-160x120/train/2");
    let ds = read_dataset(&folder).expect("one configuration reads");
    assert_eq!(ds.configurations.len(), 1);
    assert_eq!(ds.configurations[0].frames.len(), 48);
    let by_file = read_dataset(&folder.join("intrinsic.npy")).unwrap();
    assert_eq!(by_file.configurations[0].frames.len(), 48);
    let gt = read_dataset(&root.join("laptop-10040-blender-160x120/gt.json")).unwrap();
    assert_eq!(gt.configurations.len(), 5);
}
