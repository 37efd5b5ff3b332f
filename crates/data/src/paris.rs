//! The PARIS layout: two articulation states.
//!
//! ```text
//! <root>/{start,end}/{train,val,test}/NNNN.png
//! <root>/{start,end}/camera_{train,val,test}.json   {"K": 3x3, "NNNN": 4x4 camera-to-world OpenGL}
//! <root>/trans.json                                 ground truth (degrees for rotations)
//! ```
//!
//! Each state becomes one training configuration (`start`, `end`) made of
//! its `train` split. The `val` and `test` splits are not read: in PARIS
//! data they re-use views of the same two states (in the sample, exactly
//! poses of the train split), so they add neither configurations nor
//! unseen viewpoints worth the load time.

use crate::error::{DataError, read_json};
use crate::images::{self, natural_cmp};
use crate::screwsplat::value_range;
use crate::validate::{Origins, validate_with};
use crate::{Configuration, Dataset, Format, Frame, GroundTruth, GtJoint};
use glam::DVec3;
use rayon::prelude::*;
use screwsplat_math::JointKind;
use screwsplat_math::{Camera, Intrinsics};
use serde::Deserialize;
use std::collections::HashMap;
use std::path::Path;

/// The two states, in the order of the configurations.
pub const STATES: [&str; 2] = ["start", "end"];

#[derive(Deserialize)]
struct TransFile {
    trans_info: TransInfo,
}

#[derive(Deserialize)]
struct TransInfo {
    axis: Axis,
    #[serde(rename = "type")]
    kind: String,
    #[serde(default)]
    rotate: Option<LeftRight>,
    #[serde(default)]
    translate: Option<LeftRight>,
}

#[derive(Deserialize)]
struct Axis {
    o: [f64; 3],
    d: [f64; 3],
}

#[derive(Deserialize, Clone, Copy)]
struct LeftRight {
    l: f64,
    r: f64,
}

/// Whether `dir` holds PARIS `start/` and `end/` folders.
pub fn looks_paris(dir: &Path) -> bool {
    STATES.iter().all(|s| dir.join(s).is_dir())
}

/// Reads a PARIS dataset.
pub fn read_paris(root: &Path) -> Result<Dataset, DataError> {
    let trans_path = root.join("trans.json");
    let joint = if trans_path.is_file() {
        Some(read_trans(&trans_path)?)
    } else {
        None
    };
    let mut configurations = Vec::new();
    let mut paths = Vec::new();
    for (k, state) in STATES.iter().enumerate() {
        let folder = root.join(state);
        let mut c = read_state(&folder, "train")?;
        c.name = state.to_string();
        c.values = joint.as_ref().map(|j| vec![j.values[k]]);
        configurations.push(c);
        paths.push(folder);
    }
    let ds = Dataset {
        source: root.to_path_buf(),
        format: Format::Paris,
        configurations,
        eval: Vec::new(),
        ground_truth: joint.map(|j| GroundTruth {
            joints: vec![j],
            samples: Vec::new(),
        }),
        capture: None,
        left_out: Vec::new(),
    };
    validate_with(
        &ds,
        &Origins {
            train: paths,
            eval: Vec::new(),
            ground_truth: trans_path,
        },
    )?;
    Ok(ds)
}

fn read_trans(path: &Path) -> Result<GtJoint, DataError> {
    let t: TransFile = read_json(path, "expected the PARIS ground truth trans.json")?;
    let info = t.trans_info;
    let bad = |m: String| DataError::invalid(path, format!("trans_info: {m}"));
    let kind = JointKind::parse(&info.kind).ok_or_else(|| {
        bad(format!(
            "unknown joint type {:?} (expected rotate or translate)",
            info.kind
        ))
    })?;
    let values = match kind {
        JointKind::Revolute => {
            let lr = info
                .rotate
                .ok_or_else(|| bad("type rotate but no rotate.l/.r".into()))?;
            // PARIS stores rotations in degrees.
            [lr.l.to_radians(), lr.r.to_radians()]
        }
        JointKind::Prismatic => {
            let lr = info
                .translate
                .ok_or_else(|| bad("type translate but no translate.l/.r".into()))?;
            [lr.l, lr.r]
        }
    };
    let axis = DVec3::from_array(info.axis.d);
    if !(axis.is_finite() && axis.length() > 1e-12) {
        return Err(bad(format!("axis.d {:?} is not a direction", info.axis.d)));
    }
    Ok(GtJoint {
        name: "joint_0".into(),
        kind,
        axis: axis.normalize(),
        point: DVec3::from_array(info.axis.o),
        values: values.to_vec(),
        eval_values: Vec::new(),
        limits: value_range(&values),
    })
}

/// Reads one split of one state as a configuration.
fn read_state(folder: &Path, split: &str) -> Result<Configuration, DataError> {
    let json = folder.join(format!("camera_{split}.json"));
    let cams: HashMap<String, Vec<Vec<f64>>> = read_json(
        &json,
        "expected the PARIS cameras {\"K\": 3x3, \"NNNN\": 4x4}",
    )?;
    let bad = |m: String| DataError::invalid(&json, m);
    let k = cams.get("K").ok_or_else(|| bad("no \"K\" entry".into()))?;
    let k: [[f64; 3]; 3] = fixed(k).ok_or_else(|| bad("\"K\" is not a 3x3 matrix".into()))?;
    let mut names: Vec<&String> = cams.keys().filter(|n| *n != "K").collect();
    names.sort_by(|a, b| natural_cmp(a, b));
    if names.is_empty() {
        return Err(bad(
            "the configuration has no frames (no camera entries)".into()
        ));
    }
    let results: Vec<Result<Frame, DataError>> = names
        .par_iter()
        .map(|name| {
            let m: [[f64; 4]; 4] = fixed(&cams[*name])
                .ok_or_else(|| bad(format!("camera {name:?} is not a 4x4 matrix")))?;
            let image_path =
                images::resolve_with_extension(&folder.join(split), name).map_err(|p| {
                    DataError::missing(
                        p,
                        &format!("the image of camera {name:?} in {}", json.display()),
                    )
                })?;
            let image = images::load_rgba(&image_path)?;
            let (w, h) = image.dimensions();
            let intrinsics =
                Intrinsics::from_matrix_rows(k, w, h).map_err(|m| bad(format!("K: {m}")))?;
            let camera = Camera::from_opengl_c2w(intrinsics, m).map_err(|e| {
                bad(format!(
                    "camera {name:?} is not a rigid camera-to-world transform: {e}"
                ))
            })?;
            Ok(Frame {
                name: name.to_string(),
                camera,
                image,
                mask: None,
                depth: None,
                segmentation: None,
            })
        })
        .collect();
    let frames = results.into_iter().collect::<Result<Vec<_>, _>>()?;
    Ok(Configuration {
        name: String::new(),
        values: None,
        frames,
    })
}

/// A `Vec<Vec<f64>>` as an `N`x`M` array, when it has that shape.
fn fixed<const N: usize, const M: usize>(rows: &[Vec<f64>]) -> Option<[[f64; M]; N]> {
    if rows.len() != N || rows.iter().any(|r| r.len() != M) {
        return None;
    }
    let mut out = [[0.0; M]; N];
    for (o, r) in out.iter_mut().zip(rows) {
        o.copy_from_slice(r);
    }
    Some(out)
}
