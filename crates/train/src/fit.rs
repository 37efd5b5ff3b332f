//! The training loop: the official schedule over a dataset, with
//! checkpoints, a log of curves and NaN detection.

use crate::adam::{Group, ModelOptimizer};
use crate::config::{Schedule, Spawn, TrainConfig};
use crate::densify::{DensifyConfig, DensifyStats, densify_and_prune, reset_opacity};
use crate::fold::hidden_share;
use crate::grads::Grads;
use crate::log::LogRecord;
use crate::profile::{Stage, StageTimes};
use crate::report::WEAK_FOLD_COST;
use crate::schedule::{Frozen, LearningRates};
use crate::step::{Posed, RenderStep, StepGrads};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use screwsplat_data::Dataset;
use screwsplat_math::{Camera, JointKind};
use screwsplat_model::{JointAngles, Model, ReplicateOptions, ScrewPrimitive, Screws};
use screwsplat_render::{CpuBackend, RasterConfig};
use std::time::Instant;

/// Errors of a fit.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// The dataset cannot be fitted.
    #[error("{0}")]
    Dataset(String),
    /// A value became NaN or infinite.
    #[error("step {step}: {what} became non-finite; {}", checkpoint_note(*.checkpoint))]
    NonFinite {
        /// Step at which it happened.
        step: u64,
        /// Which parameter group or value.
        what: String,
        /// Step of the last checkpoint written (0: none yet).
        checkpoint: u64,
    },
    /// The fit ran to its end but its model shows nothing.
    #[error("{0}")]
    Empty(String),
    /// Rendering failed.
    #[error("step {step}: rendering failed: {message}")]
    Render {
        /// Step.
        step: u64,
        /// The renderer's message.
        message: String,
    },
    /// Reading or writing run files failed.
    #[error("{0}")]
    Io(String),
}

impl TrainError {
    /// A file problem, said with the file's path.
    pub(crate) fn io(path: &std::path::Path, e: impl std::fmt::Display) -> Self {
        Self::Io(format!("{}: {e}", path.display()))
    }
}

fn checkpoint_note(step: u64) -> String {
    if step == 0 {
        "no checkpoint was written yet".into()
    } else {
        format!("the last checkpoint (step {step}) is intact")
    }
}

/// Phase of the schedule a step belongs to.
pub fn phase(s: &Schedule, step: u64) -> &'static str {
    if step >= s.screw_prune_at {
        "fine-tune"
    } else if step < s.densify_until {
        "densify"
    } else {
        "refine"
    }
}

/// What the loop reports after each step.
#[derive(Debug, Clone)]
pub struct StepInfo {
    /// Steps done.
    pub step: u64,
    /// Total steps of this trainer.
    pub total: u64,
    /// Steps done over the whole fit, every start included.
    pub fit_done: u64,
    /// Steps of the whole fit, every start included.
    pub fit_total: u64,
    /// The start being trained and the number of starts, while they are
    /// trained apart.
    pub start: Option<(u64, u64)>,
    /// The configuration fitted alone and the number of configurations,
    /// while screws are proposed before training; `step`, `total`,
    /// `fit_done` and `fit_total` then count the static fits' steps.
    pub proposing: Option<(usize, usize)>,
    /// Loss of the step.
    pub loss: f32,
    /// PSNR of the step's render (dB).
    pub psnr: f32,
    /// Part-aware Gaussians.
    pub gaussians: usize,
    /// Screws with confidence above the rendering threshold, as `r`/`p`.
    pub confident: String,
}

/// Per-step values summed between log records.
#[derive(Debug, Clone, Copy, Default)]
struct Window {
    loss: f64,
    psnr: f64,
    l1: f64,
    ssim: f64,
    steps: u64,
}

/// Trainable state of a run.
pub struct Trainer<'a> {
    /// The dataset.
    pub dataset: &'a Dataset,
    /// Configuration.
    pub config: TrainConfig,
    /// Seed of every random choice of this trainer: the configuration's
    /// seed, or for another start, [`start_seed`] of it.
    pub seed: u64,
    /// Resolved schedule.
    pub schedule: Schedule,
    /// The model.
    pub model: Model,
    /// The optimiser.
    pub optimizer: ModelOptimizer,
    /// Densification statistics.
    pub stats: DensifyStats,
    /// Next step to run.
    pub step: u64,
    /// Rasterizer settings (white background).
    pub raster: RasterConfig,
    frames: Vec<(usize, usize)>,
    backend: CpuBackend,
    /// Sums since the last log record.
    window: Window,
    /// Redundant screws folded at the pruning step.
    pub folds: crate::fold::FoldSearch,
    /// Screws split at the pruning step, in order.
    pub splits: Vec<crate::split::SplitDecision>,
    /// Hinges that became slides at the pruning step.
    pub retyped: Vec<crate::retype::RetypeDecision>,
    /// Values moved by the audit at the pruning step.
    pub audited: crate::audit::Audit,
    /// Invisible Gaussians removed at the pruning step.
    pub pruned_invisible: usize,
    /// Where the time of the last step went.
    pub step_times: StageTimes,
}

/// The seed of start `start` of a fit seeded `seed`. Start 0 keeps the
/// fit's own seed, so a one-start fit is the same run.
pub fn start_seed(seed: u64, start: u64) -> u64 {
    if start == 0 {
        return seed;
    }
    // SplitMix64's finaliser: nearby seeds and starts give unrelated streams.
    let mut z = seed ^ start.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xD1B5_4A32_D192_ED03;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Seeded generator for a purpose and step, so that nothing random has to
/// be saved in a checkpoint.
fn rng_for(seed: u64, purpose: u64, index: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed ^ purpose.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    r.set_stream(index);
    r
}

impl<'a> Trainer<'a> {
    /// A fresh run.
    pub fn new(dataset: &'a Dataset, config: TrainConfig) -> Result<Self, TrainError> {
        Self::for_start(dataset, config, 0)
    }

    /// A fresh run of start `start` (see [`start_seed`]).
    pub fn for_start(
        dataset: &'a Dataset,
        config: TrainConfig,
        start: u64,
    ) -> Result<Self, TrainError> {
        let seed = start_seed(config.seed, start);
        let k = dataset.configurations.len();
        let (nr, np) = match config.spawn {
            None => (config.revolute_screws, config.prismatic_screws),
            Some(Spawn::Revolute) => (1, 0),
            Some(Spawn::Prismatic) => (0, 1),
        };
        // Without screws the fit is plain splatting, of one configuration
        // or more.
        if k == 0 || (k < 2 && nr + np > 0) {
            return Err(TrainError::Dataset(format!(
                "the dataset has {k} configuration(s): at least 2 are needed to see any motion"
            )));
        }
        let schedule = config.resolved();
        let sh_coeffs = ((config.sh_degree + 1) * (config.sh_degree + 1)) as usize;
        let mut model = Model::init(
            config.init_gaussians,
            config.init_extent,
            nr,
            np,
            k,
            sh_coeffs,
            seed,
        );
        if config.spawn.is_some() {
            let items: Vec<ScrewPrimitive> = model
                .screws
                .items
                .iter()
                // Same raw draws, confidence fixed at 1.
                .map(|s| s.with_fixed_confidence())
                .collect();
            model.screws = Screws { items };
            model.angles = JointAngles::for_screws(k, &model.screws);
        }
        model.angles.set_map(config.angle_map);
        model.min_confidence = config.min_confidence;
        let base = LearningRates::default();
        let f = config.motion_lr_scale();
        let lr = LearningRates {
            spatial_scale: config.scene_extent,
            means_max_steps: schedule.iterations,
            angles: base.angles * f * config.angle_lr_scale(),
            screw: base.screw * f,
            gamma: base.gamma * f,
            ..base
        };
        let optimizer = ModelOptimizer::new(&model, lr);
        let stats = DensifyStats::new(model.gaussians.len());
        let frames = dataset
            .configurations
            .iter()
            .enumerate()
            .flat_map(|(ci, c)| (0..c.frames.len()).map(move |fi| (ci, fi)))
            .collect();
        Ok(Self {
            dataset,
            config,
            seed,
            schedule,
            model,
            optimizer,
            stats,
            step: 0,
            raster: RasterConfig {
                background: [1.0; 3],
                ..RasterConfig::default()
            },
            frames,
            backend: CpuBackend,
            window: Window::default(),
            folds: Default::default(),
            splits: Vec::new(),
            retyped: Vec::new(),
            audited: Default::default(),
            pruned_invisible: 0,
            step_times: StageTimes::default(),
        })
    }

    /// Starts from `g` instead of the random Gaussians (fresh optimiser
    /// state and densification statistics).
    pub fn replace_gaussians(
        &mut self,
        g: screwsplat_model::PartGaussians,
    ) -> Result<(), TrainError> {
        let want_parts = self.model.screws.len() + 1;
        let want_sh = self.model.gaussians.sh_coeffs;
        if g.n_parts != want_parts || g.sh_coeffs != want_sh {
            return Err(TrainError::Dataset(format!(
                "the initial Gaussians have {} parts and {} SH coefficients per channel; \
                 the model needs {want_parts} and {want_sh}",
                g.n_parts, g.sh_coeffs
            )));
        }
        if g.is_empty() {
            return Err(TrainError::Dataset(
                "the initial Gaussians are empty".into(),
            ));
        }
        g.validate()
            .map_err(|e| TrainError::Dataset(format!("the initial Gaussians: {e}")))?;
        self.model.gaussians = g;
        let lr = *self.optimizer.learning_rates();
        self.optimizer = ModelOptimizer::new(&self.model, lr);
        self.stats = DensifyStats::new(self.model.gaussians.len());
        Ok(())
    }

    /// The (configuration, frame) trained at `step`: a fresh permutation of
    /// all training images every epoch, as 3DGS's viewpoint stack.
    fn frame_at(&self, step: u64) -> (usize, usize) {
        let n = self.frames.len() as u64;
        let epoch = step / n;
        let mut order: Vec<usize> = (0..self.frames.len()).collect();
        order.shuffle(&mut rng_for(self.seed, 1, epoch));
        self.frames[order[(step % n) as usize]]
    }

    fn frozen(&self) -> Frozen {
        let after_prune = self.step >= self.schedule.screw_prune_at;
        let refine = after_prune && self.config.joint_refine;
        Frozen {
            screws: after_prune && !refine,
            angles: after_prune && !refine,
            gamma: after_prune || self.config.spawn.is_some(),
            part_logits: refine,
        }
    }

    pub(crate) fn replicate_options(&self) -> ReplicateOptions {
        ReplicateOptions {
            active_gamma: self.config.min_confidence,
            min_alpha: self.raster.alpha_min,
            sh_degree: self.model.sh_degree,
        }
    }

    /// Runs one step and returns its loss and PSNR.
    pub fn step_once(&mut self) -> Result<(f32, f32), TrainError> {
        let step = self.step;
        let s = &self.schedule;
        if step > 0
            && step.is_multiple_of(s.sh_every)
            && self.model.sh_degree < self.config.sh_degree
        {
            self.model.sh_degree += 1;
        }
        let (ci, fi) = self.frame_at(step);
        let frame = &self.dataset.configurations[ci].frames[fi];
        let cam: Camera = frame.camera;
        let target = frame.rgb_over_white();
        let ropts = self.replicate_options();
        let m = &self.model;
        let mut times = StageTimes::default();
        let t = Instant::now();
        let posed = Posed::new(m, &m.angles, ci, &ropts);
        times.add(Stage::Replicate, t.elapsed());
        let render_err = |e: screwsplat_render::RenderError| TrainError::Render {
            step,
            message: e.to_string(),
        };
        let RenderStep {
            render: fwd,
            loss,
            grads: step_grads,
            times: step_times,
        } = posed
            .render_loss_grad(
                &self.backend,
                &cam,
                &self.raster,
                &target,
                self.config.lambda_dssim,
                true,
            )
            .map_err(render_err)?;
        let f = fwd.stats.times;
        for (stage, d) in [
            (Stage::Project, f.project),
            (Stage::SortBin, f.sort_bin),
            (Stage::Blend, f.blend),
            (Stage::Compose, f.compose),
            (Stage::Loss, step_times.loss),
            (Stage::RasterBackward, step_times.raster_backward),
            (Stage::ModelBackward, step_times.model_backward),
        ] {
            times.add(stage, d);
        }
        let t = Instant::now();
        let psnr = screwsplat_render::psnr(&fwd.images.rgb, &target).map_err(render_err)? as f32;
        let l1 = fwd
            .images
            .rgb
            .iter()
            .zip(&target)
            .map(|(a, b)| (a - b).abs() as f64)
            .sum::<f64>()
            / target.len().max(1) as f64;
        // The loss is (1 - lambda) L1 + lambda (1 - SSIM), so SSIM follows.
        let lambda = self.config.lambda_dssim as f64;
        let ssim = if lambda > 0.0 {
            1.0 - (loss as f64 - (1.0 - lambda) * l1) / lambda
        } else {
            f64::NAN
        };
        times.add(Stage::Metrics, t.elapsed());
        // Asked for, the gradients are missing only when the loss is not finite.
        let Some(StepGrads {
            replicas: g,
            model: mg,
        }) = step_grads
        else {
            return Err(self.non_finite("the image loss"));
        };
        let t = Instant::now();
        let mut grads = Grads::from_model_grads_owned(mg, m.n_configs());
        let mut total = loss;
        if self.config.spawn.is_none() && step < s.screw_prune_at {
            let (p, dg) = screwsplat_model::parsimony(&m.screws, self.config.beta);
            total += p;
            grads.add_gamma(&dg);
        }
        if let Some(what) = grads.first_non_finite() {
            return Err(self.non_finite(&format!("the gradient of {what}")));
        }
        times.add(Stage::FiniteCheck, t.elapsed());
        let t = Instant::now();
        if step < s.densify_until {
            self.stats.accumulate_weighted(
                posed.map(),
                &self.model.gaussians,
                &g.grad2d_norm,
                &fwd.radii,
            );
        }
        times.add(Stage::DensifyStatistics, t.elapsed());
        let t = Instant::now();
        let frozen = self.frozen();
        let motion = self.config.motion_factor(&self.schedule, step);
        self.optimizer
            .step_scaled(&mut self.model, &grads, step, &frozen, motion);
        times.add(Stage::Optimizer, t.elapsed());
        let t = Instant::now();
        if let Some(group) = first_non_finite_parameter(&self.model) {
            return Err(self.non_finite(&format!("the parameter group '{group}'")));
        }
        times.add(Stage::FiniteCheck, t.elapsed());
        self.step += 1;
        let t = Instant::now();
        self.after_step()?;
        times.add(Stage::Structural, t.elapsed());
        self.step_times = times;
        self.window.loss += total as f64;
        self.window.psnr += psnr as f64;
        self.window.l1 += l1;
        self.window.ssim += ssim;
        self.window.steps += 1;
        Ok((total, psnr))
    }

    fn non_finite(&self, what: &str) -> TrainError {
        TrainError::NonFinite {
            step: self.step,
            what: what.to_string(),
            checkpoint: self.last_checkpoint(),
        }
    }

    fn last_checkpoint(&self) -> u64 {
        let e = self.config.checkpoint_every.max(1);
        (self.step / e) * e
    }

    /// Structural operations due after the step just taken (`self.step`
    /// steps are done).
    fn after_step(&mut self) -> Result<(), TrainError> {
        let done = self.step;
        let s = self.schedule.clone();
        let dcfg = DensifyConfig {
            grad_threshold: self.config.grad_threshold,
            scene_extent: self.config.scene_extent,
            ..DensifyConfig::default()
        };
        if done < s.densify_until && done > s.densify_from && done.is_multiple_of(s.densify_every) {
            let prune_big = done > s.opacity_reset_every;
            let mut rng = rng_for(self.seed, 2, done);
            densify_and_prune(
                &mut self.model,
                &mut self.optimizer,
                &self.stats,
                &dcfg,
                prune_big,
                &mut rng,
            );
            self.stats = DensifyStats::new(self.model.gaussians.len());
        }
        // 3DGS also resets once at the start of densification when the
        // background is white, so early floaters cannot hide the object.
        if done < s.densify_until
            && (done.is_multiple_of(s.opacity_reset_every) || done == s.densify_from)
        {
            reset_opacity(&mut self.model, &mut self.optimizer, 0.01);
        }
        if self.config.spawn.is_none() && s.reinit_at.contains(&done) {
            let m = self
                .model
                .median_configuration(self.config.min_confidence)
                .unwrap_or_else(|| {
                    use rand::Rng;
                    rng_for(self.seed, 4, done).random_range(0..self.model.n_configs())
                });
            self.model.repose(m);
            self.model.reset_parts(0.9);
            // As the official code: moments of everything the re-initialisation
            // moved or reset start again; the screws keep theirs.
            for g in [
                Group::Means,
                Group::Quats,
                Group::PartLogits,
                Group::Gamma,
                Group::Angles,
            ] {
                self.optimizer.zero_moments(g);
            }
        }
        if done == s.screw_prune_at {
            let report = self.model.prune_screws(
                self.config.min_confidence,
                self.config.min_range_revolute,
                self.config.min_range_prismatic,
            );
            self.optimizer.select_rows(&report.kept_gaussians);
            // Gaussians culled in every render from here on get no gradient
            // and stay invisible: dropping them changes nothing but time.
            let visible = self
                .model
                .remove_invisible(self.raster.alpha_min, self.config.min_confidence);
            self.optimizer.select_rows(&visible);
            self.pruned_invisible = visible.iter().filter(|v| !**v).count();
            if self.config.fold_tolerance > 0.0 && self.config.spawn.is_none() {
                let views = crate::fold::FoldViews::new(self.dataset, self.config.fold_views);
                let cfg = crate::fold::FoldConfig {
                    tolerance: self.config.fold_tolerance,
                    lambda_dssim: self.config.lambda_dssim,
                    ..Default::default()
                };
                let ropts = self.replicate_options();
                let render_err = |e: screwsplat_render::RenderError| TrainError::Render {
                    step: done,
                    message: e.to_string(),
                };
                self.folds = crate::fold::fold_redundant(
                    &mut self.model,
                    &views,
                    &self.raster,
                    &ropts,
                    &cfg,
                )
                .map_err(render_err)?;
                if self.config.split_parts {
                    self.splits = crate::split::split_merged(
                        &mut self.model,
                        &views,
                        &self.raster,
                        &ropts,
                        self.config.split_gain,
                        cfg.lambda_dssim,
                        self.config.revolute_screws + self.config.prismatic_screws,
                    )
                    .map_err(render_err)?;
                    // Copies are appended in order: their cost follows.
                    let costs = &mut self.folds.kept_costs;
                    for d in &self.splits {
                        if let Some(c) = costs.get_mut(d.screw) {
                            *c = c.min(d.gain);
                        }
                        costs.push(d.gain);
                    }
                }
                if self.config.retype_slides {
                    self.retyped = crate::retype::retype_slides(
                        &mut self.model,
                        &views,
                        &self.raster,
                        &ropts,
                        cfg.lambda_dssim,
                    )
                    .map_err(render_err)?;
                }
                if self.config.refit_steps > 0 {
                    let started = Instant::now();
                    self.refit_folds(&views, &cfg, &ropts)?;
                    self.folds.refit_seconds = started.elapsed().as_secs_f64();
                }
                if self.config.audit_values {
                    self.audited = crate::audit::audit_values(
                        &mut self.model,
                        &views,
                        &self.raster,
                        &ropts,
                        cfg.lambda_dssim,
                    )
                    .map_err(render_err)?;
                }
            }
            settle_after_prune(
                &mut self.model,
                &mut self.optimizer,
                self.config.joint_refine,
            );
            self.stats = DensifyStats::new(self.model.gaussians.len());
        }
        Ok(())
    }

    /// The second look at weakly supported screws (`refit_steps`): the
    /// screws whose cheapest fold cost lies between the fold tolerance and
    /// [`WEAK_FOLD_COST`] are taken most hidden first
    /// ([`second_look_suspects`]); each one's shortlisted folds (into the
    /// base only for a part that some configuration all but hides) are
    /// trained for `refit_steps` steps from here, as is the unfolded model,
    /// and the first screw whose cheapest trained fold is within
    /// [`second_look_tolerance`] of the unfolded model's loss is folded;
    /// then the search repeats. The fold search judges a fold with every
    /// Gaussian where it was, so it overstates the cost of folding a screw
    /// that only hides a face one configuration never shows: once folded,
    /// that face sits behind its part, and a few steps make the part
    /// opaque over it.
    fn refit_folds(
        &mut self,
        views: &crate::fold::FoldViews<'_>,
        cfg: &crate::fold::FoldConfig,
        ropts: &ReplicateOptions,
    ) -> Result<(), TrainError> {
        let done = self.step;
        let render_err = |e: screwsplat_render::RenderError| TrainError::Render {
            step: done,
            message: e.to_string(),
        };
        loop {
            let coverage = views
                .part_coverage(&self.model, &self.raster, ropts)
                .map_err(render_err)?;
            let fixed: Vec<bool> = self
                .model
                .screws
                .items
                .iter()
                .map(|s| s.fixed_confidence)
                .collect();
            let suspects =
                second_look_suspects(&self.folds.kept_costs, &coverage, &fixed, cfg.tolerance);
            if suspects.is_empty() {
                return Ok(());
            }
            let before = self.refit_loss(self.model.clone(), views, ropts)?;
            let revalue = crate::fold::revalue_for(&self.model);
            let mut applied = false;
            for (hidden, j) in suspects {
                // Only a screw whose part some configuration all but hides
                // may go to the base: the Blender cabinet's door (a share
                // of 0.21) cost 11 % there after the refit, within the 15 %
                // tolerance that then applied to every share, while the
                // spurious slides folded so had 0.004.
                let list = crate::fold::shortlist(
                    &self.model,
                    j,
                    revalue,
                    hidden >= MAX_HIDDEN_SHARE_INTO_BASE,
                    views,
                    &self.raster,
                    ropts,
                    cfg,
                )
                .map_err(render_err)?;
                let mut best: Option<(f64, screwsplat_model::FoldTarget, Model)> = None;
                for (_, target, trial) in list {
                    let loss = self.refit_loss(trial.clone(), views, ropts)?;
                    if best.as_ref().is_none_or(|b| loss < b.0) {
                        best = Some((loss, target, trial));
                    }
                }
                let share = coverage[j].iter().sum::<f64>() / coverage[j].len().max(1) as f64;
                let cost = best
                    .as_ref()
                    .map(|b| b.0 / before.max(1e-12) - 1.0)
                    .filter(|c| c.is_finite());
                let fold = cost.is_some_and(|c| c <= second_look_tolerance(hidden, cfg.tolerance));
                self.folds.second_look.push(crate::fold::SecondLook {
                    screw: j,
                    hidden_share: hidden,
                    part_share: share,
                    cost,
                    folded: fold,
                });
                if let Some((loss, target, trial)) = best
                    && fold
                {
                    self.folds.applied.push(crate::fold::FoldDecision {
                        screw: j,
                        target,
                        loss_before: before,
                        loss_after: loss,
                        refit_steps: self.config.refit_steps,
                    });
                    if j < self.folds.kept_costs.len() {
                        self.folds.kept_costs.remove(j);
                    }
                    self.model = trial;
                    applied = true;
                    break;
                }
            }
            if !applied {
                return Ok(());
            }
        }
    }

    /// The fold views' loss of `model` after `refit_steps` training steps
    /// from the current step, in a copy of this run (same frames, same
    /// optimiser state); infinite when the copy's training diverges.
    fn refit_loss(
        &self,
        mut model: Model,
        views: &crate::fold::FoldViews<'_>,
        ropts: &ReplicateOptions,
    ) -> Result<f64, TrainError> {
        let mut optimizer = self.optimizer.clone();
        settle_after_prune(&mut model, &mut optimizer, self.config.joint_refine);
        let mut copy = Trainer {
            dataset: self.dataset,
            config: self.config.clone(),
            seed: self.seed,
            schedule: self.schedule.clone(),
            stats: DensifyStats::new(model.gaussians.len()),
            model,
            optimizer,
            step: self.step,
            raster: self.raster,
            frames: self.frames.clone(),
            backend: CpuBackend,
            window: Window::default(),
            folds: Default::default(),
            splits: Vec::new(),
            retyped: Vec::new(),
            audited: Default::default(),
            pruned_invisible: 0,
            step_times: StageTimes::default(),
        };
        for _ in 0..self.config.refit_steps {
            match copy.step_once() {
                Ok(_) => {}
                Err(TrainError::NonFinite { .. }) => return Ok(f64::INFINITY),
                Err(e) => return Err(e),
            }
        }
        views
            .loss(&copy.model, &copy.raster, ropts, self.config.lambda_dssim)
            .map_err(|e| TrainError::Render {
                step: self.step,
                message: e.to_string(),
            })
    }

    /// Confident screws as a short string, e.g. `r0 p9`.
    pub fn confident(&self) -> String {
        (0..self.model.screws.len())
            .filter(|&j| self.model.screws.gamma(j) > self.config.min_confidence)
            .map(|j| {
                let k = match self.model.screws.items[j].kind {
                    JointKind::Revolute => 'r',
                    JointKind::Prismatic => 'p',
                };
                format!("{k}{j}")
            })
            .collect::<Vec<_>>()
            .join(" ")
    }

    /// A log record averaging the steps since the previous one.
    pub fn take_record(&mut self, started: &Instant, steps_per_second: f32) -> LogRecord {
        let n = self.window.steps.max(1) as f64;
        let ns = self.model.screws.len();
        let mut part_gaussians = vec![0usize; ns];
        for i in 0..self.model.gaussians.len() {
            let p = self.model.dominant_part(i);
            if p > 0 {
                part_gaussians[p - 1] += 1;
            }
        }
        let rec = LogRecord {
            step: self.step,
            loss: (self.window.loss / n) as f32,
            l1: (self.window.l1 / n) as f32,
            ssim: (self.window.ssim / n) as f32,
            psnr: (self.window.psnr / n) as f32,
            gaussians: self.model.gaussians.len(),
            confidences: (0..self.model.screws.len())
                .map(|j| self.model.screws.gamma(j))
                .collect(),
            screw_kinds: self.model.screws.items.iter().map(|s| s.kind).collect(),
            angle_ranges: (0..ns).map(|j| self.model.angle_range(j) as f32).collect(),
            axes: (0..ns)
                .map(|j| self.model.screws.screw(j).direction().as_vec3().to_array())
                .collect(),
            part_gaussians,
            seconds: started.elapsed().as_secs_f64(),
            phase: phase(&self.schedule, self.step).to_string(),
            steps_per_second,
        };
        self.window = Window::default();
        rec
    }
}

/// Largest [`hidden_share`] of a screw that the second look at weak
/// screws may fold into the base.
pub const MAX_HIDDEN_SHARE_INTO_BASE: f64 = 0.05;

/// Largest [`hidden_share`] of a part that counts as hidden in some
/// configuration, what the second look is for: once such a part's screw
/// is folded, a few steps of training hide the face it showed. The
/// hidden slides it folded right had shares of 0.05 and less.
pub const HIDDEN_PART_SHARE: f64 = 0.075;

/// Largest relative loss increase of a trained fold in the second look
/// for a part shown in every configuration (above [`HIDDEN_PART_SHARE`]).
/// Training after a fold lets the rest of a model cover for a small part
/// that every configuration shows: on the built-in cabinet-5 three drawers
/// (shares 0.098, 0.13 and 0.37, the doors hiding them from some side
/// views) were folded into one another and into a door at +8 % to +14 %
/// after 300 steps, while the extra screws it folded on the built-in
/// dresser-6 cost -0.8 % and +2 %.
pub const SHOWN_PART_REFIT_TOLERANCE: f64 = 0.05;

/// The largest trained fold cost at which the second look folds a screw
/// whose part has `hidden` as its [`hidden_share`].
fn second_look_tolerance(hidden: f64, tolerance: f64) -> f64 {
    if hidden <= HIDDEN_PART_SHARE {
        tolerance
    } else {
        SHOWN_PART_REFIT_TOLERANCE.min(tolerance)
    }
}

/// The screws the second look tries, most hidden first, as
/// `(hidden share, screw)`: those not fixed whose cheapest fold cost
/// (`costs[screw]`) lies between `tolerance` and [`WEAK_FOLD_COST`]
/// (`coverage[screw][configuration]`). The most hidden first: folding a
/// real part into a screw that only hides a face could be as cheap once
/// trained (each then shows one configuration), but not the other way
/// round first.
fn second_look_suspects(
    costs: &[f64],
    coverage: &[Vec<f64>],
    fixed: &[bool],
    tolerance: f64,
) -> Vec<(f64, usize)> {
    let mut suspects: Vec<(f64, usize)> = (0..fixed.len().min(coverage.len()))
        .filter(|&j| {
            let c = costs.get(j).copied().unwrap_or(f64::INFINITY);
            !fixed[j] && c > tolerance && c < WEAK_FOLD_COST
        })
        .map(|j| (hidden_share(&coverage[j]), j))
        .collect();
    suspects.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    suspects
}

/// What follows the structural changes of the pruning step: with joint
/// refinement, every Gaussian goes to its most probable part alone; the
/// screw state is re-created for the screws left, and the moments of the
/// means, rotations and opacities start again, as the official code does.
fn settle_after_prune(model: &mut Model, optimizer: &mut ModelOptimizer, joint_refine: bool) {
    if joint_refine {
        // Screws and joint values keep moving from here; each one is
        // fitted to its own part's Gaussians only.
        model.harden_parts();
    }
    optimizer.reset_screw_state(model);
    for g in [Group::Means, Group::Quats, Group::Opacity] {
        optimizer.zero_moments(g);
    }
}

/// The first parameter group of `model` holding a NaN or infinity.
pub fn first_non_finite_parameter(model: &Model) -> Option<&'static str> {
    let g = &model.gaussians;
    let bad = |v: &[f32]| {
        v.par_chunks(1 << 14)
            .any(|c| !c.iter().fold(true, |ok, x| ok & x.is_finite()))
    };
    if bad(g.means.as_flattened()) {
        return Some("means");
    }
    if bad(g.quats.as_flattened()) {
        return Some("rotations");
    }
    if bad(g.log_scales.as_flattened()) {
        return Some("scales");
    }
    if bad(&g.opacity_logits) {
        return Some("opacities");
    }
    if bad(&g.sh) {
        return Some("SH coefficients");
    }
    if bad(&g.part_logits) {
        return Some("part logits");
    }
    if model.screws.validate().is_err() {
        return Some("screws");
    }
    if bad(&model.angles.raw) {
        return Some("joint angles");
    }
    None
}

#[cfg(test)]
mod tests {
    use super::{
        HIDDEN_PART_SHARE, MAX_HIDDEN_SHARE_INTO_BASE, SHOWN_PART_REFIT_TOLERANCE, hidden_share,
        second_look_suspects, second_look_tolerance, start_seed,
    };

    #[test]
    fn the_second_look_tries_weak_screws_most_hidden_first() {
        let coverage = vec![
            vec![0.02, 0.01, 0.015],  // shown everywhere, as a small drawer
            vec![0.03, 0.0005, 0.02], // hidden in one configuration
            vec![0.04, 0.0, 0.02],    // hidden, but clearly needed
            vec![0.03, 0.0, 0.01],    // hidden and weak, but fixed
            vec![0.03, 0.0, 0.01],    // hidden, cheap enough for the search
            vec![0.02, 0.001, 0.01],  // all but hidden there
        ];
        let costs = [0.2, 0.3, 0.9, 0.3, 0.1, 0.2];
        let fixed = [false, false, false, true, false, false];
        let s = second_look_suspects(&costs, &coverage, &fixed, 0.15);
        let order: Vec<usize> = s.iter().map(|&(_, j)| j).collect();
        assert_eq!(order, vec![1, 5, 0], "{s:?}");
        assert!(s[1].0 <= HIDDEN_PART_SHARE && s[2].0 > HIDDEN_PART_SHARE);
        // The measured cases the thresholds separate: the hidden slides
        // folded right and the cabinet-5 drawers folded wrongly; the
        // dresser's extra screws and those drawers after training.
        const { assert!(0.05 < HIDDEN_PART_SHARE && HIDDEN_PART_SHARE < 0.098) };
        const { assert!(0.02 < SHOWN_PART_REFIT_TOLERANCE && SHOWN_PART_REFIT_TOLERANCE < 0.08) };
        assert!(second_look_suspects(&[], &[], &[], 0.15).is_empty());
        assert_eq!(second_look_tolerance(s[0].0, 0.15), 0.15);
        assert_eq!(
            second_look_tolerance(s[2].0, 0.15),
            SHOWN_PART_REFIT_TOLERANCE
        );
        assert_eq!(second_look_tolerance(s[2].0, 0.01), 0.01);
    }

    #[test]
    fn a_part_out_of_sight_in_one_configuration_has_a_hidden_share_of_zero() {
        assert_eq!(hidden_share(&[0.0, 5.0, 3.0]), 0.0);
        assert_eq!(hidden_share(&[2.0, 4.0]), 0.5);
        assert_eq!(hidden_share(&[0.0, 0.0]), 0.0);
        // The measured cases the base threshold separates.
        const { assert!(0.004 < MAX_HIDDEN_SHARE_INTO_BASE && MAX_HIDDEN_SHARE_INTO_BASE < 0.21) };
    }

    #[test]
    fn start_zero_keeps_the_seed_and_other_starts_get_their_own() {
        for seed in [0u64, 1, 2, 42, u64::MAX] {
            assert_eq!(start_seed(seed, 0), seed);
            let mut all: Vec<u64> = (0..16).map(|i| start_seed(seed, i)).collect();
            all.sort_unstable();
            all.dedup();
            assert_eq!(all.len(), 16, "seed {seed}");
        }
        // Neighbouring fits do not share starts.
        assert_ne!(start_seed(0, 1), start_seed(1, 0));
        assert_ne!(start_seed(0, 1), start_seed(1, 1));
    }
}
