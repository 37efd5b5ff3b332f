//! `report.json`: the recovered joints and the facts of a run.

use screwsplat_math::ScrewKind;
use screwsplat_model::Model;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Format tag of `report.json`.
pub const REPORT_FORMAT: &str = "screwsplat-report/1";

/// One recovered joint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointReport {
    /// `revolute` or `prismatic`.
    #[serde(rename = "type")]
    pub kind: String,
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
    pub limits: [f64; 2],
    /// Screw confidence gamma.
    pub confidence: f32,
    /// Index of the screw in the model.
    pub screw: usize,
    /// Gaussians whose most probable part is this joint's part.
    pub gaussians: usize,
}

/// The report of a fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunReport {
    /// [`REPORT_FORMAT`].
    pub format: String,
    /// Recovered joints, most confident first.
    pub joints: Vec<JointReport>,
    /// Configuration names in dataset order.
    pub configurations: Vec<String>,
    /// Steps run.
    pub iterations: u64,
    /// Wall-clock seconds of the fit (summed over the legs of a resumed run).
    pub seconds: f64,
    /// Peak resident memory of the process in MiB.
    pub peak_memory_mib: f64,
    /// Mean loss over the last logged window.
    pub final_loss: f32,
    /// Mean PSNR (dB) over all training images rendered by the final model.
    pub train_psnr: f64,
    /// Part-aware Gaussians in the final model.
    pub gaussians: usize,
    /// Gaussians whose most probable part is the static base.
    pub base_gaussians: usize,
    /// Steps per second measured in each phase of the schedule.
    pub steps_per_second: BTreeMap<String, f64>,
    /// Worker threads used.
    pub threads: usize,
    /// The dataset that was fitted.
    pub dataset: String,
    /// Anything else (configuration, preset).
    pub extra: serde_json::Value,
}

/// Opacity-weighted centre of the model's Gaussians.
pub fn object_center(model: &Model) -> [f64; 3] {
    let g = &model.gaussians;
    let (mut sum, mut wsum) = ([0.0f64; 3], 0.0f64);
    for i in 0..g.len() {
        let w = g.opacity(i) as f64;
        for (s, m) in sum.iter_mut().zip(g.means[i]) {
            *s += w * m as f64;
        }
        wsum += w;
    }
    if wsum <= 0.0 {
        return [0.0; 3];
    }
    sum.map(|s| s / wsum)
}

/// Joints of the screws whose confidence exceeds `min_confidence`.
pub fn joints(model: &Model, min_confidence: f32) -> Vec<JointReport> {
    let center = glam::DVec3::from_array(object_center(model));
    let n = model.gaussians.len();
    let mut counts = vec![0usize; model.screws.len() + 1];
    for i in 0..n {
        counts[model.dominant_part(i)] += 1;
    }
    let mut out: Vec<JointReport> = (0..model.screws.len())
        .filter(|&j| model.screws.gamma(j) > min_confidence)
        .map(|j| {
            let s = model.screws.screw(j);
            let angles: Vec<f64> = (0..model.n_configs())
                .map(|k| model.angles.angle(k, j))
                .collect();
            let lo = angles.iter().cloned().fold(f64::MAX, f64::min);
            let hi = angles.iter().cloned().fold(f64::MIN, f64::max);
            let origin = match s.kind {
                ScrewKind::Revolute => s.point_nearest(center),
                ScrewKind::Prismatic => center,
            };
            JointReport {
                kind: match s.kind {
                    ScrewKind::Revolute => "revolute".into(),
                    ScrewKind::Prismatic => "prismatic".into(),
                },
                axis: s.direction().to_array(),
                origin: origin.to_array(),
                angles,
                limits: [lo, hi],
                confidence: model.screws.gamma(j),
                screw: j,
                gaussians: counts[j + 1],
            }
        })
        .collect();
    out.sort_by(|a, b| {
        b.confidence
            .partial_cmp(&a.confidence)
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    out
}

/// Peak resident set size of this process in MiB (0 where unknown).
pub fn peak_memory_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse::<f64>().ok())
        })
        .map(|kb| kb / 1024.0)
        .unwrap_or(0.0)
}
