//! The learning-rate schedule of every parameter group (the official
//! ScrewSplat code's rates, 3DGS's decaying position rate) and the groups a
//! step leaves alone.

use serde::{Deserialize, Serialize};

/// Learning rates of every parameter group (official defaults).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LearningRates {
    /// Initial position learning rate, before [`Self::spatial_scale`].
    pub means_init: f32,
    /// Final position learning rate, before [`Self::spatial_scale`].
    pub means_final: f32,
    /// 3DGS's `lr_delay_mult`; only acts when `means_delay_steps > 0`.
    pub means_delay_mult: f32,
    /// 3DGS's `lr_delay_steps` (0 in the official schedule: no warm-up).
    pub means_delay_steps: u64,
    /// Steps over which the position rate decays; constant after.
    pub means_max_steps: u64,
    /// Multiplier of both position rates (3DGS's `spatial_lr_scale`, the
    /// scene extent); set by the caller.
    pub spatial_scale: f32,
    /// SH DC coefficients.
    pub sh_dc: f32,
    /// Higher SH coefficients.
    pub sh_rest: f32,
    /// Opacity logits.
    pub opacity: f32,
    /// Log-scales.
    pub scale: f32,
    /// Quaternions.
    pub rotation: f32,
    /// Part logits.
    pub part_logits: f32,
    /// Raw screw parameters (direction and point).
    pub screw: f32,
    /// Confidence logits.
    pub gamma: f32,
    /// Raw joint angles.
    pub angles: f32,
}

impl Default for LearningRates {
    fn default() -> Self {
        Self {
            means_init: 1.6e-4,
            means_final: 1.6e-6,
            means_delay_mult: 0.01,
            means_delay_steps: 0,
            means_max_steps: 30_000,
            spatial_scale: 1.0,
            sh_dc: 0.0025,
            sh_rest: 0.0025 / 20.0,
            opacity: 0.025,
            scale: 0.005,
            rotation: 0.001,
            part_logits: 0.1,
            screw: 0.003,
            gamma: 0.01,
            angles: 0.01,
        }
    }
}

impl LearningRates {
    /// Position learning rate at `step`: 3DGS's `get_expon_lr_func`, a
    /// log-linear interpolation from `means_init` to `means_final` over
    /// `means_max_steps` (held at the final rate after), both times
    /// `spatial_scale`, times the delay factor
    /// `mult + (1 - mult) sin(pi/2 clamp(step / delay_steps, 0, 1))` when
    /// `means_delay_steps > 0` (1 otherwise).
    pub fn means_lr(&self, step: u64) -> f32 {
        let s = self.spatial_scale as f64;
        let (init, fin) = (self.means_init as f64 * s, self.means_final as f64 * s);
        if init == 0.0 && fin == 0.0 {
            return 0.0;
        }
        let delay = if self.means_delay_steps > 0 {
            let mult = self.means_delay_mult as f64;
            let x = (step as f64 / self.means_delay_steps as f64).clamp(0.0, 1.0);
            mult + (1.0 - mult) * (0.5 * std::f64::consts::PI * x).sin()
        } else {
            1.0
        };
        let t = if self.means_max_steps == 0 {
            1.0
        } else {
            (step as f64 / self.means_max_steps as f64).clamp(0.0, 1.0)
        };
        (delay * (init.ln() * (1.0 - t) + fin.ln() * t).exp()) as f32
    }
}

/// Parameter groups that are not stepped (fine-tuning after screw pruning,
/// ScrewSpawn). Default: nothing frozen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct Frozen {
    /// Screw parameters (direction and point).
    pub screws: bool,
    /// Joint angles of every configuration.
    pub angles: bool,
    /// Confidence logits (fixed-confidence screws are never updated anyway).
    pub gamma: bool,
    /// Part logits.
    pub part_logits: bool,
}

#[cfg(test)]
mod tests {
    use super::LearningRates;

    #[test]
    fn means_lr_follows_3dgs() {
        let lr = LearningRates {
            spatial_scale: 2.0,
            ..LearningRates::default()
        };
        let close = |a: f32, b: f64| ((a as f64 - b) / b).abs() < 1e-6;
        assert!(close(lr.means_lr(0), 3.2e-4));
        // Log-linear: the midpoint is the geometric mean.
        assert!(close(
            lr.means_lr(15_000),
            2.0 * (1.6e-4f64 * 1.6e-6).sqrt()
        ));
        let t = 0.25f64;
        let quarter = ((1.6e-4f64 * 2.0).ln() * (1.0 - t) + (1.6e-6f64 * 2.0).ln() * t).exp();
        assert!(close(lr.means_lr(7_500), quarter));
        assert!(close(lr.means_lr(30_000), 3.2e-6));
        assert!(close(lr.means_lr(45_000), 3.2e-6));
        // With no delay steps the delay multiplier has no effect.
        let no_mult = LearningRates {
            means_delay_mult: 1.0,
            ..lr
        };
        assert_eq!(lr.means_lr(123), no_mult.means_lr(123));
        // With delay steps it ramps from mult up to 1.
        let delayed = LearningRates {
            means_delay_steps: 100,
            ..lr
        };
        assert!(close(delayed.means_lr(0), 3.2e-4 * 0.01));
        let half = 0.01 + 0.99 * (0.25 * std::f64::consts::PI).sin();
        let base = ((3.2e-4f64).ln() * (1.0 - 50.0 / 30_000.0)
            + (3.2e-6f64).ln() * (50.0 / 30_000.0))
            .exp();
        assert!(close(delayed.means_lr(50), half * base));
        assert_eq!(delayed.means_lr(200), lr.means_lr(200));
    }
}
