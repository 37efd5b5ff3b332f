//! Folding redundant screws at the pruning step.
//!
//! The paper's pruning keeps every screw whose confidence and angle range
//! clear a threshold. With a short schedule, parsimony has less time to push
//! confidences down, and extra screws survive: a duplicate of a real joint
//! that holds part of its Gaussians, a screw carrying a few Gaussians
//! through a small motion, and a screw carrying a fragment of another
//! screw's part that is hidden in some configurations (so that where it
//! goes there does not matter to the images). All are visible as screws the
//! images do not need: handing the screw's Gaussians to another screw, or
//! to the base, leaves the image loss almost unchanged. A real joint cannot
//! be folded without a large loss increase, because its part moves visibly
//! between configurations.
//!
//! So each screw is tried against every such target on a fixed set of
//! training views (screened on a third of them, the cheapest measured on
//! all), the cheapest fold is applied when its relative loss
//! increase is below a tolerance, and this repeats until no fold is cheap.
//! Holding a part still (a fold into the base) is judged more strictly
//! when every configuration shows the part
//! ([`SHOWN_INTO_BASE_TOLERANCE`]): the spurious screws folded so carry
//! little or hide in some configuration, while a real part seen in every
//! configuration that moves only a little between them (a door turning
//! 8.5 degrees between the two configurations of a capture) still costs
//! 10 % or more to hold still.

use rayon::prelude::*;
use screwsplat_data::Dataset;
use screwsplat_math::JointKind;
use screwsplat_model::{FoldTarget, Model, ReplicateOptions, replicate};
use screwsplat_render::{
    CpuBackend, Labels, RasterBackend, RasterConfig, RenderError, SsimTarget, ssim_to,
};
use serde::{Deserialize, Serialize};

/// Settings of the fold search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FoldConfig {
    /// Largest relative increase of the image loss a fold may cause.
    pub tolerance: f64,
    /// Screws of one type whose axes are within this angle (degrees) are
    /// duplicates of one another: their folds agree at the median
    /// configuration only.
    pub max_axis_deg: f64,
    /// Weight of D-SSIM in the loss.
    pub lambda_dssim: f32,
    /// Largest relative loss increase of a fold into the base for a part
    /// every configuration shows (its [`hidden_share`] above
    /// [`crate::fit::HIDDEN_PART_SHARE`]); `tolerance` applies to every
    /// other fold.
    pub shown_into_base_tolerance: f64,
}

impl Default for FoldConfig {
    fn default() -> Self {
        Self {
            tolerance: 0.15,
            max_axis_deg: 30.0,
            lambda_dssim: 0.2,
            shown_into_base_tolerance: SHOWN_INTO_BASE_TOLERANCE,
        }
    }
}

/// One fold that was applied.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FoldDecision {
    /// Index of the folded screw at the time of the fold.
    pub screw: usize,
    /// Where its Gaussians went (indices at the time of the fold).
    pub target: FoldTarget,
    /// Loss before the fold.
    pub loss_before: f64,
    /// Loss after the fold.
    pub loss_after: f64,
    /// Training steps given to both models before the two losses were
    /// measured: 0 for the fold search, more for a fold that was only
    /// judged after the Gaussians could adapt to it ([`crate::fit`]).
    #[serde(default)]
    pub refit_steps: u64,
}

/// The measured views with their targets composited over white.
pub struct FoldViews<'a> {
    dataset: &'a Dataset,
    views: Vec<(usize, usize, Vec<f32>)>,
    /// The targets prepared for SSIM, in the same order; a target that
    /// cannot be prepared keeps its error for the measurements that use it.
    ssim_targets: Vec<Result<SsimTarget, RenderError>>,
}

impl<'a> FoldViews<'a> {
    /// Up to `per_config` views of every configuration, spread evenly.
    pub fn new(dataset: &'a Dataset, per_config: usize) -> Self {
        let mut views = Vec::new();
        for (ci, c) in dataset.configurations.iter().enumerate() {
            let n = c.frames.len();
            let take = per_config.min(n).max(1);
            for t in 0..take {
                let fi = t * n / take;
                if fi < n {
                    views.push((ci, fi, c.frames[fi].rgb_over_white()));
                }
            }
        }
        let ssim_targets = views
            .iter()
            .map(|(ci, fi, target)| {
                let img = &dataset.configurations[*ci].frames[*fi].image;
                SsimTarget::new(target, img.width() as usize, img.height() as usize)
            })
            .collect();
        Self {
            dataset,
            views,
            ssim_targets,
        }
    }

    /// Number of views.
    pub fn len(&self) -> usize {
        self.views.len()
    }

    /// Whether there are no views.
    pub fn is_empty(&self) -> bool {
        self.views.is_empty()
    }

    /// Mean `(1 - lambda) L1 + lambda (1 - SSIM)` of `model` over the views.
    pub fn loss(
        &self,
        model: &Model,
        raster: &RasterConfig,
        ropts: &ReplicateOptions,
        lambda: f32,
    ) -> Result<f64, RenderError> {
        self.loss_of(model, None, 1, f64::INFINITY, raster, ropts, lambda)
    }

    /// The same loss over every `stride`-th view of each configuration, of
    /// configuration `only` alone when given. Once the views measured so
    /// far put the mean above `bound`, the rest are skipped and that partial
    /// mean, above `bound`, is returned: no view's term is negative (bar
    /// [`SSIM_ROUNDING`]), so the whole loss would be above `bound` too,
    /// and a caller that keeps only what is below `bound` decides as it
    /// would with the whole loss.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn loss_of(
        &self,
        model: &Model,
        only: Option<usize>,
        stride: usize,
        bound: f64,
        raster: &RasterConfig,
        ropts: &ReplicateOptions,
        lambda: f32,
    ) -> Result<f64, RenderError> {
        let mut picked = Vec::new();
        let (mut seen, mut last) = (0usize, usize::MAX);
        for (at, (ci, _, _)) in self.views.iter().enumerate() {
            if only.is_some_and(|c| c != *ci) {
                continue;
            }
            if *ci != last {
                (seen, last) = (0, *ci);
            }
            seen += 1;
            if (seen - 1).is_multiple_of(stride.max(1)) {
                picked.push(at);
            }
        }
        let n = picked.len().max(1) as f64;
        let mut sum = 0.0;
        // Views are rendered a batch at a time, one per worker, but their
        // terms are summed and checked against `bound` in view order, so
        // the result is the sequential one to the bit; at most a batch's
        // worth of views past the stopping point is rendered for nothing.
        let batch = rayon::current_num_threads().max(1);
        let mut i = 0;
        while i < picked.len() {
            // Views come grouped by configuration: one replication serves
            // all the views of a configuration.
            let ci = self.views[picked[i]].0;
            let end = picked[i..]
                .iter()
                .position(|&at| self.views[at].0 != ci)
                .map_or(picked.len(), |p| i + p);
            let (gs, _, _) = replicate(&model.gaussians, &model.screws, &model.angles, ci, ropts);
            for chunk in picked[i..end].chunks(batch) {
                let terms: Vec<Result<f64, RenderError>> = chunk
                    .par_iter()
                    .map(|&at| self.term(at, &gs, raster, lambda))
                    .collect();
                for term in terms {
                    sum += term?;
                    if sum / n - lambda as f64 * SSIM_ROUNDING > bound {
                        return Ok(sum / n);
                    }
                }
            }
            i = end;
        }
        Ok(sum / n)
    }

    /// View `at`'s term of the loss, `(1 - lambda) L1 + lambda (1 - SSIM)`,
    /// for the replicated Gaussians `gs` of its configuration.
    fn term(
        &self,
        at: usize,
        gs: &screwsplat_render::Gaussians,
        raster: &RasterConfig,
        lambda: f32,
    ) -> Result<f64, RenderError> {
        let (ci, fi, target) = &self.views[at];
        let cam = self.dataset.configurations[*ci].frames[*fi].camera;
        let out = CpuBackend.forward(gs, &cam, raster)?;
        let rgb = &out.images.rgb;
        let l1 = rgb
            .iter()
            .zip(target)
            .map(|(a, b)| (a - b).abs() as f64)
            .sum::<f64>()
            / target.len().max(1) as f64;
        let prepared = self.ssim_targets[at].as_ref().map_err(Clone::clone)?;
        let s = ssim_to(rgb, prepared)? as f64;
        Ok((1.0 - lambda as f64) * l1 + lambda as f64 * (1.0 - s))
    }
}

impl FoldViews<'_> {
    /// How much each screw's part shows in each configuration: the mean
    /// share of the image its blending weights cover over every
    /// [`COARSE_VIEW_STRIDE`]-th fold view, `[screw][configuration]`.
    pub(crate) fn part_coverage(
        &self,
        model: &Model,
        raster: &RasterConfig,
        ropts: &ReplicateOptions,
    ) -> Result<Vec<Vec<f64>>, RenderError> {
        let ns = model.screws.len();
        let mut out = vec![vec![0.0; model.n_configs()]; ns];
        let mut counted = vec![0.0f64; model.n_configs()];
        let mut replicated: Option<(usize, screwsplat_render::Gaussians)> = None;
        let (mut seen, mut last) = (0usize, usize::MAX);
        for (ci, fi, _) in &self.views {
            if *ci != last {
                (seen, last) = (0, *ci);
            }
            seen += 1;
            if !(seen - 1).is_multiple_of(COARSE_VIEW_STRIDE) {
                continue;
            }
            if replicated.as_ref().is_none_or(|(c, _)| c != ci) {
                let (mut gs, map, _) =
                    replicate(&model.gaussians, &model.screws, &model.angles, *ci, ropts);
                gs.labels = Some(Labels {
                    ids: map.part,
                    count: ns + 1,
                });
                replicated = Some((*ci, gs));
            }
            let gs = &replicated.as_ref().expect("replicated above").1;
            let cam = self.dataset.configurations[*ci].frames[*fi].camera;
            let img = CpuBackend.forward(gs, &cam, raster)?.images;
            let n = img.width as usize * img.height as usize;
            counted[*ci] += n as f64;
            if let Some(w) = img.label_weights {
                for (j, o) in out.iter_mut().enumerate() {
                    o[*ci] += w[(j + 1) * n..(j + 2) * n]
                        .iter()
                        .map(|&v| v as f64)
                        .sum::<f64>();
                }
            }
        }
        for o in &mut out {
            for (v, &c) in o.iter_mut().zip(&counted) {
                *v /= c.max(1.0);
            }
        }
        Ok(out)
    }
}

/// How far rounding may carry a mean SSIM above 1, the most by which a
/// view's term `lambda (1 - SSIM)` can fall below 0.
const SSIM_ROUNDING: f64 = 1e-4;
/// Every third fold view of a configuration is enough to place a part.
pub(crate) const COARSE_VIEW_STRIDE: usize = 3;
/// How many folds of one screw are measured on every fold view: all are
/// screened on every [`COARSE_VIEW_STRIDE`]-th view first, because
/// measuring every fold on every view is where the time went with many
/// screws left.
const SHORTLIST: usize = 2;
/// Values are searched after a fold only while at most this many screws
/// are left, which bounds the search's cost.
const REVALUE_MAX_SCREWS: usize = 6;
/// Once values are searched, a fold into the base or into a duplicate
/// (which never searches values) that raises the loss by less than this
/// (relative) is applied before any value search. Screws that carry
/// nothing visible or duplicate another cost about nothing (-0.4 % to
/// +1.2 % on the built-in fridge-wide, whose seven screws past the paper's
/// pruning fold into one), while searching values for every other fold of
/// every screw took 98.7 s of one pass with six screws left there, and the
/// search repeats after every fold. Other folds wait for the search: one
/// into a screw that moves differently can lower the loss and still be
/// the wrong one (a door folded into the far hinge that showed it open).
const EAGER_FOLD_COST: f64 = 0.02;

/// Default [`FoldConfig::shown_into_base_tolerance`]. A part every
/// configuration shows that costs more than this to hold still moves
/// visibly: the Blender cabinet's door, turning 8.5 degrees between the two
/// configurations it was shown in, cost 10 % to 13 % to fold into the base.
pub const SHOWN_INTO_BASE_TOLERANCE: f64 = 0.05;

/// How hidden a part is: its smallest coverage over the configurations as
/// a share of its largest (0 for a part out of sight in some
/// configuration, as a screw that only hides a face carries it).
pub(crate) fn hidden_share(coverage: &[f64]) -> f64 {
    let most = coverage.iter().cloned().fold(0.0, f64::max);
    if most <= 0.0 {
        return 0.0;
    }
    coverage.iter().cloned().fold(f64::INFINITY, f64::min) / most
}
/// Grid points over a full turn when a revolute value is searched (15
/// degree steps; the joint refinement after pruning does the rest).
const REVALUE_TURN_STEPS: usize = 24;
/// Times the search narrows down around the best grid value, each time
/// trying a third of the previous step on either side (15 degrees down to
/// 0.6).
const REVALUE_REFINEMENTS: usize = 3;
/// Half-span and step of the grid of a prismatic value, scene units.
const REVALUE_SLIDE: (f64, f64) = (0.3, 0.025);

/// The values tried for a screw of `kind` at `value`, itself excluded.
fn value_grid(kind: JointKind, value: f64) -> Vec<f64> {
    match kind {
        JointKind::Revolute => (1..REVALUE_TURN_STEPS)
            .map(|i| {
                let d = std::f64::consts::TAU * i as f64 / REVALUE_TURN_STEPS as f64;
                value
                    + if d > std::f64::consts::PI {
                        d - std::f64::consts::TAU
                    } else {
                        d
                    }
            })
            .collect(),
        JointKind::Prismatic => {
            let (span, step) = REVALUE_SLIDE;
            let n = (span / step).round() as i64;
            (-n..=n)
                .filter(|&i| i != 0)
                .map(|i| value + i as f64 * step)
                .collect()
        }
    }
}

/// The configurations where screw `j`'s value differs from its value at
/// `agree` by at least a step of the value grid.
fn moved_configs(model: &Model, j: usize, agree: usize) -> Vec<usize> {
    let per_unit = match model.screws.items[j].kind {
        JointKind::Revolute => REVALUE_TURN_STEPS as f64 / std::f64::consts::TAU,
        JointKind::Prismatic => 1.0 / REVALUE_SLIDE.1,
    };
    let v = model.angles.angle(agree, j);
    (0..model.n_configs())
        .filter(|&k| k != agree && (model.angles.angle(k, j) - v).abs() * per_unit >= 1.0)
        .collect()
}

/// After screw `j` was folded into screw `t` (index `t` after the fold;
/// not a duplicate of `j`) agreeing at `agree`, `t`'s value is searched on
/// a grid in every
/// configuration where `j` moved away from its value at `agree`: there `j`
/// may have shown what `t` put in the wrong place (a door that `t` swung
/// into the cabinet in one configuration, where `j` showed it open), and
/// with `j` gone only a new value of `t` can show it. A value moves when it
/// lowers that configuration's loss.
#[allow(clippy::too_many_arguments)]
fn revalue_after_fold(
    trial: &mut Model,
    before: &Model,
    j: usize,
    t: usize,
    agree: usize,
    views: &FoldViews<'_>,
    raster: &RasterConfig,
    ropts: &ReplicateOptions,
    lambda: f32,
) -> Result<(), RenderError> {
    for k in moved_configs(before, j, agree) {
        search_value(trial, k, t, views, raster, ropts, lambda)?;
    }
    Ok(())
}

/// Moves screw `t`'s value in configuration `k` to the best of a grid
/// around it (a full turn in 15-degree steps, or +-0.3 in 0.025 steps),
/// narrowed down around the best, judged by configuration `k`'s loss on a
/// third of the views. Returns that loss.
pub(crate) fn search_value(
    trial: &mut Model,
    k: usize,
    t: usize,
    views: &FoldViews<'_>,
    raster: &RasterConfig,
    ropts: &ReplicateOptions,
    lambda: f32,
) -> Result<f64, RenderError> {
    let kind = trial.screws.items[t].kind;
    let only = Some(k);
    let stride = COARSE_VIEW_STRIDE;
    let current = trial.angles.angle(k, t);
    let mut best = (
        views.loss_of(trial, only, stride, f64::INFINITY, raster, ropts, lambda)?,
        current,
    );
    let try_value = |trial: &mut Model, v: f64, best: &mut (f64, f64)| {
        trial.angles.set_angle(k, t, v);
        let loss = views.loss_of(trial, only, stride, best.0, raster, ropts, lambda)?;
        if loss < best.0 {
            *best = (loss, v);
        }
        Ok::<_, RenderError>(())
    };
    for v in value_grid(kind, current) {
        try_value(trial, v, &mut best)?;
    }
    // Then narrow down around the best grid value, a third of the step at
    // a time.
    let mut step = match kind {
        JointKind::Revolute => std::f64::consts::TAU / REVALUE_TURN_STEPS as f64,
        JointKind::Prismatic => REVALUE_SLIDE.1,
    };
    for _ in 0..REVALUE_REFINEMENTS {
        step /= 3.0;
        let centre = best.1;
        for v in [centre - step, centre + step] {
            try_value(trial, v, &mut best)?;
        }
    }
    trial.angles.set_angle(k, t, best.1);
    Ok(best.0)
}

/// The configuration holding screw `j`'s median angle.
fn median_config(model: &Model, j: usize) -> usize {
    let k = model.n_configs();
    let mut order: Vec<usize> = (0..k).collect();
    order.sort_by(|&a, &b| {
        model
            .angles
            .angle(a, j)
            .total_cmp(&model.angles.angle(b, j))
            .then(a.cmp(&b))
    });
    order[(k - 1) / 2]
}

/// Revolute screws whose axis lines pass within this distance (scene
/// units) of each other can be duplicates.
const DUPLICATE_LINE_DISTANCE: f64 = 0.05;

/// Whether screws `j` and `t` are duplicates: of one type, with axes within
/// `max_axis_deg` of each other and, for revolute screws, axis lines
/// within [`DUPLICATE_LINE_DISTANCE`]. Folding one into the other needs no
/// search for new values.
fn is_duplicate(model: &Model, j: usize, t: usize, max_axis_deg: f64) -> bool {
    let (a, b) = (model.screws.screw(j), model.screws.screw(t));
    let (da, db) = (a.direction(), b.direction());
    if model.screws.items[j].kind != model.screws.items[t].kind
        || da.dot(db).abs() < max_axis_deg.to_radians().cos()
    {
        return false;
    }
    match a.kind {
        JointKind::Prismatic => true,
        JointKind::Revolute => {
            let (pa, pb) = (
                a.point_nearest(glam::DVec3::ZERO),
                b.point_nearest(glam::DVec3::ZERO),
            );
            let n = da.cross(db);
            let d = pb - pa;
            let dist = if n.length() < 1e-9 {
                (d - da * d.dot(da)).length()
            } else {
                d.dot(n).abs() / n.length()
            };
            dist <= DUPLICATE_LINE_DISTANCE
        }
    }
}

/// The configuration where screw `j`'s value lies farthest from its value
/// in `from`.
fn farthest_config(model: &Model, j: usize, from: usize) -> usize {
    let v0 = model.angles.angle(from, j);
    (0..model.n_configs())
        .max_by(|&a, &b| {
            let (da, db) = (
                (model.angles.angle(a, j) - v0).abs(),
                (model.angles.angle(b, j) - v0).abs(),
            );
            da.total_cmp(&db).then(b.cmp(&a))
        })
        .unwrap_or(from)
}

/// Every fold worth trying for screw `j`: into the base at its median
/// configuration; into a parallel screw of the same type (a duplicate);
/// and into any other screw, agreeing either at the median configuration
/// or at the one farthest from it. The last kind catches a fragment of a
/// part that another screw moves, which got a screw of its own because it
/// is hidden in some configurations (the screen of a lid seen from one
/// side, with two configurations), whatever the two screws' types.
fn candidates(model: &Model, j: usize, max_axis_deg: f64) -> Vec<FoldTarget> {
    let config = median_config(model, j);
    let far = farthest_config(model, j, config);
    let mut out = vec![FoldTarget::Base { config }];
    for t in 0..model.screws.len() {
        if t == j {
            continue;
        }
        let duplicate = is_duplicate(model, j, t, max_axis_deg);
        out.push(FoldTarget::Screw { screw: t, config });
        if !duplicate && far != config {
            out.push(FoldTarget::Screw {
                screw: t,
                config: far,
            });
        }
    }
    out
}

/// Which folds [`shortlist`] tries, and whether it searches values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Revalue {
    /// Every fold, as it is.
    Never,
    /// Every fold; one into a screw that is not a duplicate searches that
    /// screw's values where the folded screw moved ([`revalue_after_fold`]).
    Searched,
    /// Only the folds that never search values: into the base and into
    /// duplicates.
    PlainOnly,
}

/// Screw `j`'s cheapest folds, at most [`SHORTLIST`] of them, each with
/// its loss on every [`COARSE_VIEW_STRIDE`]-th view and the folded model,
/// tried and searched as `revalue` says; with `into_screws_only`, folds
/// into the base are left out.
#[allow(clippy::too_many_arguments)]
pub(crate) fn shortlist(
    model: &Model,
    j: usize,
    revalue: Revalue,
    into_screws_only: bool,
    views: &FoldViews<'_>,
    raster: &RasterConfig,
    ropts: &ReplicateOptions,
    cfg: &FoldConfig,
) -> Result<Vec<(f64, FoldTarget, Model)>, RenderError> {
    let lambda = cfg.lambda_dssim;
    let mut shortlist: Vec<(f64, FoldTarget, Model)> = Vec::new();
    for target in candidates(model, j, cfg.max_axis_deg) {
        if into_screws_only && matches!(target, FoldTarget::Base { .. }) {
            continue;
        }
        let plain = match target {
            FoldTarget::Base { .. } => true,
            FoldTarget::Screw { screw, .. } => is_duplicate(model, j, screw, cfg.max_axis_deg),
        };
        if revalue == Revalue::PlainOnly && !plain {
            continue;
        }
        let mut trial = model.clone();
        if !trial.fold_screw(j, target) {
            continue;
        }
        if let FoldTarget::Screw { screw, config } = target
            && revalue == Revalue::Searched
            && !plain
        {
            let t = if screw > j { screw - 1 } else { screw };
            revalue_after_fold(
                &mut trial, model, j, t, config, views, raster, ropts, lambda,
            )?;
        }
        // Only a fold that can enter the shortlist needs its whole loss.
        let bound = if shortlist.len() < SHORTLIST {
            f64::INFINITY
        } else {
            shortlist[SHORTLIST - 1].0
        };
        let coarse = views.loss_of(
            &trial,
            None,
            COARSE_VIEW_STRIDE,
            bound,
            raster,
            ropts,
            lambda,
        )?;
        let at = shortlist.partition_point(|(l, _, _)| *l <= coarse);
        if at < SHORTLIST {
            shortlist.insert(at, (coarse, target, trial));
            shortlist.truncate(SHORTLIST);
        }
    }
    Ok(shortlist)
}

/// Whether folds may search values: with many screws left the cheap folds
/// (duplicates, static screws) go first, and values are searched once few
/// remain.
pub(crate) fn revalue_for(model: &Model) -> Revalue {
    if model.screws.len() <= REVALUE_MAX_SCREWS {
        Revalue::Searched
    } else {
        Revalue::Never
    }
}

/// What [`fold_redundant`] did and measured.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FoldSearch {
    /// Folds applied, in order.
    pub applied: Vec<FoldDecision>,
    /// For every screw left (in its final order), the relative loss
    /// increase of its cheapest fold: how clearly the images need it.
    pub kept_costs: Vec<f64>,
    /// Wall-clock seconds the search took.
    #[serde(default)]
    pub seconds: f64,
    /// Wall-clock seconds the second look at weak screws took
    /// (`refit_steps`), after the search.
    #[serde(default)]
    pub refit_seconds: f64,
    /// Passes over every screw's folds that searched values, where most of
    /// the search's time goes.
    #[serde(default)]
    pub searched_passes: u64,
    /// Every weak screw the second look trained folds for, in order.
    #[serde(default)]
    pub second_look: Vec<SecondLook>,
}

/// One weak screw that the second look measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SecondLook {
    /// Index of the screw at the time.
    pub screw: usize,
    /// Its part's smallest coverage over the configurations as a share of
    /// its largest.
    pub hidden_share: f64,
    /// Mean share of the image its part covers, over the configurations.
    pub part_share: f64,
    /// Relative loss increase of its cheapest trained fold over the
    /// trained unfolded model; `None` when no fold was possible or every
    /// trained fold diverged.
    pub cost: Option<f64>,
    /// Whether that fold was applied.
    pub folded: bool,
}

/// The cheapest fold over all screws that its screw's tolerance allows
/// (its loss on every view, the screw, the target and the folded model)
/// and each screw's cheapest relative cost, with values searched or not.
type Cheapest = (Option<(f64, usize, FoldTarget, Model)>, Vec<f64>);

#[allow(clippy::too_many_arguments)]
fn cheapest_folds(
    model: &Model,
    revalue: Revalue,
    before: f64,
    shown: &[bool],
    views: &FoldViews<'_>,
    raster: &RasterConfig,
    ropts: &ReplicateOptions,
    cfg: &FoldConfig,
) -> Result<Cheapest, RenderError> {
    let mut best: Option<(f64, usize, FoldTarget, Model)> = None;
    let mut costs = vec![f64::INFINITY; model.screws.len()];
    for (j, cost) in costs.iter_mut().enumerate() {
        if model.screws.items[j].fixed_confidence {
            continue;
        }
        let shown = shown.get(j).copied().unwrap_or(false);
        let shortlist = shortlist(model, j, revalue, false, views, raster, ropts, cfg)?;
        // A fold dearer than this screw's cheapest so far changes
        // neither its cost nor the best fold, unless that cheapest one was
        // a fold into the base its tolerance does not allow.
        let mut cheapest = f64::INFINITY;
        for (_, target, trial) in shortlist {
            let loss = views.loss_of(&trial, None, 1, cheapest, raster, ropts, cfg.lambda_dssim)?;
            *cost = cost.min(loss / before.max(1e-12) - 1.0);
            let into_base = matches!(target, FoldTarget::Base { .. });
            let allowed = if shown && into_base {
                loss <= before * (1.0 + cfg.shown_into_base_tolerance.min(cfg.tolerance))
            } else {
                true
            };
            if !(shown && into_base) || allowed {
                cheapest = cheapest.min(loss);
            }
            if allowed && best.as_ref().is_none_or(|b| loss < b.0) {
                best = Some((loss, j, target, trial));
            }
        }
    }
    Ok((best, costs))
}

/// Folds screws the images do not need, cheapest first, until every fold
/// would raise the loss on `views` by more than `cfg.tolerance` (relative).
/// Screws with a fixed confidence (ScrewSpawn) are never folded.
pub fn fold_redundant(
    model: &mut Model,
    views: &FoldViews<'_>,
    raster: &RasterConfig,
    ropts: &ReplicateOptions,
    cfg: &FoldConfig,
) -> Result<FoldSearch, RenderError> {
    let started = std::time::Instant::now();
    let mut out = FoldSearch::default();
    if views.is_empty() {
        return Ok(out);
    }
    let lambda = cfg.lambda_dssim;
    loop {
        let before = views.loss(model, raster, ropts, lambda)?;
        let shown: Vec<bool> = views
            .part_coverage(model, raster, ropts)?
            .iter()
            .map(|c| hidden_share(c) > crate::fit::HIDDEN_PART_SHARE)
            .collect();
        let revalue = revalue_for(model);
        let mut plain = None;
        if revalue == Revalue::Searched {
            let (b, c) = cheapest_folds(
                model,
                Revalue::PlainOnly,
                before,
                &shown,
                views,
                raster,
                ropts,
                cfg,
            )?;
            if b.as_ref()
                .is_some_and(|b| b.0 <= before * (1.0 + EAGER_FOLD_COST))
            {
                plain = Some((b, c));
            }
        }
        let (best, costs) = match plain {
            Some(found) => found,
            None => {
                out.searched_passes += u64::from(revalue == Revalue::Searched);
                cheapest_folds(model, revalue, before, &shown, views, raster, ropts, cfg)?
            }
        };
        match best {
            Some((loss, j, target, trial)) if loss <= before * (1.0 + cfg.tolerance) => {
                out.applied.push(FoldDecision {
                    screw: j,
                    target,
                    loss_before: before,
                    loss_after: loss,
                    refit_steps: 0,
                });
                *model = trial;
            }
            _ => {
                out.kept_costs = costs;
                out.seconds = started.elapsed().as_secs_f64();
                return Ok(out);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;
    use screwsplat_math::Screw;
    use screwsplat_model::{JointAngles, ScrewPrimitive, Screws};

    #[test]
    fn candidates_include_every_other_screw_and_agree_where_it_matters() {
        let mut m = Model::init(10, 0.2, 0, 0, 3, 1, 0);
        m.screws = Screws {
            items: vec![
                ScrewPrimitive::new(Screw::revolute(DVec3::Y, DVec3::ZERO), 0.9),
                ScrewPrimitive::new(Screw::prismatic(DVec3::X), 0.9),
                ScrewPrimitive::new(Screw::prismatic(DVec3::new(1.0, 0.1, 0.0)), 0.9),
            ],
        };
        m.angles = JointAngles::for_screws(3, &m.screws);
        for (k, v) in [0.0, 0.05, 0.2].into_iter().enumerate() {
            m.angles.set_angle(k, 1, v);
        }
        let c = candidates(&m, 1, 30.0);
        // Median configuration 1, farthest from it configuration 2.
        assert_eq!(c[0], FoldTarget::Base { config: 1 });
        // The parallel prismatic screw is a duplicate: median only.
        assert!(c.contains(&FoldTarget::Screw {
            screw: 2,
            config: 1
        }));
        assert!(!c.contains(&FoldTarget::Screw {
            screw: 2,
            config: 2
        }));
        // The revolute screw is tried at both.
        assert!(c.contains(&FoldTarget::Screw {
            screw: 0,
            config: 1
        }));
        assert!(c.contains(&FoldTarget::Screw {
            screw: 0,
            config: 2
        }));
        assert_eq!(c.len(), 4);
    }
}
