//! The recovered joints a fit reports, read from a run's `report.json` or
//! derived from the model alone.
//!
//! Only the fields the metrics need are read, and unknown fields are
//! ignored, so the evaluation keeps working when the report grows.

use crate::error::{EvalError, Result};
use glam::DVec3;
use screwsplat_data::JointType;
use screwsplat_math::ScrewKind;
use screwsplat_model::Model;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// One recovered joint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecoveredJoint {
    /// Revolute or prismatic.
    #[serde(rename = "type")]
    pub kind: JointType,
    /// Axis direction (its sign is arbitrary).
    pub axis: [f64; 3],
    /// A point on the axis (for revolute joints).
    pub origin: [f64; 3],
    /// Joint value per training configuration, relative to the model's
    /// reference configuration.
    pub angles: Vec<f64>,
    /// Screw confidence.
    #[serde(default)]
    pub confidence: f32,
    /// Index of the screw in the model; the joint moves part `screw + 1`.
    pub screw: usize,
    /// Whether the fit flagged the joint's evidence as weak.
    #[serde(default)]
    pub weak: bool,
}

/// What the metrics read from a run's `report.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunFacts {
    /// Recovered joints, in the report's order.
    pub joints: Vec<RecoveredJoint>,
    /// Wall-clock seconds of the fit.
    #[serde(default)]
    pub seconds: Option<f64>,
    /// Peak resident memory of the fitting process in MiB.
    #[serde(default)]
    pub peak_memory_mib: Option<f64>,
    /// Steps run.
    #[serde(default)]
    pub iterations: Option<u64>,
}

/// Reads the joints and run facts of a `report.json`.
pub fn read_report(path: &Path) -> Result<RunFacts> {
    let bytes = std::fs::read(path).map_err(|source| EvalError::Io {
        path: path.to_path_buf(),
        action: "cannot read the run report",
        source,
    })?;
    serde_json::from_slice(&bytes).map_err(|e| EvalError::Format {
        path: path.to_path_buf(),
        message: format!("not a run report: {e}"),
    })
}

/// Opacity-weighted centre of the model's Gaussians (the origin when every
/// opacity is zero): the reference point for revolute axis origins.
pub fn object_center(model: &Model) -> DVec3 {
    let g = &model.gaussians;
    let (mut sum, mut wsum) = (DVec3::ZERO, 0.0);
    for (i, m) in g.means.iter().enumerate().take(g.opacity_logits.len()) {
        let w = g.opacity(i) as f64;
        sum += w * DVec3::from_array(m.map(f64::from));
        wsum += w;
    }
    if wsum > 0.0 { sum / wsum } else { DVec3::ZERO }
}

/// The joints a fit reports, from the model alone: every screw with a
/// confidence above `min_confidence`, most confident first, with the axis
/// origin of revolute joints the point nearest [`object_center`] (the
/// training report's convention; prismatic joints get the centre itself).
pub fn joints_from_model(model: &Model, min_confidence: f32) -> Vec<RecoveredJoint> {
    let center = object_center(model);
    let n_screws = model.screws.len().min(model.angles.n_screws());
    let mut out: Vec<RecoveredJoint> = (0..n_screws)
        .filter(|&j| model.screws.gamma(j) > min_confidence)
        .map(|j| {
            let s = model.screws.screw(j);
            let origin = match s.kind {
                ScrewKind::Revolute => s.point_nearest(center),
                ScrewKind::Prismatic => center,
            };
            RecoveredJoint {
                kind: match s.kind {
                    ScrewKind::Revolute => JointType::Revolute,
                    ScrewKind::Prismatic => JointType::Prismatic,
                },
                axis: s.direction().to_array(),
                origin: origin.to_array(),
                angles: (0..model.n_configs())
                    .map(|k| model.angles.angle(k, j))
                    .collect(),
                confidence: model.screws.gamma(j),
                screw: j,
                weak: false,
            }
        })
        .collect();
    out.sort_by(|a, b| b.confidence.total_cmp(&a.confidence));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_the_fields_it_needs_and_ignores_the_rest() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("report.json");
        std::fs::write(
            &p,
            r#"{"format": "screwsplat-report/1", "seconds": 12.5, "peak_memory_mib": 300,
                "threads": 2, "joints": [{"type": "prismatic", "axis": [1, 0, 0],
                "origin": [0, 0, 0], "angles": [0, 0.1], "limits": [0, 0.1],
                "confidence": 0.9, "screw": 3, "gaussians": 10}]}"#,
        )
        .unwrap();
        let r = read_report(&p).unwrap();
        assert_eq!(r.seconds, Some(12.5));
        assert_eq!(r.peak_memory_mib, Some(300.0));
        assert_eq!(r.iterations, None);
        assert_eq!(r.joints[0].kind, JointType::Prismatic);
        assert_eq!(r.joints[0].screw, 3);
        std::fs::write(&p, r#"{"joints": [{"type": "helical"}]}"#).unwrap();
        let e = read_report(&p).unwrap_err().to_string();
        assert!(e.contains("not a run report"), "{e}");
        let e = read_report(&dir.path().join("none.json"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("cannot read the run report"), "{e}");
    }
}
