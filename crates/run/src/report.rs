//! `report.json`: the recovered joints and the facts of a run, written by
//! the fit and read by every command after it.
//!
//! Reading is lenient where the metrics and tools do not need a field:
//! a report of an older version, or one written by hand with only the
//! joints, still reads, and unknown fields are ignored, so readers keep
//! working when the report grows.

use crate::error::{Result, RunError};
use crate::paths::RunPaths;
use glam::DVec3;
use screwsplat_math::{CaptureFrame, JointKind};
use screwsplat_model::{Model, load_model};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// Format tag of `report.json`.
pub const REPORT_FORMAT: &str = "screwsplat-report/1";

/// One recovered joint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointReport {
    /// Revolute or prismatic.
    #[serde(rename = "type")]
    pub kind: JointKind,
    /// Unit axis direction (its sign is arbitrary; angles flip with it).
    pub axis: [f64; 3],
    /// A point on the axis; for revolute joints the one nearest the object
    /// centre.
    pub origin: [f64; 3],
    /// Joint value per configuration, in the dataset's configuration order
    /// (radians or scene units), relative to the model's reference
    /// configuration.
    pub angles: Vec<f64>,
    /// Minimum and maximum over the configurations.
    #[serde(default)]
    pub limits: [f64; 2],
    /// Screw confidence gamma.
    #[serde(default)]
    pub confidence: f32,
    /// Index of the screw in the model; the joint moves part `screw + 1`.
    pub screw: usize,
    /// Gaussians whose most probable part is this joint's part.
    #[serde(default)]
    pub gaussians: usize,
    /// How clearly the images need this joint: the relative rise of the
    /// image loss when its screw was folded away in the cheapest way at the
    /// pruning step (`None` when folding did not run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fold_cost: Option<f64>,
    /// Mean share of the image that this joint's part covers, over the
    /// configurations (`None` where it was not measured). A fold cost is
    /// relative to the whole image's loss, so a small part costs little to
    /// fold however clearly the images need it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub part_share: Option<f64>,
    /// Whether that evidence is weak: the joint may be an artefact of the
    /// fit.
    #[serde(default)]
    pub weak: bool,
}

/// The report of a fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunReport {
    /// [`REPORT_FORMAT`].
    #[serde(default)]
    pub format: String,
    /// Recovered joints, most confident first.
    pub joints: Vec<JointReport>,
    /// Configuration names in dataset order.
    #[serde(default)]
    pub configurations: Vec<String>,
    /// Steps run (0 where the report does not say).
    #[serde(default)]
    pub iterations: u64,
    /// Wall-clock seconds of the fit (summed over the legs of a resumed
    /// run; 0 where the report does not say).
    #[serde(default)]
    pub seconds: f64,
    /// Peak resident memory of the process in MiB (0 where unknown).
    #[serde(default)]
    pub peak_memory_mib: f64,
    /// Mean loss over the last logged window.
    #[serde(default)]
    pub final_loss: f32,
    /// Mean PSNR (dB) over all training images rendered by the final model.
    #[serde(default)]
    pub train_psnr: f64,
    /// Part-aware Gaussians in the final model.
    #[serde(default)]
    pub gaussians: usize,
    /// Gaussians whose most probable part is the static base.
    #[serde(default)]
    pub base_gaussians: usize,
    /// Steps per second measured in each phase of the schedule.
    #[serde(default)]
    pub steps_per_second: BTreeMap<String, f64>,
    /// Worker threads used.
    #[serde(default)]
    pub threads: usize,
    /// The dataset that was fitted.
    #[serde(default)]
    pub dataset: String,
    /// Anything else (configuration, preset).
    #[serde(default)]
    pub extra: serde_json::Value,
    /// The similarity the dataset's reader applied to bring the capture
    /// into the scene frame (COLMAP), where it applied one: `joints` are
    /// in the scene frame, as the model is.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub capture: Option<CaptureFrame>,
    /// `joints` in the capture's frame and units, where `capture` is set.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub capture_joints: Vec<JointReport>,
}

impl RunReport {
    /// Records the capture's similarity and the joints in its frame
    /// (`capture_joints`), or clears both.
    pub fn set_capture(&mut self, capture: Option<CaptureFrame>) {
        self.capture = capture;
        self.capture_joints = match &capture {
            Some(c) => self.joints.iter().map(|j| j.in_capture(c)).collect(),
            None => Vec::new(),
        };
    }
}

impl JointReport {
    /// The joint in the capture's frame and units: its axis turned and its
    /// origin moved back through `c`, prismatic values and limits scaled;
    /// revolute values stay.
    pub fn in_capture(&self, c: &CaptureFrame) -> JointReport {
        let value = |v: f64| match self.kind {
            JointKind::Revolute => v,
            JointKind::Prismatic => c.length_from(v),
        };
        JointReport {
            axis: c.direction_from(DVec3::from_array(self.axis)).to_array(),
            origin: c.point_from(DVec3::from_array(self.origin)).to_array(),
            angles: self.angles.iter().map(|v| value(*v)).collect(),
            limits: self.limits.map(value),
            ..self.clone()
        }
    }
}

/// Reads a `report.json`.
pub fn read_report(path: &Path) -> Result<RunReport> {
    let bytes = std::fs::read(path).map_err(|source| RunError::Io {
        path: path.to_path_buf(),
        action: "cannot read the run report",
        source,
    })?;
    serde_json::from_slice(&bytes).map_err(|e| RunError::Format {
        path: path.to_path_buf(),
        message: format!("not a run report: {e}"),
    })
}

/// Loads a run's model and report, checking that they belong together.
pub fn load_run(run: &Path) -> Result<(Model, RunReport)> {
    let p = RunPaths::new(run);
    let model = load_model(&p.model)
        .map_err(|e| RunError::Model(format!("cannot load {}: {e}", p.model.display())))?
        .0;
    let report = read_report(&p.report)?;
    check_agreement(&model, &report).map_err(|message| RunError::Format {
        path: p.report.clone(),
        message: format!("{message}; it does not describe {}", p.model.display()),
    })?;
    Ok((model, report))
}

/// Relative tolerance on joint values between a report and its model (the
/// report prints them in f64 from the model's f32 parameters).
const VALUE_TOLERANCE: f64 = 1e-6;

/// Whether a value printed in a report is the model's `m` (written so that
/// NaN counts as disagreement).
fn close(v: f64, m: f64) -> bool {
    (v - m).abs() <= VALUE_TOLERANCE * (1.0 + m.abs())
}

/// Whether `report` describes `model`: its format, configuration count,
/// and each joint's screw, kind, values, axis, origin and limits.
fn check_agreement(model: &Model, report: &RunReport) -> std::result::Result<(), String> {
    // An empty format is a hand-written report, which is read leniently.
    if !report.format.is_empty() && report.format != REPORT_FORMAT {
        return Err(format!(
            "report format {:?}, but this build reads {REPORT_FORMAT:?}",
            report.format
        ));
    }
    let n_configs = model.n_configs();
    if !report.configurations.is_empty() && report.configurations.len() != n_configs {
        return Err(format!(
            "{} configurations, but the model has {n_configs}",
            report.configurations.len()
        ));
    }
    let mut listed: Vec<usize> = report.joints.iter().map(|j| j.screw).collect();
    listed.sort_unstable();
    let active: Vec<usize> = (0..model.screws.len())
        .filter(|&j| model.screws.gamma(j) > model.min_confidence)
        .collect();
    if listed != active {
        return Err(format!(
            "its joints are screws {listed:?}, but the model's active screws (confidence above \
             {}) are {active:?}",
            model.min_confidence
        ));
    }
    let derived = joints(model, model.min_confidence);
    for (i, j) in report.joints.iter().enumerate() {
        let n_screws = model.screws.len();
        if j.screw >= n_screws {
            return Err(format!(
                "joint {i} names screw {} but the model has {n_screws}",
                j.screw
            ));
        }
        let kind = model.screws.screw(j.screw).kind;
        if j.kind != kind {
            return Err(format!(
                "joint {i} is {} but screw {} is {kind}",
                j.kind, j.screw
            ));
        }
        if j.angles.len() != n_configs {
            return Err(format!(
                "joint {i} has {} values for {n_configs} configurations",
                j.angles.len()
            ));
        }
        for (k, &v) in j.angles.iter().enumerate() {
            let m = model.angles.angle(k, j.screw);
            if !close(v, m) {
                return Err(format!(
                    "joint {i} has value {v} in configuration {k}, the model {m}"
                ));
            }
        }
        // The commands take axes and limits from the report: they must be
        // the model's.
        if let Some(d) = derived.iter().find(|d| d.screw == j.screw) {
            for (what, got, want) in [
                ("axis", &j.axis[..], &d.axis[..]),
                ("origin", &j.origin[..], &d.origin[..]),
                ("limits", &j.limits[..], &d.limits[..]),
            ] {
                if !got.iter().zip(want).all(|(&a, &b)| close(a, b)) {
                    return Err(format!("joint {i} has {what} {got:?}, the model {want:?}"));
                }
            }
        }
    }
    Ok(())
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

/// The joints of the screws whose confidence exceeds `min_confidence`,
/// most confident first, with the axis origin of revolute joints the point
/// nearest [`object_center`] (prismatic joints get the centre itself); no
/// fold cost is known from the model alone.
pub fn joints(model: &Model, min_confidence: f32) -> Vec<JointReport> {
    let center = object_center(model);
    let mut counts = vec![0usize; model.screws.len() + 1];
    for i in 0..model.gaussians.len() {
        counts[model.dominant_part(i)] += 1;
    }
    let n_screws = model.screws.len().min(model.angles.n_screws());
    let mut out: Vec<JointReport> = (0..n_screws)
        .filter(|&j| model.screws.gamma(j) > min_confidence)
        .map(|j| {
            let s = model.screws.screw(j);
            let angles: Vec<f64> = (0..model.n_configs())
                .map(|k| model.angles.angle(k, j))
                .collect();
            let lo = angles.iter().cloned().fold(f64::MAX, f64::min);
            let hi = angles.iter().cloned().fold(f64::MIN, f64::max);
            let origin = match s.kind {
                JointKind::Revolute => s.point_nearest(center),
                JointKind::Prismatic => center,
            };
            JointReport {
                kind: s.kind,
                axis: s.direction().to_array(),
                origin: origin.to_array(),
                angles,
                limits: [lo, hi],
                confidence: model.screws.gamma(j),
                screw: j,
                gaussians: counts[j + 1],
                fold_cost: None,
                part_share: None,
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
    fn joints_go_back_to_the_capture_frame_with_lengths_scaled_and_angles_kept() {
        let c = CaptureFrame {
            scale: 0.5,
            rotation: glam::DMat3::from_rotation_z(std::f64::consts::FRAC_PI_2),
            centre: DVec3::new(1.0, 2.0, 3.0),
        };
        let hinge = JointReport {
            kind: JointKind::Revolute,
            axis: [1.0, 0.0, 0.0],
            origin: [0.0, 0.5, 0.0],
            angles: vec![0.1, 0.7],
            limits: [0.1, 0.7],
            confidence: 0.9,
            screw: 0,
            gaussians: 10,
            fold_cost: None,
            part_share: None,
            weak: false,
        };
        let h = hinge.in_capture(&c);
        let near = |a: [f64; 3], b: [f64; 3]| (DVec3::from(a) - DVec3::from(b)).length() < 1e-12;
        assert!(near(h.axis, [0.0, -1.0, 0.0]), "{:?}", h.axis);
        assert!(near(h.origin, [2.0, 2.0, 3.0]), "{:?}", h.origin);
        assert_eq!(h.angles, hinge.angles);
        let slide = JointReport {
            kind: JointKind::Prismatic,
            ..hinge.clone()
        };
        let s = slide.in_capture(&c);
        assert_eq!((s.angles.clone(), s.limits), (vec![0.2, 1.4], [0.2, 1.4]));
        let mut r: RunReport = serde_json::from_str(r#"{"joints": []}"#).unwrap();
        r.joints = vec![hinge, slide];
        r.set_capture(Some(c));
        assert_eq!(r.capture_joints, vec![h, s]);
        r.set_capture(None);
        assert!(r.capture_joints.is_empty());
    }

    #[test]
    fn reads_the_fields_it_needs_and_ignores_the_rest() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("report.json");
        std::fs::write(
            &p,
            r#"{"format": "screwsplat-report/1", "seconds": 12.5, "peak_memory_mib": 300,
                "threads": 2, "unknown": 1, "joints": [{"type": "prismatic", "axis": [1, 0, 0],
                "origin": [0, 0, 0], "angles": [0, 0.1], "limits": [0, 0.1],
                "confidence": 0.9, "screw": 3, "gaussians": 10}]}"#,
        )
        .unwrap();
        let r = read_report(&p).unwrap();
        assert_eq!(r.seconds, 12.5);
        assert_eq!(r.peak_memory_mib, 300.0);
        assert_eq!(r.iterations, 0);
        assert_eq!(r.joints[0].kind, JointKind::Prismatic);
        assert_eq!(r.joints[0].screw, 3);
        std::fs::write(&p, r#"{"joints": [{"type": "helical"}]}"#).unwrap();
        let e = read_report(&p).unwrap_err().to_string();
        assert!(e.contains("not a run report"), "{e}");
        let e = read_report(&dir.path().join("none.json"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("cannot read the run report"), "{e}");
    }

    #[test]
    fn a_written_report_reads_back_as_it_was() {
        let r = RunReport {
            format: REPORT_FORMAT.into(),
            joints: vec![JointReport {
                kind: JointKind::Revolute,
                axis: [0.0, 0.0, 1.0],
                origin: [0.1, 0.0, 0.0],
                angles: vec![0.0, 1.0],
                limits: [0.0, 1.0],
                confidence: 0.9,
                screw: 1,
                gaussians: 10,
                fold_cost: Some(0.7),
                part_share: Some(0.02),
                weak: false,
            }],
            configurations: vec!["0".into(), "1".into()],
            iterations: 100,
            seconds: 2.0,
            peak_memory_mib: 50.0,
            final_loss: 0.01,
            train_psnr: 30.0,
            gaussians: 20,
            base_gaussians: 10,
            steps_per_second: BTreeMap::new(),
            threads: 2,
            dataset: "d".into(),
            extra: serde_json::json!({"a": 1}),
            capture: None,
            capture_joints: Vec::new(),
        };
        let text = serde_json::to_string(&r).unwrap();
        assert!(text.contains("\"type\":\"revolute\""), "{text}");
        assert_eq!(serde_json::from_str::<RunReport>(&text).unwrap(), r);
    }

    /// A fitted run on disk: 50 Gaussians, one revolute and one prismatic
    /// screw, three configurations, and the report the fit would write.
    fn run_on_disk(dir: &Path) -> (Model, RunReport) {
        let mut m = Model::init(50, 0.2, 1, 1, 3, 1, 7);
        m.angles.set_angle(1, 0, 0.5);
        m.angles.set_angle(2, 1, 0.05);
        screwsplat_model::save_model(&dir.join("model.ssm"), &m, &serde_json::json!({})).unwrap();
        let report = RunReport {
            format: REPORT_FORMAT.into(),
            joints: joints(&m, 0.1),
            configurations: vec!["a".into(), "b".into(), "c".into()],
            iterations: 10,
            seconds: 1.0,
            peak_memory_mib: 1.0,
            final_loss: 0.1,
            train_psnr: 20.0,
            gaussians: 50,
            base_gaussians: 10,
            steps_per_second: BTreeMap::new(),
            threads: 1,
            dataset: "d".into(),
            extra: serde_json::Value::Null,
            capture: None,
            capture_joints: Vec::new(),
        };
        (m, report)
    }

    #[test]
    fn a_report_of_another_run_or_format_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let (_, good) = run_on_disk(dir.path());
        assert_eq!(good.joints.len(), 2);
        let write = |r: &RunReport| {
            std::fs::write(
                dir.path().join("report.json"),
                serde_json::to_vec(r).unwrap(),
            )
            .unwrap()
        };
        write(&good);
        assert_eq!(load_run(dir.path()).unwrap().1, good);
        type Edit = Box<dyn Fn(&mut RunReport)>;
        let cases: Vec<(Edit, &str)> = vec![
            (
                Box::new(|r| r.format = "screwsplat-report/2".into()),
                "report format \"screwsplat-report/2\"",
            ),
            (
                Box::new(|r| r.configurations.pop().map(drop).unwrap_or(())),
                "2 configurations, but the model has 3",
            ),
            (
                Box::new(|r| r.joints[0].screw = 5),
                "its joints are screws [1, 5]",
            ),
            (
                Box::new(|r| drop(r.joints.pop())),
                "but the model's active screws (confidence above 0.1) are [0, 1]",
            ),
            (
                Box::new(|r| r.joints[1].kind = JointKind::Revolute),
                "joint 1 is revolute but screw",
            ),
            (
                Box::new(|r| r.joints[0].angles.truncate(2)),
                "joint 0 has 2 values for 3 configurations",
            ),
            (
                Box::new(|r| r.joints[0].angles[1] += 0.01),
                "in configuration 1, the model",
            ),
            (
                Box::new(|r| r.joints[1].axis[2] = -r.joints[1].axis[2]),
                "joint 1 has axis",
            ),
            (
                Box::new(|r| r.joints[0].origin[0] += 0.001),
                "joint 0 has origin",
            ),
            (
                Box::new(|r| r.joints[0].limits[1] = 3.0),
                "joint 0 has limits [",
            ),
        ];
        for (edit, expect) in cases {
            let mut r = good.clone();
            edit(&mut r);
            write(&r);
            let e = load_run(dir.path()).unwrap_err().to_string();
            assert!(e.contains(expect) && e.contains("does not describe"), "{e}");
        }
    }
}
