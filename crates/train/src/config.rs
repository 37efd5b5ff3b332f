//! The training configuration: one type that is the command line, the saved
//! configuration of a run and its documentation. Every number of the
//! official schedule is a default here.

use clap::{Args, ValueEnum};
use screwsplat_model::AngleMap;
use serde::{Deserialize, Serialize};

/// A named schedule.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// The official schedule: 30,000 steps.
    Paper,
    /// The official schedule scaled down in proportion for two CPU cores.
    Fast,
    /// `fast` with the paper's setting for real captures: parsimony weight
    /// [`REAL_BETA`] where `--beta` is not given (the paper's real-world
    /// experiment: 16 views on a partial hemisphere, SAM masks).
    Real,
}

/// The parsimony weight of the paper's real-world experiment.
pub const REAL_BETA: f32 = 0.005;

/// ScrewSpawn ablation: one screw of a known type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Spawn {
    /// One revolute screw.
    Revolute,
    /// One prismatic screw.
    Prismatic,
}

/// Everything that shapes a fit. Step counts are those of the paper preset;
/// [`TrainConfig::resolved`] scales them for other presets.
#[derive(Debug, Clone, PartialEq, Args, Serialize, Deserialize)]
pub struct TrainConfig {
    /// Schedule preset; step counts below are for `paper` and are scaled
    /// for `fast` unless given explicitly.
    #[arg(long, value_enum, default_value_t = Preset::Fast, help_heading = "Schedule")]
    pub preset: Preset,
    /// Total optimisation steps (default: 30000 for paper, 8000 for fast).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..), help_heading = "Schedule")]
    pub iterations: Option<u64>,
    /// Seed for every random choice.
    #[arg(long, default_value_t = 0, help_heading = "Schedule")]
    pub seed: u64,
    /// Parsimony weight beta.
    #[arg(long, default_value_t = 0.002, value_parser = non_negative_f32, help_heading = "Loss")]
    pub beta: f32,
    /// Weight of D-SSIM in the image loss.
    #[arg(long, default_value_t = 0.2, value_parser = unit_f32, help_heading = "Loss")]
    pub lambda_dssim: f32,
    /// ScrewSpawn ablation: one screw of this type, confidence fixed at 1, no parsimony.
    #[arg(long, value_enum, help_heading = "Model")]
    pub spawn: Option<Spawn>,
    /// Initial number of Gaussians.
    #[arg(long, default_value_t = 10_000, help_heading = "Model")]
    pub init_gaussians: usize,
    /// Initial Gaussians are uniform in [-e, e]^3.
    #[arg(long, default_value_t = 0.5, value_parser = positive_f32, help_heading = "Model")]
    pub init_extent: f32,
    /// Revolute screw primitives at the start.
    #[arg(long, default_value_t = 8, help_heading = "Model")]
    pub revolute_screws: usize,
    /// Prismatic screw primitives at the start.
    #[arg(long, default_value_t = 8, help_heading = "Model")]
    pub prismatic_screws: usize,
    /// Highest SH degree.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(0..=3), help_heading = "Model")]
    pub sh_degree: u32,
    /// Raise the SH degree every this many steps (paper preset).
    #[arg(long, default_value_t = 1000, help_heading = "Schedule")]
    pub sh_every: u64,
    /// Densify from this step (paper preset).
    #[arg(long, default_value_t = 500, help_heading = "Densification")]
    pub densify_from: u64,
    /// Densify until this step (paper preset).
    #[arg(long, default_value_t = 15_000, help_heading = "Densification")]
    pub densify_until: u64,
    /// Densify every this many steps (paper preset).
    #[arg(long, default_value_t = 100, help_heading = "Densification")]
    pub densify_every: u64,
    /// Reset opacities every this many steps (paper preset).
    #[arg(long, default_value_t = 3000, help_heading = "Densification")]
    pub opacity_reset_every: u64,
    /// Positional gradient threshold for densification.
    #[arg(long, default_value_t = 0.0006, value_parser = positive_f32, help_heading = "Densification")]
    pub grad_threshold: f32,
    /// Scene extent used by densification and the position learning rate.
    #[arg(long, default_value_t = 2.0, value_parser = positive_f32, help_heading = "Densification")]
    pub scene_extent: f32,
    /// Periodic re-initialisation steps (paper preset).
    #[arg(long, value_delimiter = ',', default_values_t = [1500u64, 4500, 7500, 10500], help_heading = "Screws")]
    pub reinit_at: Vec<u64>,
    /// Screw pruning step; screws and angles are frozen after it (paper preset).
    #[arg(long, default_value_t = 20_001, help_heading = "Screws")]
    pub screw_prune_at: u64,
    /// Screws at or below this confidence are pruned, and not rendered while training.
    #[arg(long, default_value_t = screwsplat_model::ACTIVE_CONFIDENCE, value_parser = unit_f32, help_heading = "Screws")]
    pub min_confidence: f32,
    /// Revolute screws whose angle range is at or below this (rad) are pruned.
    #[arg(long, default_value_t = 0.1, value_parser = non_negative, help_heading = "Screws")]
    pub min_range_revolute: f64,
    /// Prismatic screws whose range is at or below this (scene units) are pruned.
    #[arg(long, default_value_t = 0.03, value_parser = non_negative, help_heading = "Screws")]
    pub min_range_prismatic: f64,
    /// At the pruning step, also fold away each screw whose Gaussians can go
    /// to the base or to a parallel screw of the same type while the image
    /// loss rises by at most this fraction (a part every configuration
    /// shows goes to the base only within 5 %); 0 turns it off and keeps
    /// the official pruning alone.
    #[arg(long, default_value_t = 0.15, value_parser = non_negative, help_heading = "Screws")]
    pub fold_tolerance: f64,
    /// After the fold search, split each screw whose part moves as two (two
    /// drawers that one slide took over): the part is cut in two by
    /// position and the halves get their own values, kept when the image
    /// loss falls by more than `--split-gain`.
    /// `false` keeps the fold search alone.
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set, help_heading = "Screws")]
    #[serde(default)]
    pub split_parts: bool,
    /// After the fold search and the splits, try each hinge whose axis
    /// lies far from its part (a drawer carried about a distant line) as
    /// the slide that moves the part alike, and keep the slide when the
    /// image loss is no higher. `false` keeps every screw's type.
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set, help_heading = "Screws")]
    #[serde(default)]
    pub retype_slides: bool,
    /// Last at the pruning step, search every kept joint's value in every
    /// configuration (a full turn, or 0.3 either way) and keep a value
    /// found where it lowers that configuration's loss by 2 % (a drawer
    /// left behind the body in one configuration). `false` leaves the
    /// trained values.
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set, help_heading = "Screws")]
    #[serde(default)]
    pub audit_values: bool,
    /// Smallest relative loss decrease for which a split is kept.
    #[arg(long, default_value_t = 0.05, value_parser = non_negative, help_heading = "Screws")]
    #[serde(default = "five_hundredths")]
    pub split_gain: f64,
    /// After the fold search and the splits, the screws whose cheapest fold
    /// costs between `--fold-tolerance` and the weak mark (50 %), most
    /// hidden first, get their cheapest folds judged again after this many
    /// training steps, against the unfolded model trained as long: a screw
    /// that only hides a face one configuration never shows (the screen of
    /// a nearly closed lid) is folded once the Gaussians around it have
    /// adapted. 0 turns it off.
    #[arg(
        long,
        default_value_t = 300,
        value_parser = clap::value_parser!(u64).range(0..=MAX_REFIT_STEPS),
        help_heading = "Screws"
    )]
    #[serde(default)]
    pub refit_steps: u64,
    /// Before training, fit each configuration alone for a moment and put
    /// screws for the parts that moved clear of where they were in another
    /// configuration (a door swung far open, a lid seen closed and flat
    /// open) in place of random ones; `false` starts from random screws
    /// alone, as the official code.
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set, help_heading = "Screws")]
    #[serde(default)]
    pub propose_screws: bool,
    /// Training views per configuration on which a fold's loss is measured.
    #[arg(long, default_value_t = 12, help_heading = "Screws")]
    pub fold_views: usize,
    /// Independent starts trained up to `--select-at`, each from its own
    /// random Gaussians and screws; the one whose training loss over the
    /// last eighth of those steps is lowest goes on to the end. Whether a
    /// far motion (a lid opening 180 degrees) is found depends on the
    /// start: one start found the shared laptop sample's lid on two seeds
    /// of five, three on every seed tried. 1 is the official single start.
    #[arg(
        long,
        default_value_t = DEFAULT_STARTS,
        value_parser = clap::value_parser!(u64).range(1..=MAX_STARTS as u64),
        help_heading = "Screws"
    )]
    #[serde(default = "one_start")]
    pub starts: u64,
    /// Step at which the starts are compared (paper preset; after the last
    /// re-initialisation and before screw pruning).
    #[arg(long, default_value_t = 15_000, help_heading = "Screws")]
    #[serde(default = "paper_select_at")]
    pub select_at: u64,
    /// Multiplier on the learning rates of joint angles, screws and
    /// confidences (default 1, the official rates).
    #[arg(long, value_parser = positive_f32, help_heading = "Schedule")]
    pub motion_lr_scale: Option<f32>,
    /// A further multiplier on the joint-angle learning rate alone (default:
    /// 1 for paper, 2 for fast). The fast schedule puts re-initialisations
    /// 3.75 times closer, and a door that swings through 80 degrees needs its
    /// angles to travel that far between two of them; raising the screw and
    /// confidence rates as well splits a laptop lid over several screws.
    #[arg(long, value_parser = positive_f32, help_heading = "Schedule")]
    pub angle_lr_scale: Option<f32>,
    /// After screw pruning, keep refining screws and joint values (the
    /// official code freezes them there) with every Gaussian given to its
    /// most probable part alone; `false` is the official fine-tune.
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set, help_heading = "Screws")]
    #[serde(default)]
    pub joint_refine: bool,
    /// Learning-rate factor of screws and joint values when the joint
    /// refinement starts; it decays log-linearly to `--refine-lr-end` at
    /// the last step.
    #[arg(long, default_value_t = 1.0, value_parser = positive_f32, help_heading = "Screws")]
    #[serde(default = "one")]
    pub refine_lr_start: f32,
    /// Learning-rate factor of screws and joint values at the last step.
    #[arg(long, default_value_t = 0.01, value_parser = positive_f32, help_heading = "Screws")]
    #[serde(default = "one_hundredth")]
    pub refine_lr_end: f32,
    /// How joint values follow their parameters: `linear` (any angle, any
    /// slide length) or `sigmoid` (the official code's bounded map: at most
    /// 90 degrees or 0.3 scene units from the reference configuration).
    #[arg(long, default_value_t = AngleMap::Linear, help_heading = "Screws")]
    #[serde(default = "AngleMap::official")]
    pub angle_map: AngleMap,
    /// Write a checkpoint every this many steps.
    #[arg(long, default_value_t = 500, help_heading = "Output")]
    pub checkpoint_every: u64,
    /// Log a record every this many steps.
    #[arg(long, default_value_t = 50, help_heading = "Output")]
    pub log_every: u64,
    /// Use every step count as given, whatever the preset and the number
    /// of iterations (a static fit's 3DGS schedule, [`TrainConfig::into_static`]).
    #[arg(skip)]
    #[serde(default)]
    pub absolute_schedule: bool,
}

impl Default for TrainConfig {
    /// The command line's defaults: the `#[arg]` attributes above are the
    /// one place where they are written.
    fn default() -> Self {
        #[derive(clap::Parser)]
        struct Defaults {
            #[command(flatten)]
            config: TrainConfig,
        }
        <Defaults as clap::Parser>::try_parse_from(["fit"])
            .expect("the defaults of the command line parse")
            .config
    }
}

fn one() -> f32 {
    1.0
}

/// A run saved before starts existed had one.
fn one_start() -> u64 {
    1
}

fn paper_select_at() -> u64 {
    15_000
}

/// Independent starts of a fit unless told otherwise.
pub const DEFAULT_STARTS: u64 = 3;

/// Most independent starts of one fit.
pub const MAX_STARTS: usize = 16;

fn one_hundredth() -> f32 {
    0.01
}

/// Most training steps a fold may be given before it is judged: each
/// weak screw's folds cost that many steps apiece.
pub const MAX_REFIT_STEPS: u64 = 100_000;

fn five_hundredths() -> f64 {
    0.05
}

/// Steps of the standard 3D Gaussian splatting schedule.
pub const STATIC_ITERATIONS: u64 = 30_000;

impl TrainConfig {
    /// The same settings for plain 3D Gaussian splatting of one
    /// configuration: no screws, no proposals, starts, re-initialisations
    /// or pruning step, and the standard 3DGS schedule in absolute steps
    /// (30,000 steps unless `iterations` says otherwise; densification every
    /// 100 steps from 500 to 15,000, opacity reset every 3,000, SH degree up
    /// every 1,000), as given by this config's fields for those steps.
    pub fn into_static(self) -> TrainConfig {
        let iterations = self.iterations.unwrap_or(STATIC_ITERATIONS);
        TrainConfig {
            preset: Preset::Paper,
            iterations: Some(iterations),
            absolute_schedule: true,
            beta: 0.0,
            spawn: None,
            revolute_screws: 0,
            prismatic_screws: 0,
            reinit_at: Vec::new(),
            // Past the last step: never reached.
            screw_prune_at: iterations.saturating_add(1),
            select_at: iterations.saturating_add(1),
            starts: 1,
            propose_screws: false,
            fold_tolerance: 0.0,
            split_parts: false,
            retype_slides: false,
            audit_values: false,
            refit_steps: 0,
            joint_refine: false,
            ..self
        }
    }

    /// Checks the relative loss changes, which a config.json read back on
    /// resume brings without the command line's checks.
    pub fn check(&self) -> Result<(), String> {
        for (name, v) in [
            ("fold_tolerance", self.fold_tolerance),
            ("split_gain", self.split_gain),
            ("min_range_revolute", self.min_range_revolute),
            ("min_range_prismatic", self.min_range_prismatic),
            ("beta", self.beta as f64),
        ] {
            finite_non_negative(v).map_err(|e| format!("{name}: {e}"))?;
        }
        for (name, v) in [
            ("lambda_dssim", self.lambda_dssim),
            ("min_confidence", self.min_confidence),
        ] {
            in_unit(v).map_err(|e| format!("{name}: {e}"))?;
        }
        for (name, v) in [
            ("init_extent", Some(self.init_extent)),
            ("grad_threshold", Some(self.grad_threshold)),
            ("scene_extent", Some(self.scene_extent)),
            ("refine_lr_start", Some(self.refine_lr_start)),
            ("refine_lr_end", Some(self.refine_lr_end)),
            ("motion_lr_scale", self.motion_lr_scale),
            ("angle_lr_scale", self.angle_lr_scale),
        ] {
            if let Some(v) = v {
                positive(v).map_err(|e| format!("{name}: {e}"))?;
            }
        }
        if self.sh_degree > 3 {
            return Err(format!("sh_degree: {} is above 3", self.sh_degree));
        }
        if self.iterations == Some(0) {
            return Err("iterations: 0 steps fit nothing".into());
        }
        if !(1..=MAX_STARTS as u64).contains(&self.starts) {
            return Err(format!(
                "starts: {} is outside 1..={MAX_STARTS}",
                self.starts
            ));
        }
        let s = self.resolved();
        if self.starts > 1 && !(s.select_at > 0 && s.select_at < s.screw_prune_at) {
            return Err(format!(
                "select_at: the starts are compared at step {} of {}, which is not \
                 before screw pruning (step {})",
                s.select_at, s.iterations, s.screw_prune_at
            ));
        }
        if self.refit_steps > MAX_REFIT_STEPS {
            return Err(format!(
                "refit_steps: {} is above the most allowed, {MAX_REFIT_STEPS}",
                self.refit_steps
            ));
        }
        Ok(())
    }
}

/// A finite number at or above zero, for relative loss changes.
fn non_negative(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .parse()
        .map_err(|e| format!("{s:?} is not a number: {e}"))?;
    finite_non_negative(v)
}

fn non_negative_f32(s: &str) -> Result<f32, String> {
    non_negative(s).map(|v| v as f32)
}

/// A number in `[0, 1]`: a weight or a probability.
/// Parses a flag value in `[0, 1]`.
pub fn unit_f32(s: &str) -> Result<f32, String> {
    let v: f32 = s
        .parse()
        .map_err(|e| format!("{s:?} is not a number: {e}"))?;
    in_unit(v)
}

fn in_unit(v: f32) -> Result<f32, String> {
    if (0.0..=1.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{v} must be a number in [0, 1]"))
    }
}

/// A finite number above zero: a size, a threshold or a rate factor.
/// Parses a finite flag value above 0.
pub fn positive_f32(s: &str) -> Result<f32, String> {
    let v: f32 = s
        .parse()
        .map_err(|e| format!("{s:?} is not a number: {e}"))?;
    positive(v)
}

fn positive(v: f32) -> Result<f32, String> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(format!("{v} must be a finite number above 0"))
    }
}

fn finite_non_negative(v: f64) -> Result<f64, String> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(format!("{v} must be a finite number at or above 0"))
    }
}

/// Steps of the paper's schedule.
pub const PAPER_ITERATIONS: u64 = 30_000;
/// Steps of the fast preset.
pub const FAST_ITERATIONS: u64 = 8_000;

/// The schedule with every step count in absolute steps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Schedule {
    /// Total steps.
    pub iterations: u64,
    /// SH degree raise period.
    pub sh_every: u64,
    /// Densification start.
    pub densify_from: u64,
    /// Densification end.
    pub densify_until: u64,
    /// Densification period.
    pub densify_every: u64,
    /// Opacity reset period.
    pub opacity_reset_every: u64,
    /// Re-initialisation steps.
    pub reinit_at: Vec<u64>,
    /// Screw pruning step.
    pub screw_prune_at: u64,
    /// Step at which independent starts are compared.
    #[serde(default)]
    pub select_at: u64,
}

/// The starts are compared on their mean training objective over the last
/// `select_at / SELECT_WINDOW_DIVISOR` steps before `select_at` (500 of the
/// fast schedule's 4,000, 1,875 of the paper's 15,000): about two passes
/// over 48 views of five configurations, all after the last opacity reset.
pub const SELECT_WINDOW_DIVISOR: u64 = 8;

/// The steps whose training objective decides between starts compared at
/// step `select_at`: the last `select_at / SELECT_WINDOW_DIVISOR` of them
/// (at least one).
pub fn select_window(select_at: u64) -> std::ops::RangeInclusive<u64> {
    let w = (select_at / SELECT_WINDOW_DIVISOR).max(1);
    select_at.saturating_sub(w) + 1..=select_at
}

impl Schedule {
    /// [`select_window`] of this schedule's comparison step.
    pub fn select_window(&self) -> std::ops::RangeInclusive<u64> {
        select_window(self.select_at)
    }
}

impl TrainConfig {
    /// The learning-rate multiplier for motion parameters.
    pub fn motion_lr_scale(&self) -> f32 {
        self.motion_lr_scale.unwrap_or(1.0)
    }

    /// The factor on the screw and joint-angle learning rates at `step`:
    /// 1 before the pruning step; during the joint refinement, log-linear
    /// from `refine_lr_start` to `refine_lr_end` over the remaining steps.
    pub fn motion_factor(&self, s: &Schedule, step: u64) -> f32 {
        if !self.joint_refine || step < s.screw_prune_at {
            return 1.0;
        }
        let span = s.iterations.saturating_sub(s.screw_prune_at).max(1) as f64;
        let t = ((step - s.screw_prune_at) as f64 / span).clamp(0.0, 1.0);
        let (a, b) = (
            (self.refine_lr_start.max(1e-12) as f64).ln(),
            (self.refine_lr_end.max(1e-12) as f64).ln(),
        );
        (a + (b - a) * t).exp() as f32
    }

    /// The configuration with its preset's settings in place of the
    /// defaults of the fields not in `given` (their serde names, as
    /// [`crate::FitOptions::given`] holds them): `real` sets `beta`.
    pub fn with_preset_defaults(mut self, given: &[String]) -> Self {
        if self.preset == Preset::Real && !given.iter().any(|g| g == "beta") {
            self.beta = REAL_BETA;
        }
        self
    }

    /// Training steps of the whole fit: every start up to the comparison
    /// step, then the chosen one to the end.
    pub fn fit_steps(&self) -> u64 {
        let s = self.resolved();
        s.iterations + self.starts.saturating_sub(1) * s.select_at
    }

    /// The extra learning-rate multiplier for joint angles of this preset.
    pub fn angle_lr_scale(&self) -> f32 {
        self.angle_lr_scale.unwrap_or(match self.preset {
            Preset::Paper => 1.0,
            Preset::Fast | Preset::Real => 2.0,
        })
    }

    /// Step counts for this preset: the paper's schedule scaled by
    /// `iterations / 30000`, so every phase keeps its share of the run.
    pub fn resolved(&self) -> Schedule {
        let iterations = self.iterations.unwrap_or(match self.preset {
            Preset::Paper => PAPER_ITERATIONS,
            Preset::Fast | Preset::Real => FAST_ITERATIONS,
        });
        let f = if self.absolute_schedule {
            1.0
        } else {
            iterations as f64 / PAPER_ITERATIONS as f64
        };
        let s = |v: u64| ((v as f64 * f).round() as u64).max(1);
        Schedule {
            iterations,
            sh_every: s(self.sh_every),
            densify_from: s(self.densify_from),
            densify_until: s(self.densify_until),
            densify_every: s(self.densify_every),
            opacity_reset_every: s(self.opacity_reset_every),
            reinit_at: self.reinit_at.iter().map(|&v| s(v)).collect(),
            screw_prune_at: s(self.screw_prune_at),
            select_at: s(self.select_at),
        }
    }
}

#[cfg(test)]
mod tests {
    /// The defaults come from the command line's attributes alone; these
    /// are the official code's numbers and ours.
    #[test]
    fn the_defaults_are_the_official_schedule() {
        let c = super::TrainConfig::default();
        assert_eq!(c.preset, super::Preset::Fast);
        assert_eq!((c.iterations, c.seed), (None, 0));
        assert_eq!((c.beta, c.lambda_dssim), (0.002, 0.2));
        assert_eq!((c.init_gaussians, c.init_extent), (10_000, 0.5));
        assert_eq!(
            (c.revolute_screws, c.prismatic_screws, c.sh_degree),
            (8, 8, 3)
        );
        assert_eq!(
            (
                c.densify_from,
                c.densify_until,
                c.densify_every,
                c.opacity_reset_every
            ),
            (500, 15_000, 100, 3000)
        );
        assert_eq!(c.reinit_at, vec![1500, 4500, 7500, 10500]);
        assert_eq!((c.screw_prune_at, c.min_confidence), (20_001, 0.1));
        assert_eq!((c.starts, c.select_at), (super::DEFAULT_STARTS, 15_000));
        assert!(c.joint_refine && c.split_parts && c.retype_slides && c.audit_values);
        assert_eq!((c.checkpoint_every, c.log_every), (500, 50));
    }

    use super::*;

    #[test]
    fn a_static_config_has_no_screws_and_the_3dgs_schedule_in_absolute_steps() {
        let c = TrainConfig::default().into_static();
        assert_eq!(c.revolute_screws + c.prismatic_screws, 0);
        assert_eq!(
            (c.starts, c.propose_screws, c.fold_tolerance),
            (1, false, 0.0)
        );
        let s = c.resolved();
        assert_eq!(s.iterations, STATIC_ITERATIONS);
        assert_eq!(
            (s.densify_from, s.densify_until, s.densify_every),
            (500, 15_000, 100)
        );
        assert_eq!((s.opacity_reset_every, s.sh_every), (3000, 1000));
        assert!(s.reinit_at.is_empty() && s.screw_prune_at > s.iterations);
        // Fewer steps do not shrink the schedule, as they do for a fit.
        let short = TrainConfig {
            iterations: Some(2000),
            ..TrainConfig::default()
        };
        assert_eq!(short.resolved().densify_from, 33);
        let s = short.into_static().resolved();
        assert_eq!(
            (s.iterations, s.densify_from, s.sh_every),
            (2000, 500, 1000)
        );
        assert!(s.select_at > 2000);
        assert_eq!(TrainConfig::default().into_static().check(), Ok(()));
    }

    #[test]
    fn a_config_with_a_negative_split_gain_is_refused() {
        let mut c = TrainConfig::default();
        assert_eq!(c.check(), Ok(()));
        c.split_gain = -0.1;
        let e = c.check().unwrap_err();
        assert!(e.starts_with("split_gain"), "{e}");
    }

    #[test]
    fn a_config_with_too_many_refit_steps_is_refused() {
        let mut c = TrainConfig {
            refit_steps: MAX_REFIT_STEPS,
            ..TrainConfig::default()
        };
        assert_eq!(c.check(), Ok(()));
        c.refit_steps = MAX_REFIT_STEPS + 1;
        let e = c.check().unwrap_err();
        assert!(e.starts_with("refit_steps"), "{e}");
    }

    #[test]
    fn starts_must_be_compared_before_screw_pruning() {
        let mut c = TrainConfig {
            starts: 3,
            ..TrainConfig::default()
        };
        assert_eq!(c.resolved().select_at, 4000);
        c.select_at = 20_001;
        let e = c.check().unwrap_err();
        assert!(e.starts_with("select_at"), "{e}");
        c.starts = 1;
        assert_eq!(c.check(), Ok(()), "one start is never compared");
        c.starts = 0;
        assert!(c.check().unwrap_err().starts_with("starts"));
    }

    #[test]
    fn a_config_saved_before_starts_existed_has_one_start() {
        let mut v = serde_json::to_value(TrainConfig::default()).unwrap();
        let o = v.as_object_mut().unwrap();
        o.remove("starts");
        o.remove("select_at");
        let c: TrainConfig = serde_json::from_value(v).unwrap();
        assert_eq!((c.starts, c.select_at), (1, 15_000));
    }

    #[test]
    fn relative_loss_flags_reject_negative_and_non_finite_values() {
        assert_eq!(non_negative("0.05"), Ok(0.05));
        assert_eq!(non_negative("0"), Ok(0.0));
        for bad in ["-0.1", "nan", "inf", "x"] {
            assert!(non_negative(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn paper_schedule_is_unscaled_and_fast_is_proportional() {
        let mut c = TrainConfig {
            preset: Preset::Paper,
            ..TrainConfig::default()
        };
        let p = c.resolved();
        assert_eq!(p.iterations, 30_000);
        assert_eq!(p.reinit_at, vec![1500, 4500, 7500, 10500]);
        assert_eq!(p.screw_prune_at, 20_001);
        c.preset = Preset::Fast;
        c.iterations = Some(3000);
        let f = c.resolved();
        assert_eq!(f.reinit_at, vec![150, 450, 750, 1050]);
        assert_eq!(f.densify_every, 10);
        assert_eq!(f.screw_prune_at, 2000);
        assert_eq!(f.select_at, 1500);
        assert_eq!((c.motion_lr_scale(), c.angle_lr_scale()), (1.0, 2.0));
        c.angle_lr_scale = Some(1.0);
        assert_eq!(c.angle_lr_scale(), 1.0);
        c.preset = Preset::Paper;
        c.angle_lr_scale = None;
        assert_eq!((c.motion_lr_scale(), c.angle_lr_scale()), (1.0, 1.0));
    }

    #[test]
    fn the_real_preset_is_the_fast_schedule_with_the_real_beta_unless_given() {
        let fast = TrainConfig::default();
        let real = TrainConfig {
            preset: Preset::Real,
            ..TrainConfig::default()
        };
        assert_eq!(real.resolved(), fast.resolved());
        assert_eq!(real.angle_lr_scale(), fast.angle_lr_scale());
        assert_eq!(real.clone().with_preset_defaults(&[]).beta, REAL_BETA);
        let mut given = real.clone();
        given.beta = 0.003;
        assert_eq!(given.with_preset_defaults(&["beta".into()]).beta, 0.003);
        assert_eq!(fast.with_preset_defaults(&[]).beta, 0.002);
    }
}
