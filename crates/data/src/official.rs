//! The official ScrewSplat layout.
//!
//! ```text
//! <root>/<k>/images/image_XXX.png        RGBA, alpha = object mask
//! <root>/<k>/extrinsics/image_XXX.npy    4x4 world-to-camera, OpenCV axes
//! <root>/<k>/intrinsic.npy               3x3 K
//! <root>/<k>/depths/depth_XXX.png        optional, uint16 millimetres
//! ```
//!
//! The configuration folders are `<root>/0..K-1`, or `<root>/train/0..K-1`
//! with unseen configurations in `<root>/eval/<value>/` (each also holding
//! `theta.npy` and `point_cloud_{static,movable_<i>,whole}.npy`) and the
//! ground truth in `<root>/gt.json`. `eval/screws.npy` is a pickled object
//! array and is ignored.
//!
//! Every eval folder listed in `gt.json` becomes an eval configuration,
//! including those marked `is_train_config` (same joint values as a
//! training configuration; their point clouds are the ground truth for
//! geometry at the training configurations). Callers that want unseen
//! configurations only use [`Dataset::unseen_eval`].

use crate::error::{DataError, read_json};
use crate::images::{self, DEPTH_PNG_SCALE, natural_cmp};
use crate::nerfstudio::stem;
use crate::npy::read_npy;
use crate::screwsplat::value_range;
use crate::validate::{Origins, validate_with};
use crate::{Configuration, Dataset, Format, Frame, GroundTruth, GtJoint, SurfaceSamples};
use glam::DVec3;
use rayon::prelude::*;
use screwsplat_math::JointKind;
use screwsplat_math::{Camera, Intrinsics, Rigid};
use serde::Deserialize;
use std::path::Path;

/// Name of the ground-truth file of the sample layout.
pub const GT_FILE: &str = "gt.json";

#[derive(Deserialize)]
struct GtFile {
    #[serde(default)]
    train: Vec<GtConfigEntry>,
    #[serde(default)]
    eval: Vec<GtConfigEntry>,
    #[serde(default)]
    joints: Vec<GtJointEntry>,
}

#[derive(Deserialize)]
struct GtConfigEntry {
    dir: String,
    #[serde(default)]
    theta: Option<Vec<f64>>,
}

#[derive(Deserialize)]
struct GtJointEntry {
    #[serde(default)]
    name: Option<String>,
    #[serde(rename = "type")]
    kind: String,
    #[serde(default)]
    articulated: Option<bool>,
    #[serde(default)]
    index_in_theta: Option<usize>,
    axis: [f64; 3],
    #[serde(default)]
    point_closest_to_object_center: Option<[f64; 3]>,
    #[serde(default)]
    point: Option<[f64; 3]>,
    #[serde(default)]
    origin: Option<[f64; 3]>,
    #[serde(default)]
    train_values: Option<Vec<f64>>,
    #[serde(default)]
    eval_values: Option<Vec<f64>>,
    #[serde(default)]
    limits: Option<[f64; 2]>,
}

/// A configuration folder (relative to the root) with its joint values
/// from `gt.json`, when given there.
type ConfigRef = (String, Option<Vec<f64>>);

/// Whether `dir` looks like an official root: `train/<n>/intrinsic.npy` or
/// `<n>/intrinsic.npy` for some number `n`.
pub fn looks_official(dir: &Path) -> bool {
    let numbered = |d: &Path| {
        numbered_folders(d)
            .map(|v| v.iter().any(|(_, has_k)| *has_k))
            .unwrap_or(false)
    };
    numbered(&dir.join("train")) || numbered(dir)
}

/// Numbered sub-folders in numeric order, each with whether it holds
/// `intrinsic.npy`.
fn numbered_folders(dir: &Path) -> Result<Vec<(String, bool)>, DataError> {
    let mut out: Vec<(u64, String, bool)> = list_dir(dir)?
        .into_iter()
        .filter_map(|(name, is_dir)| {
            let n = name.parse::<u64>().ok()?;
            let has_k = dir.join(&name).join("intrinsic.npy").is_file();
            is_dir.then_some((n, name, has_k))
        })
        .collect();
    out.sort();
    Ok(out.into_iter().map(|(_, n, k)| (n, k)).collect())
}

/// Names of the entries of a folder with whether each is a folder.
fn list_dir(dir: &Path) -> Result<Vec<(String, bool)>, DataError> {
    let entries = std::fs::read_dir(dir).map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            DataError::missing(dir, "expected a folder")
        } else {
            DataError::io(dir, e)
        }
    })?;
    let mut out = Vec::new();
    for e in entries {
        let e = e.map_err(|e| DataError::io(dir, e))?;
        let is_dir = e.path().is_dir();
        out.push((e.file_name().to_string_lossy().into_owned(), is_dir));
    }
    Ok(out)
}

/// Reads an official-layout dataset rooted at `root`.
pub fn read_official(root: &Path) -> Result<Dataset, DataError> {
    let gt_path = root.join(GT_FILE);
    let gt: Option<GtFile> = if gt_path.is_file() {
        Some(read_json(&gt_path, "expected the ground truth gt.json")?)
    } else {
        None
    };
    let (train_entries, eval_entries) = match &gt {
        Some(g) if !g.train.is_empty() => (
            g.train
                .iter()
                .map(|e| (e.dir.clone(), e.theta.clone()))
                .collect(),
            g.eval
                .iter()
                .map(|e| (e.dir.clone(), e.theta.clone()))
                .collect(),
        ),
        _ => (scan_train(root)?, scan_eval(root)?),
    };
    let read_all = |entries: &Vec<ConfigRef>, frames: Frames| {
        let mut configs = Vec::new();
        let mut paths = Vec::new();
        let mut samples = Vec::new();
        for (dir, theta) in entries {
            let folder = root.join(dir);
            let (mut c, s) = read_config_folder(&folder, dir, frames)?;
            if theta.is_some() {
                c.values = theta.clone();
            }
            configs.push(c);
            paths.push(folder);
            samples.extend(s);
        }
        Ok::<_, DataError>((configs, paths, samples))
    };
    let (mut configurations, train_paths, mut samples) =
        read_all(&train_entries, Frames::Required)?;
    let (mut eval, eval_read_paths, eval_samples) = read_all(&eval_entries, Frames::Optional)?;
    samples.extend(eval_samples);

    let (mut joints, theta_index) = match &gt {
        Some(g) => parse_joints(&gt_path, g, &configurations, &eval)?,
        None => (Vec::new(), Vec::new()),
    };
    // A configuration's theta lists every joint of the object, including
    // those held fixed (`"articulated": false`); keep the joints read.
    for c in configurations.iter_mut().chain(eval.iter_mut()) {
        if let Some(v) = &c.values
            && v.len() != joints.len()
            && !joints.is_empty()
            && theta_index.iter().all(|&i| i < v.len())
        {
            c.values = Some(theta_index.iter().map(|&i| v[i]).collect());
        }
    }
    // Configurations without theta take their values from the joints.
    if !joints.is_empty() {
        for (list, eval_side) in [(&mut configurations, false), (&mut eval, true)] {
            for (i, c) in list.iter_mut().enumerate() {
                if c.values.is_none() {
                    let v: Option<Vec<f64>> = joints
                        .iter()
                        .map(|j| {
                            let v = if eval_side { &j.eval_values } else { &j.values };
                            v.get(i).copied()
                        })
                        .collect();
                    c.values = v;
                }
            }
        }
    }
    // Eval folders rendered without images (`--eval-images none`) still
    // hold the surface samples of the training configurations' copies;
    // they lend them and are no eval configurations themselves. Only some
    // of them without images is damage, not that layout.
    let with_frames: Vec<bool> = eval.iter().map(|c| !c.frames.is_empty()).collect();
    if with_frames.iter().any(|&f| f)
        && let Some(i) = with_frames.iter().position(|&f| !f)
    {
        return Err(DataError::invalid(
            eval_read_paths[i].join("images"),
            "the configuration has no frames (no .png or .jpg images), \
             while other eval folders have images",
        ));
    }
    let (imageless, eval): (Vec<Configuration>, Vec<Configuration>) =
        eval.into_iter().partition(|c| c.frames.is_empty());
    let eval_paths: Vec<std::path::PathBuf> = eval_read_paths
        .into_iter()
        .zip(&with_frames)
        .filter_map(|(p, &keep)| keep.then_some(p))
        .collect();
    for j in &mut joints {
        if j.eval_values.len() == with_frames.len() {
            j.eval_values = j
                .eval_values
                .iter()
                .zip(&with_frames)
                .filter_map(|(&v, &keep)| keep.then_some(v))
                .collect();
        }
    }
    let lenders: Vec<&Configuration> = eval.iter().chain(&imageless).collect();
    lend_eval_samples(&configurations, &lenders, &mut samples);
    samples.retain(|s| !imageless.iter().any(|c| c.name == s.config));
    let ground_truth =
        (!joints.is_empty() || !samples.is_empty()).then_some(GroundTruth { joints, samples });
    let ds = Dataset {
        source: root.to_path_buf(),
        format: Format::Official,
        configurations,
        eval,
        ground_truth,
        capture: None,
        left_out: Vec::new(),
    };
    let gt_origin = if gt.is_some() {
        gt_path
    } else {
        root.to_path_buf()
    };
    validate_with(
        &ds,
        &Origins {
            train: train_paths,
            eval: eval_paths,
            ground_truth: gt_origin,
        },
    )?;
    Ok(ds)
}

/// The official layout stores the surface samples of the training
/// configurations in their eval copies (`eval/<k>.0`, with the same joint
/// values), not in `train/<k>`. Each training configuration without samples
/// of its own gets those of the eval configuration with the same values
/// (or, without values, the one named `<k>.0`), under its own name.
fn lend_eval_samples(
    train: &[Configuration],
    eval: &[&Configuration],
    samples: &mut Vec<SurfaceSamples>,
) {
    let same = |a: &Option<Vec<f64>>, b: &Option<Vec<f64>>| match (a, b) {
        (Some(a), Some(b)) => {
            a.len() == b.len()
                && a.iter()
                    .zip(b)
                    .all(|(x, y)| (x - y).abs() <= crate::SAME_VALUE_TOLERANCE)
        }
        _ => false,
    };
    let mut lent = Vec::new();
    for (k, c) in train.iter().enumerate() {
        if samples.iter().any(|s| s.config == c.name) {
            continue;
        }
        let copy = eval
            .iter()
            .find(|e| same(&e.values, &c.values))
            .or_else(|| {
                eval.iter().find(|e| {
                    let last = e.name.rsplit('/').next().unwrap_or(&e.name);
                    last.parse::<f64>() == Ok(k as f64)
                })
            });
        if let Some(e) = copy {
            lent.extend(
                samples
                    .iter()
                    .filter(|s| s.config == e.name)
                    .map(|s| SurfaceSamples {
                        config: c.name.clone(),
                        ..s.clone()
                    }),
            );
        }
    }
    samples.extend(lent);
}

/// Reads one official configuration folder (holding `intrinsic.npy`) as a
/// one-configuration dataset, e.g. new views of an object whose joint state
/// is to be estimated.
pub fn read_official_single(folder: &Path) -> Result<Dataset, DataError> {
    let name = stem(folder);
    let (config, samples) = read_config_folder(folder, &name, Frames::Required)?;
    let ds = Dataset {
        source: folder.to_path_buf(),
        format: Format::Official,
        configurations: vec![config],
        eval: Vec::new(),
        ground_truth: (!samples.is_empty()).then(|| GroundTruth {
            joints: Vec::new(),
            samples,
        }),
        capture: None,
        left_out: Vec::new(),
    };
    validate_with(
        &ds,
        &Origins {
            train: vec![folder.to_path_buf()],
            eval: Vec::new(),
            ground_truth: folder.to_path_buf(),
        },
    )?;
    Ok(ds)
}

fn scan_train(root: &Path) -> Result<Vec<ConfigRef>, DataError> {
    let train = root.join("train");
    let (base, prefix) = if train.is_dir() {
        (train, "train/")
    } else {
        (root.to_path_buf(), "")
    };
    let folders = numbered_folders(&base)?;
    if folders.iter().any(|(_, has_k)| *has_k) {
        // Every numbered folder is a configuration: one that cannot be
        // read must not silently drop out of the fit.
        for (name, has_k) in &folders {
            let folder = base.join(name);
            std::fs::read_dir(&folder).map_err(|e| DataError::io(&folder, e))?;
            if !has_k {
                return Err(DataError::missing(
                    folder.join("intrinsic.npy"),
                    &format!("configuration folder {prefix}{name} has no camera matrix"),
                ));
            }
        }
    }
    let names: Vec<String> = folders.into_iter().map(|(n, _)| n).collect();
    if names.is_empty() {
        return Err(DataError::invalid(
            &base,
            "no configuration folders (expected numbered folders 0..K-1, each with intrinsic.npy)",
        ));
    }
    Ok(names
        .into_iter()
        .map(|n| (format!("{prefix}{n}"), None))
        .collect())
}

fn scan_eval(root: &Path) -> Result<Vec<ConfigRef>, DataError> {
    let eval = root.join("eval");
    if !eval.is_dir() {
        return Ok(Vec::new());
    }
    let mut names: Vec<String> = list_dir(&eval)?
        .into_iter()
        .filter(|(n, d)| *d && eval.join(n).join("intrinsic.npy").is_file())
        .map(|(n, _)| n)
        .collect();
    // Eval folders are named by their position along the configurations.
    names.sort_by(|a, b| match (a.parse::<f64>(), b.parse::<f64>()) {
        (Ok(x), Ok(y)) => x.total_cmp(&y),
        _ => natural_cmp(a, b),
    });
    Ok(names
        .into_iter()
        .map(|n| (format!("eval/{n}"), None))
        .collect())
}

/// Whether a configuration folder must hold images.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Frames {
    Required,
    /// An eval folder may hold surface samples alone.
    Optional,
}

/// Reads a configuration folder and the surface samples stored in it
/// (with no frames when `frames_needed` is optional and it has no images).
fn read_config_folder(
    folder: &Path,
    name: &str,
    frames_needed: Frames,
) -> Result<(Configuration, Vec<SurfaceSamples>), DataError> {
    if !folder.is_dir() {
        return Err(DataError::missing(
            folder,
            "expected a configuration folder",
        ));
    }
    let k_path = folder.join("intrinsic.npy");
    let k = read_npy(&k_path)?
        .matrix3()
        .map_err(|m| DataError::invalid(&k_path, m))?;
    let images_dir = folder.join("images");
    if frames_needed == Frames::Optional && !has_images(&images_dir)? {
        return Ok((
            Configuration {
                name: name.to_string(),
                values: read_theta(folder)?,
                frames: Vec::new(),
            },
            read_point_clouds(folder, name)?,
        ));
    }
    let mut image_names: Vec<String> = list_dir(&images_dir)?
        .into_iter()
        .filter(|(n, d)| !*d && is_image(n))
        .map(|(n, _)| n)
        .collect();
    image_names.sort_by(|a, b| natural_cmp(a, b));
    if image_names.is_empty() {
        return Err(DataError::invalid(
            &images_dir,
            "the configuration has no frames (no .png or .jpg images)",
        ));
    }
    let depths_dir = folder.join("depths");
    let has_depths = depths_dir.is_dir();
    // One intrinsic.npy serves every image, so the sizes must agree; the
    // first image's header gives the size.
    let (w, h) = images::image_size(&images_dir.join(&image_names[0]))?;
    let results: Vec<Result<Frame, DataError>> = image_names
        .par_iter()
        .map(|file| {
            let image_path = images_dir.join(file);
            let image = images::load_rgba_sized(&image_path, (w, h), |iw, ih| {
                format!(
                    "image is {iw}x{ih} but {} is {w}x{h} (one intrinsic.npy serves all images)",
                    image_names[0]
                )
            })?;
            let intrinsics = Intrinsics::from_matrix_rows(k, w, h)
                .map_err(|m| DataError::invalid(&k_path, m))?;
            let frame_name = stem(&image_path);
            let ext_path = folder.join("extrinsics").join(format!("{frame_name}.npy"));
            let m = read_npy(&ext_path)?
                .matrix4()
                .map_err(|m| DataError::invalid(&ext_path, m))?;
            let pose = Rigid::from_rows(m).map_err(|e| {
                DataError::invalid(
                    &ext_path,
                    format!("not a rigid world-to-camera transform: {e}"),
                )
            })?;
            let mut depth = None;
            if has_depths {
                let depth_name = match frame_name.strip_prefix("image_") {
                    Some(id) => format!("depth_{id}.png"),
                    None => format!("{frame_name}.png"),
                };
                let p = depths_dir.join(depth_name);
                if p.is_file() {
                    let (d, dw, dh) = images::load_depth(&p, DEPTH_PNG_SCALE)?;
                    if (dw, dh) != (w, h) {
                        return Err(DataError::invalid(
                            &p,
                            format!("depth is {dw}x{dh} but image {file} is {w}x{h}"),
                        ));
                    }
                    depth = Some(d);
                }
            }
            Ok(Frame {
                name: frame_name,
                camera: Camera::new(intrinsics, pose),
                image,
                mask: None,
                depth,
                segmentation: None,
            })
        })
        .collect();
    let frames = results.into_iter().collect::<Result<Vec<_>, _>>()?;
    let values = read_theta(folder)?;
    let samples = read_point_clouds(folder, name)?;
    Ok((
        Configuration {
            name: name.to_string(),
            values,
            frames,
        },
        samples,
    ))
}

/// Whether `images_dir` exists and holds a .png or .jpg image.
fn has_images(images_dir: &Path) -> Result<bool, DataError> {
    if !images_dir.is_dir() {
        return Ok(false);
    }
    Ok(list_dir(images_dir)?
        .into_iter()
        .any(|(n, d)| !d && is_image(&n)))
}

/// Whether a file name is a .png or .jpg image's.
fn is_image(name: &str) -> bool {
    let lower = name.to_ascii_lowercase();
    [".png", ".jpg", ".jpeg"].iter().any(|e| lower.ends_with(e))
}

/// A folder's `theta.npy`: its joint values, when present.
fn read_theta(folder: &Path) -> Result<Option<Vec<f64>>, DataError> {
    let theta_path = folder.join("theta.npy");
    if !theta_path.is_file() {
        return Ok(None);
    }
    let t = read_npy(&theta_path)?;
    if t.shape.len() > 1 {
        return Err(DataError::invalid(
            &theta_path,
            format!(
                "expected a 1-D array of joint values, found shape {:?}",
                t.shape
            ),
        ));
    }
    Ok(Some(t.data))
}

/// `point_cloud_<part>.npy` files of a folder as surface samples.
fn read_point_clouds(folder: &Path, config: &str) -> Result<Vec<SurfaceSamples>, DataError> {
    let mut files: Vec<String> = list_dir(folder)?
        .into_iter()
        .filter(|(n, d)| !*d && n.starts_with("point_cloud_") && n.ends_with(".npy"))
        .map(|(n, _)| n)
        .collect();
    files.sort_by(|a, b| natural_cmp(a, b));
    let mut out = Vec::new();
    for file in files {
        let path = folder.join(&file);
        let part = file["point_cloud_".len()..file.len() - ".npy".len()].to_string();
        let joint = match part.as_str() {
            "static" | "whole" => None,
            p => match p
                .strip_prefix("movable_")
                .and_then(|i| i.parse::<usize>().ok())
            {
                Some(i) if i >= 1 => Some(i - 1),
                _ => {
                    return Err(DataError::invalid(
                        &path,
                        format!(
                            "unknown point cloud part {part:?} (expected static, whole or movable_<i> with i >= 1)"
                        ),
                    ));
                }
            },
        };
        let points = read_npy(&path)?
            .points()
            .map_err(|m| DataError::invalid(&path, m))?;
        out.push(SurfaceSamples {
            config: config.to_string(),
            part,
            joint,
            points,
        });
    }
    Ok(out)
}

/// The articulated joints of `gt.json`, with the index of each one's value
/// in a configuration's theta.
fn parse_joints(
    gt_path: &Path,
    gt: &GtFile,
    train: &[Configuration],
    eval: &[Configuration],
) -> Result<(Vec<GtJoint>, Vec<usize>), DataError> {
    let mut entries: Vec<(usize, &GtJointEntry)> = gt
        .joints
        .iter()
        .enumerate()
        .filter(|(_, j)| j.articulated != Some(false) && j.kind != "fixed")
        .collect();
    // Joint order must match the order of values in each configuration.
    if entries.iter().all(|(_, j)| j.index_in_theta.is_some()) {
        entries.sort_by_key(|(_, j)| j.index_in_theta);
    }
    let mut joints = Vec::new();
    let mut indices = Vec::new();
    for (slot, (i, e)) in entries.into_iter().enumerate() {
        let name = e.name.clone().unwrap_or_else(|| format!("joint_{i}"));
        let bad = |m: String| DataError::invalid(gt_path, format!("joints[{i}] ({name:?}): {m}"));
        let kind = JointKind::parse(&e.kind).ok_or_else(|| {
            bad(format!(
                "unknown joint type {:?} (expected revolute, continuous, prismatic or fixed)",
                e.kind
            ))
        })?;
        let point = e
            .point_closest_to_object_center
            .or(e.point)
            .or(e.origin)
            .ok_or_else(|| {
                bad("no point on the axis (point_closest_to_object_center, point or origin)".into())
            })?;
        let index = e.index_in_theta.unwrap_or(slot);
        indices.push(index);
        let from_configs = |configs: &[Configuration]| -> Option<Vec<f64>> {
            configs
                .iter()
                .map(|c| c.values.as_ref().and_then(|v| v.get(index).copied()))
                .collect()
        };
        let values = match &e.train_values {
            Some(v) => v.clone(),
            None => from_configs(train).ok_or_else(|| {
                bad("no train_values and not every training configuration has a theta".into())
            })?,
        };
        let eval_values = match &e.eval_values {
            Some(v) => v.clone(),
            None => from_configs(eval).unwrap_or_default(),
        };
        let axis = DVec3::from_array(e.axis);
        // Files store axes to limited precision; joints carry unit axes.
        let axis = if axis.length() > 0.0 {
            axis.normalize()
        } else {
            axis
        };
        joints.push(GtJoint {
            name,
            kind,
            axis,
            point: DVec3::from_array(point),
            limits: e.limits.unwrap_or_else(|| value_range(&values)),
            values,
            eval_values,
        });
    }
    Ok((joints, indices))
}
