//! Consistency checks every reader runs before handing a dataset out, and
//! the writer runs before writing one.

use crate::error::DataError;
use crate::{Configuration, Dataset};
use screwsplat_math::rigid::check_rotation;
use std::collections::HashSet;
use std::path::{Path, PathBuf};

/// How far from 1 the length of a ground-truth axis may be.
const AXIS_TOLERANCE: f64 = 1e-6;

/// Farthest a camera centre may be from the origin along any axis, in
/// scene units. Object
/// captures sit within metres (or, normalised, units) of it; a pose beyond
/// this is a broken file, and would only turn into overflow downstream.
pub const MAX_CAMERA_DISTANCE: f64 = 1e6;

/// Where each part of a dataset came from, so that errors name the file.
pub(crate) struct Origins {
    /// Folder (or file) per training configuration.
    pub train: Vec<PathBuf>,
    /// Folder (or file) per evaluation configuration.
    pub eval: Vec<PathBuf>,
    /// File holding the ground truth.
    pub ground_truth: PathBuf,
}

impl Origins {
    /// Paths derived from the dataset's source and configuration names.
    pub fn guess(ds: &Dataset) -> Self {
        let at = |c: &Configuration| ds.source.join(&c.name);
        Self {
            train: ds.configurations.iter().map(at).collect(),
            eval: ds.eval.iter().map(at).collect(),
            ground_truth: ds.source.clone(),
        }
    }
}

/// Checks a dataset: at least one training configuration, at least one
/// frame per configuration, image/mask/depth/segmentation sizes equal to the
/// intrinsics' size, finite rigid cameras, one ground-truth value per
/// joint and configuration, unit finite axes, samples that refer to known
/// configurations and joints. Errors name the configuration's folder
/// (source + configuration name) and the frame.
pub fn validate(ds: &Dataset) -> Result<(), DataError> {
    validate_with(ds, &Origins::guess(ds))
}

pub(crate) fn validate_with(ds: &Dataset, origins: &Origins) -> Result<(), DataError> {
    if ds.configurations.is_empty() {
        return Err(DataError::invalid(
            &ds.source,
            "the dataset has no training configurations",
        ));
    }
    let n_joints = ds.ground_truth.as_ref().map_or(0, |g| g.joints.len());
    let all = ds
        .configurations
        .iter()
        .zip(&origins.train)
        .chain(ds.eval.iter().zip(&origins.eval));
    for (c, path) in all {
        check_configuration(c, path, n_joints)?;
    }
    if let Some(gt) = &ds.ground_truth {
        let bad = |m: String| DataError::invalid(&origins.ground_truth, m);
        for (j, joint) in gt.joints.iter().enumerate() {
            let at = |m: String| bad(format!("joint {j} ({:?}): {m}", joint.name));
            if !joint.axis.is_finite() || (joint.axis.length() - 1.0).abs() > AXIS_TOLERANCE {
                return Err(at(format!(
                    "axis {:?} is not a finite unit vector",
                    joint.axis.to_array()
                )));
            }
            if !joint.point.is_finite() {
                return Err(at(format!(
                    "point {:?} is not finite",
                    joint.point.to_array()
                )));
            }
            if joint.values.len() != ds.configurations.len() {
                return Err(at(format!(
                    "has {} values but the dataset has {} training configurations",
                    joint.values.len(),
                    ds.configurations.len()
                )));
            }
            if !joint.eval_values.is_empty() && joint.eval_values.len() != ds.eval.len() {
                return Err(at(format!(
                    "has {} eval values but the dataset has {} eval configurations",
                    joint.eval_values.len(),
                    ds.eval.len()
                )));
            }
            if let Some(v) = joint
                .values
                .iter()
                .chain(&joint.eval_values)
                .find(|v| !v.is_finite())
            {
                return Err(at(format!("value {v} is not finite")));
            }
            let [lo, hi] = joint.limits;
            if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                return Err(at(format!("limits [{lo}, {hi}] are not an interval")));
            }
        }
        let names: HashSet<&str> = ds
            .configurations
            .iter()
            .chain(&ds.eval)
            .map(|c| c.name.as_str())
            .collect();
        for s in &gt.samples {
            let at = |m: String| bad(format!("samples {:?} of {:?}: {m}", s.part, s.config));
            if !names.contains(s.config.as_str()) {
                return Err(at(
                    "refer to a configuration the dataset does not have".into()
                ));
            }
            if let Some(j) = s.joint
                && n_joints > 0
                && j >= n_joints
            {
                return Err(at(format!(
                    "refer to joint {j} but there are {n_joints} ground-truth joints"
                )));
            }
            if let Some(i) = s.points.iter().position(|p| !p.is_finite()) {
                return Err(at(format!("point {i} is not finite")));
            }
        }
    }
    Ok(())
}

fn check_configuration(c: &Configuration, path: &Path, n_joints: usize) -> Result<(), DataError> {
    let bad = |m: String| DataError::invalid(path, format!("configuration {:?}: {m}", c.name));
    if c.frames.is_empty() {
        return Err(bad("has no frames".into()));
    }
    if let Some(values) = &c.values {
        if n_joints > 0 && values.len() != n_joints {
            return Err(bad(format!(
                "has {} joint values but there are {n_joints} ground-truth joints",
                values.len()
            )));
        }
        if let Some(v) = values.iter().find(|v| !v.is_finite()) {
            return Err(bad(format!("joint value {v} is not finite")));
        }
    }
    for f in &c.frames {
        let at = |m: String| bad(format!("frame {:?}: {m}", f.name));
        let k = &f.camera.intrinsics;
        k.validate().map_err(at)?;
        let (w, h) = (k.width, k.height);
        let size = |what: &str, sw: u32, sh: u32| {
            if (sw, sh) == (w, h) {
                Ok(())
            } else {
                Err(at(format!(
                    "{what} is {sw}x{sh} but its intrinsics say {w}x{h}"
                )))
            }
        };
        size("the image", f.image.width(), f.image.height())?;
        if let Some(m) = &f.mask {
            size("the mask", m.width(), m.height())?;
        }
        if let Some(s) = &f.segmentation {
            size("the segmentation", s.width(), s.height())?;
        }
        if let Some(d) = &f.depth {
            if d.len() != w as usize * h as usize {
                return Err(at(format!("depth has {} values, not {w}x{h}", d.len())));
            }
            if let Some(i) = d.iter().position(|v| !v.is_finite() || *v < 0.0) {
                return Err(at(format!(
                    "depth {} at pixel ({}, {}) must be finite and >= 0",
                    d[i],
                    i % w as usize,
                    i / w as usize
                )));
            }
        }
        let pose = &f.camera.world_to_camera;
        if !pose.translation.is_finite() || !pose.rotation.is_finite() {
            return Err(at("camera pose is not finite".into()));
        }
        check_rotation(&pose.rotation).map_err(|e| at(format!("camera pose is not rigid: {e}")))?;
        // The largest coordinate, since the length of such a centre overflows.
        let far = f.camera.center().abs().max_element();
        if far.is_nan() || far > MAX_CAMERA_DISTANCE {
            return Err(at(format!(
                "the camera centre lies {far:.3e} scene units from the origin along an axis, \
                 farther than {MAX_CAMERA_DISTANCE:.0e}: the pose is taken for broken"
            )));
        }
    }
    Ok(())
}
