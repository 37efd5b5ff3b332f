//! Where the time of a fit goes: every step's stages, summed per phase of
//! the schedule, written to `report.json` (`extra.profile`, milliseconds
//! per step).

use serde_json::{Map, Value, json};
use std::collections::BTreeMap;
use std::time::Duration;

/// A stage of a training step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// Replicating the part-aware Gaussians for the view's configuration.
    Replicate,
    /// The rasterizer's projection of every replica.
    Project,
    /// Depth sort and tile binning.
    SortBin,
    /// Front-to-back blending of the tiles.
    Blend,
    /// Tiles to images.
    Compose,
    /// The loss and its image gradient.
    Loss,
    /// The rasterizer's backward pass.
    RasterBackward,
    /// The replication's backward pass onto the model.
    ModelBackward,
    /// PSNR, L1 and SSIM of the step for the log.
    Metrics,
    /// Accumulating the densification statistics.
    DensifyStatistics,
    /// Checking the gradients and the updated parameters for NaN and
    /// infinity.
    FiniteCheck,
    /// The Adam update.
    Optimizer,
    /// What follows some steps: densification, pruning, opacity resets,
    /// re-initialisations, the screw-pruning step with its fold search.
    Structural,
    /// Writing the log and checkpoints.
    LogCheckpoint,
}

/// Every stage, in step order, with the name the report gives it.
pub const STAGES: [(Stage, &str); 14] = [
    (Stage::Replicate, "replicate"),
    (Stage::Project, "project"),
    (Stage::SortBin, "sort_bin"),
    (Stage::Blend, "blend"),
    (Stage::Compose, "compose"),
    (Stage::Loss, "loss"),
    (Stage::RasterBackward, "raster_backward"),
    (Stage::ModelBackward, "model_backward"),
    (Stage::Metrics, "metrics"),
    (Stage::DensifyStatistics, "densify_statistics"),
    (Stage::FiniteCheck, "finite_check"),
    (Stage::Optimizer, "optimizer"),
    (Stage::Structural, "structural"),
    (Stage::LogCheckpoint, "log_checkpoint"),
];

/// Time spent in each stage.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageTimes([Duration; STAGES.len()]);

impl StageTimes {
    /// Adds `d` to `stage`.
    pub fn add(&mut self, stage: Stage, d: Duration) {
        self.0[stage as usize] += d;
    }

    /// The time of `stage`.
    pub fn get(&self, stage: Stage) -> Duration {
        self.0[stage as usize]
    }

    /// The time of every stage together.
    pub fn total(&self) -> Duration {
        self.0.iter().sum()
    }
}

impl std::ops::AddAssign<&StageTimes> for StageTimes {
    fn add_assign(&mut self, other: &StageTimes) {
        for (a, b) in self.0.iter_mut().zip(&other.0) {
            *a += *b;
        }
    }
}

/// The steps of one phase: how many, their wall-clock time and its stages.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PhaseProfile {
    /// Steps run.
    pub steps: u64,
    /// Wall-clock seconds of those steps, everything included.
    pub seconds: f64,
    /// Where the time went.
    pub stages: StageTimes,
}

impl PhaseProfile {
    /// Adds one step that took `seconds` in all.
    pub fn record(&mut self, stages: &StageTimes, seconds: f64) {
        self.steps += 1;
        self.seconds += seconds;
        self.stages += stages;
    }

    /// Steps per second (0 before the first step).
    pub fn steps_per_second(&self) -> f64 {
        if self.steps == 0 {
            0.0
        } else {
            self.steps as f64 / self.seconds.max(1e-9)
        }
    }

    /// Milliseconds per step of each stage, and `other` for the time no
    /// stage accounts for.
    pub fn ms_per_step(&self) -> BTreeMap<&'static str, f64> {
        let n = self.steps.max(1) as f64;
        let mut out: BTreeMap<&'static str, f64> = STAGES
            .iter()
            .map(|&(stage, name)| (name, 1e3 * self.stages.get(stage).as_secs_f64() / n))
            .collect();
        let staged = self.stages.total().as_secs_f64();
        out.insert("other", 1e3 * (self.seconds - staged).max(0.0) / n);
        out
    }
}

/// Each phase of a fit by name.
pub type Profile = BTreeMap<String, PhaseProfile>;

/// The profile as the report stores it: per phase, the steps, the
/// milliseconds per step in all and per stage.
pub fn to_json(profile: &Profile) -> Value {
    let mut out = Map::new();
    for (phase, p) in profile {
        out.insert(
            phase.clone(),
            json!({
                "steps": p.steps,
                "ms_per_step": 1e3 * p.seconds / p.steps.max(1) as f64,
                "stages_ms_per_step": p.ms_per_step(),
            }),
        );
    }
    Value::Object(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_stage_has_its_own_slot() {
        for (i, (stage, _)) in STAGES.iter().enumerate() {
            assert_eq!(*stage as usize, i);
        }
    }

    #[test]
    fn stages_add_up_to_the_step_time() {
        let mut step = StageTimes::default();
        step.add(Stage::Blend, Duration::from_millis(6));
        step.add(Stage::Optimizer, Duration::from_millis(2));
        step.add(Stage::Blend, Duration::from_millis(1));
        let mut p = PhaseProfile::default();
        p.record(&step, 0.010);
        p.record(&step, 0.012);
        let ms = p.ms_per_step();
        assert!((ms["blend"] - 7.0).abs() < 1e-9);
        assert!((ms["optimizer"] - 2.0).abs() < 1e-9);
        assert!((ms["other"] - 2.0).abs() < 1e-9);
        let sum: f64 = ms.values().sum();
        assert!((sum - 11.0).abs() < 1e-9, "{sum}");
        assert!((p.steps_per_second() - 2.0 / 0.022).abs() < 1e-9);
        let v = to_json(&[("densify".to_string(), p)].into_iter().collect());
        assert_eq!(v["densify"]["steps"], 2);
        assert!((v["densify"]["ms_per_step"].as_f64().unwrap() - 11.0).abs() < 1e-9);
    }
}
