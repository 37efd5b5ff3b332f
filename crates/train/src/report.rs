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
    /// How clearly the images need this joint: the relative rise of the
    /// image loss when its screw was folded away in the cheapest way at the
    /// pruning step (`None` when folding did not run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fold_cost: Option<f64>,
    /// Whether that evidence is weak (a fold cost below
    /// [`WEAK_FOLD_COST`]): the joint may be an artefact of the fit.
    #[serde(default)]
    pub weak: bool,
}

/// Fold costs below this mark a joint as weakly supported. Measured at the
/// pruning step: real joints cost +71 % to +788 % to fold, extra screws
/// that survived the fold tolerance +24 % to +67 % (two configurations or
/// 16 views of one side).
pub const WEAK_FOLD_COST: f64 = 0.5;

/// Sets each joint's fold cost and weak flag from the costs the fold
/// search measured for the screws it kept (`kept_costs[screw]`).
pub fn mark_evidence(joints: &mut [JointReport], kept_costs: &[f64]) {
    for j in joints {
        j.fold_cost = kept_costs.get(j.screw).copied().filter(|c| c.is_finite());
        j.weak = j.fold_cost.is_some_and(|c| c < WEAK_FOLD_COST);
    }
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
                fold_cost: None,
                weak: false,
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joints_the_images_barely_need_are_flagged_weak() {
        let joint = |screw| JointReport {
            kind: "revolute".into(),
            axis: [0.0, 0.0, 1.0],
            origin: [0.0; 3],
            angles: vec![0.0, 1.0],
            limits: [0.0, 1.0],
            confidence: 0.9,
            screw,
            gaussians: 10,
            fold_cost: None,
            weak: false,
        };
        let mut j = vec![joint(2), joint(0), joint(1), joint(3)];
        mark_evidence(&mut j, &[2.1, 0.3, f64::INFINITY]);
        let got: Vec<(Option<f64>, bool)> = j.iter().map(|j| (j.fold_cost, j.weak)).collect();
        // Screw 2 could not be folded (fixed confidence), screw 3 was never
        // measured: neither is called weak.
        assert_eq!(
            got,
            [
                (None, false),
                (Some(2.1), false),
                (Some(0.3), true),
                (None, false)
            ]
        );
        let text = serde_json::to_string(&j[2]).unwrap();
        assert!(text.contains("\"fold_cost\":0.3") && text.contains("\"weak\":true"));
    }
}
