//! What the fit adds to `report.json` (`screwsplat_run::report`): how
//! clearly the images need each joint, and the process's peak memory.

use screwsplat_run::JointReport;

/// Fold costs below this mark a joint as weakly supported. Measured at the
/// pruning step: real joints cost +71 % to +788 % to fold, extra screws
/// that survived the fold tolerance +24 % to +67 % (two configurations or
/// 16 views of one side).
pub const WEAK_FOLD_COST: f64 = 0.5;

/// Sets each joint's fold cost, part share and weak flag from the costs
/// the fold search measured for the screws it kept (`kept_costs[screw]`)
/// and each screw's share of the image per configuration
/// (`coverage[screw][configuration]`, empty where not measured).
pub fn mark_evidence(joints: &mut [JointReport], kept_costs: &[f64], coverage: &[Vec<f64>]) {
    for j in joints {
        j.fold_cost = kept_costs.get(j.screw).copied().filter(|c| c.is_finite());
        j.part_share = coverage
            .get(j.screw)
            .filter(|c| !c.is_empty())
            .map(|c| c.iter().sum::<f64>() / c.len() as f64)
            .filter(|s| s.is_finite());
        j.weak = j.fold_cost.is_some_and(|c| c < WEAK_FOLD_COST);
    }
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
            kind: screwsplat_math::JointKind::Revolute,
            axis: [0.0, 0.0, 1.0],
            origin: [0.0; 3],
            angles: vec![0.0, 1.0],
            limits: [0.0, 1.0],
            confidence: 0.9,
            screw,
            gaussians: 10,
            fold_cost: None,
            part_share: None,
            weak: false,
        };
        let mut j = vec![joint(2), joint(0), joint(1), joint(3)];
        mark_evidence(
            &mut j,
            &[2.1, 0.3, f64::INFINITY],
            &[vec![0.1, 0.3], vec![], vec![0.02, f64::NAN]],
        );
        let shares: Vec<Option<f64>> = j.iter().map(|j| j.part_share).collect();
        // The mean over configurations; none where nothing (or nothing
        // finite) was measured.
        assert_eq!(shares, [None, Some(0.2), None, None]);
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
