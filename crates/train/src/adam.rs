//! Adam over every parameter of a [`Model`], with the semantics of
//! `torch.optim.Adam` and the learning rates of the official ScrewSplat code
//! (itself 3DGS's, [`crate::schedule`]).
//!
//! # Semantics
//! - Per element, with `t` the number of steps the group's state has seen
//!   (no weight decay, no AMSGrad):
//!   `m <- m + (1 - b1) (g - m)`, `v <- b2 v + (1 - b2) g^2`,
//!   `p <- p - lr / (1 - b1^t) * m / (sqrt(v) / sqrt(1 - b2^t) + eps)`,
//!   with `b1 = 0.9`, `b2 = 0.999`, `eps = 1e-15` (3DGS). Scalars are
//!   formed in f64 and applied in the parameter's precision, as torch does.
//! - Every row of a stepped group is updated, including rows whose gradient
//!   is zero (their moments decay and still move them), as torch does with
//!   dense gradients.
//! - Groups and step counts follow the official code: one optimiser for the
//!   Gaussian tensors (shared step count), one for the screws, one for the
//!   confidences, and one per configuration for the joint angles, of which
//!   only the configurations rendered in a step are stepped. A frozen group
//!   is not stepped at all (its state and step count stay), like an
//!   optimiser whose `step()` is no longer called.
//! - The screws are optimised as the official code does: Adam on the raw
//!   direction and point ([`screwsplat_model::ScrewPrimitive`]), never
//!   re-normalised. The one departure: a step that would leave a direction
//!   shorter than [`MIN_DIR_NORM`] is not applied to that direction (its
//!   moments still advance), since a zero direction defines no axis.
//! - Structural edits keep the step count and give new rows zero moments,
//!   as 3DGS's `cat_tensors_to_optimizer`, `_prune_optimizer` and
//!   `replace_tensor_to_optimizer` do.
//!
//! The update is element-wise, so the parallel passes are bit-identical
//! whatever the thread count.
//!
//! [`Moments::step`] is the same update on a plain f64 vector, for
//! parameters held outside a [`Model`] (the joint estimation's raw angles).

use crate::grads::{CHUNK, Grads};
use crate::schedule::{Frozen, LearningRates};
use rayon::prelude::*;
use screwsplat_model::Model;
use serde::{Deserialize, Serialize};

/// Adam's first-moment decay (torch's default, used by 3DGS).
pub const BETA1: f64 = 0.9;
/// Adam's second-moment decay (torch's default, used by 3DGS).
pub const BETA2: f64 = 0.999;
/// Adam's denominator epsilon, as 3DGS sets it.
pub const EPS: f64 = 1e-15;

/// Shortest raw screw direction a step may leave (see the module docs).
pub const MIN_DIR_NORM: f64 = 1e-6;

/// A parameter group, for [`ModelOptimizer::zero_moments`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Group {
    /// Gaussian centres.
    Means,
    /// Gaussian rotations.
    Quats,
    /// Gaussian log-scales.
    LogScales,
    /// Gaussian opacity logits.
    Opacity,
    /// All SH coefficients (DC and rest).
    Sh,
    /// Part logits.
    PartLogits,
    /// Screw parameters (direction and point).
    Screws,
    /// Confidence logits.
    Gamma,
    /// Joint angles of every configuration.
    Angles,
}

/// Adam moments of one group, flat, in the parameter's layout. On its own
/// (f64) it is a plain Adam over a parameter vector ([`Self::step`]).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Moments<T> {
    /// First moments.
    pub(crate) m: Vec<T>,
    /// Second moments.
    pub(crate) v: Vec<T>,
}

impl<T: Copy + Default + Send + Sync> Moments<T> {
    /// Zero moments for `len` parameters (no step taken).
    pub fn zeros(len: usize) -> Self {
        Self {
            m: vec![T::default(); len],
            v: vec![T::default(); len],
        }
    }

    /// Both moments, mutably.
    fn both(&mut self) -> (&mut [T], &mut [T]) {
        (&mut self.m, &mut self.v)
    }

    fn clear(&mut self) {
        self.m.fill(T::default());
        self.v.fill(T::default());
    }

    /// Rebuilds the rows (`stride` values each): `Some(i)` takes old row
    /// `i`, `None` is a new zeroed row.
    fn gather(&mut self, rows: &[Option<u32>], stride: usize) {
        let pick = |old: &[T]| {
            let mut out = Vec::with_capacity(rows.len() * stride);
            for r in rows {
                match r {
                    Some(i) => {
                        let i = *i as usize;
                        out.extend_from_slice(&old[i * stride..(i + 1) * stride]);
                    }
                    None => out.extend(std::iter::repeat_n(T::default(), stride)),
                }
            }
            out
        };
        self.m = pick(&self.m);
        self.v = pick(&self.v);
    }
}

/// How many steps each optimiser's state has seen (torch's `state["step"]`).
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct StepCounts {
    /// Gaussian tensors (means, rotations, scales, opacity, SH).
    pub gaussians: u64,
    /// Part logits (equal to `gaussians` unless they were frozen).
    pub part_logits: u64,
    /// Screw parameters.
    pub screws: u64,
    /// Confidence logits.
    pub gamma: u64,
    /// Joint angles, per configuration.
    pub angles: Vec<u64>,
}

/// `1 - b1^t` and `sqrt(1 - b2^t)`.
fn bias_corrections(t: u64) -> (f64, f64) {
    let t = t.min(i32::MAX as u64) as i32;
    (1.0 - BETA1.powi(t), (1.0 - BETA2.powi(t)).sqrt())
}

/// The precisions parameters are stored in: f32 (Gaussians, confidences,
/// joint angles) and f64 (screws).
trait Real:
    Copy
    + std::ops::Add<Output = Self>
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self>
    + std::ops::Div<Output = Self>
    + std::ops::AddAssign
    + std::ops::SubAssign
{
    fn from_f64(x: f64) -> Self;
    fn sqrt(self) -> Self;
    /// Zero for a subnormal value, the value otherwise.
    fn flush(self) -> Self;
}

impl Real for f32 {
    fn from_f64(x: f64) -> Self {
        x as f32
    }
    fn sqrt(self) -> Self {
        f32::sqrt(self)
    }
    fn flush(self) -> Self {
        // On the bits, so that no float operation sees the subnormal and
        // the loop stays vectorised.
        let bits = self.to_bits();
        let normal = ((bits & 0x7fff_ffff) >= f32::MIN_POSITIVE.to_bits()) as u32;
        f32::from_bits(bits & normal.wrapping_neg())
    }
}

impl Real for f64 {
    fn from_f64(x: f64) -> Self {
        x
    }
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    fn flush(self) -> Self {
        let bits = self.to_bits();
        let normal = ((bits & (u64::MAX >> 1)) >= f64::MIN_POSITIVE.to_bits()) as u64;
        f64::from_bits(bits & normal.wrapping_neg())
    }
}

/// Adam's constants for one step, in the parameter's precision.
#[derive(Clone, Copy)]
struct Consts<T> {
    one_minus_b1: T,
    b2: T,
    one_minus_b2: T,
    bc2_sqrt: T,
    eps: T,
}

impl<T: Real> Consts<T> {
    /// The constants of step `t`, and `1 - b1^t` to form step sizes with.
    fn at(t: u64) -> (Self, f64) {
        let (bc1, bc2_sqrt) = bias_corrections(t);
        let k = Self {
            one_minus_b1: T::from_f64(1.0 - BETA1),
            b2: T::from_f64(BETA2),
            one_minus_b2: T::from_f64(1.0 - BETA2),
            bc2_sqrt: T::from_f64(bc2_sqrt),
            eps: T::from_f64(EPS),
        };
        (k, bc1)
    }
}

/// The element-wise update on contiguous slices with one step size
/// (`lr / (1 - b1^t)`), in torch's order of operations:
/// `exp_avg.lerp_(g, 1 - b1)`, `exp_avg_sq.mul_(b2).addcmul_(g, g, 1 - b2)`,
/// `p.addcdiv_(exp_avg, exp_avg_sq.sqrt() / sqrt(1 - b2^t) + eps, -step)`.
#[inline(always)]
fn kernel<T: Real>(p: &mut [T], g: &[T], m: &mut [T], v: &mut [T], k: Consts<T>, step: T) {
    for (((p, &g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
        // A first moment that decays into the subnormal range (that of a
        // Gaussian no view has reached for some 800 steps) is flushed to
        // zero: arithmetic on subnormals is many times slower on common
        // CPUs, and at that size it moves neither its parameter nor, once a
        // gradient arrives, the next moment.
        *m = (*m + k.one_minus_b1 * (g - *m)).flush();
        *v = *v * k.b2 + k.one_minus_b2 * g * g;
        *p -= step * (*m / (v.sqrt() / k.bc2_sqrt + k.eps));
    }
}

/// One Adam step over rows of `lrs.len()` values: column `c` uses learning
/// rate `lrs[c]`. `t` is the step count after incrementing.
fn adam_f32(p: &mut [f32], g: &[f32], mo: (&mut [f32], &mut [f32]), lrs: &[f32], t: u64) {
    let (m, v) = mo;
    assert!(
        p.len() == g.len() && p.len() == m.len() && p.len() == v.len(),
        "parameter, gradient and moment lengths differ"
    );
    // Runs of equal rates within a row, `(start, end, rate)`: one run (a
    // flat pass) for every group but the SH (DC, then the rest).
    let stride = lrs.len();
    assert_eq!(p.len() % stride, 0, "row stride");
    let mut runs: Vec<(usize, usize, f32)> = Vec::new();
    for (c, &lr) in lrs.iter().enumerate() {
        match runs.last_mut() {
            Some(r) if r.2 == lr => r.1 = c + 1,
            _ => runs.push((c, c + 1, lr)),
        }
    }
    let (k, bc1) = Consts::<f32>::at(t);
    let runs: Vec<(usize, usize, f32)> = runs
        .into_iter()
        .map(|(a, b, lr)| (a, b, (lr as f64 / bc1) as f32))
        .collect();
    let chunk = CHUNK.div_ceil(stride) * stride;
    p.par_chunks_mut(chunk)
        .zip(g.par_chunks(chunk))
        .zip(m.par_chunks_mut(chunk))
        .zip(v.par_chunks_mut(chunk))
        .for_each(|(((p, g), m), v)| {
            if let [(_, _, step)] = runs[..] {
                kernel(p, g, m, v, k, step);
                return;
            }
            for (((p, g), m), v) in p
                .chunks_exact_mut(stride)
                .zip(g.chunks_exact(stride))
                .zip(m.chunks_exact_mut(stride))
                .zip(v.chunks_exact_mut(stride))
            {
                for &(a, b, step) in &runs {
                    kernel(&mut p[a..b], &g[a..b], &mut m[a..b], &mut v[a..b], k, step);
                }
            }
        });
}

impl Moments<f64> {
    /// One Adam step of `params` along `grads` with learning rate `lr`, in
    /// f64 (see the module docs); `t` counts the steps these moments have
    /// taken, this one included (so it starts at 1).
    ///
    /// # Panics
    /// When `params`, `grads` and the moments differ in length.
    pub fn step(&mut self, params: &mut [f64], grads: &[f64], lr: f64, t: u64) {
        assert!(
            params.len() == grads.len()
                && params.len() == self.m.len()
                && params.len() == self.v.len(),
            "parameter, gradient and moment lengths differ"
        );
        let (k, bc1) = Consts::<f64>::at(t);
        kernel(params, grads, &mut self.m, &mut self.v, k, lr / bc1);
    }
}

/// A shape disagreement between an optimiser and its model.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("optimiser state for {group} has {got} values, the model needs {expected}")]
pub struct ShapeMismatch {
    /// The group that disagrees.
    pub group: &'static str,
    /// Values the model needs.
    pub expected: usize,
    /// Values held.
    pub got: usize,
}

/// Adam state for every parameter of a [`Model`], in the model's SoA
/// layout. Keep it in step with the model: structural edits of the
/// Gaussians go through [`Self::gather_gaussians`] (or
/// [`Self::select_rows`] / [`Self::append_rows_zeroed`]), changes of the
/// screws through [`Self::reset_screw_state`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelOptimizer {
    /// Learning rates; may be changed between steps.
    pub lr: LearningRates,
    pub(crate) means: Moments<f32>,
    pub(crate) quats: Moments<f32>,
    pub(crate) log_scales: Moments<f32>,
    pub(crate) opacity: Moments<f32>,
    pub(crate) sh: Moments<f32>,
    pub(crate) part_logits: Moments<f32>,
    pub(crate) screw_dir: Moments<f64>,
    pub(crate) screw_point: Moments<f64>,
    pub(crate) gamma: Moments<f32>,
    pub(crate) angles: Moments<f32>,
    pub(crate) sh_stride: usize,
    pub(crate) n_parts: usize,
    pub(crate) steps: StepCounts,
}

impl ModelOptimizer {
    /// Zero moments for every parameter of `model`, no step taken.
    pub fn new(model: &Model, lr: LearningRates) -> Self {
        let g = &model.gaussians;
        let n = g.len();
        let ns = model.screws.len();
        let k = model.n_configs();
        Self {
            lr,
            means: Moments::zeros(n * 3),
            quats: Moments::zeros(n * 4),
            log_scales: Moments::zeros(n * 3),
            opacity: Moments::zeros(n),
            sh: Moments::zeros(n * g.sh_coeffs * 3),
            part_logits: Moments::zeros(n * g.n_parts),
            screw_dir: Moments::zeros(ns * 3),
            screw_point: Moments::zeros(ns * 3),
            gamma: Moments::zeros(ns),
            angles: Moments::zeros(k * ns),
            sh_stride: g.sh_coeffs * 3,
            n_parts: g.n_parts,
            steps: StepCounts {
                angles: vec![0; k],
                ..StepCounts::default()
            },
        }
    }

    /// The learning rates.
    pub fn learning_rates(&self) -> &LearningRates {
        &self.lr
    }

    /// Number of Gaussian rows held.
    pub fn len(&self) -> usize {
        self.opacity.m.len()
    }

    /// Whether no Gaussian rows are held.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Steps taken per optimiser.
    pub fn steps(&self) -> &StepCounts {
        &self.steps
    }

    /// Checks that every moment array is shaped like `model`.
    pub fn check_shapes(&self, model: &Model) -> Result<(), ShapeMismatch> {
        let g = &model.gaussians;
        let n = g.len();
        let ns = model.screws.len();
        let k = model.n_configs();
        let expect = [
            ("means", n * 3, &self.means.m, &self.means.v),
            ("quats", n * 4, &self.quats.m, &self.quats.v),
            ("log_scales", n * 3, &self.log_scales.m, &self.log_scales.v),
            ("opacity", n, &self.opacity.m, &self.opacity.v),
            ("sh", g.sh.len(), &self.sh.m, &self.sh.v),
            (
                "part_logits",
                g.part_logits.len(),
                &self.part_logits.m,
                &self.part_logits.v,
            ),
            ("gamma", ns, &self.gamma.m, &self.gamma.v),
            ("angles", k * ns, &self.angles.m, &self.angles.v),
        ];
        for (group, expected, m, v) in expect {
            for got in [m.len(), v.len()] {
                if got != expected {
                    return Err(ShapeMismatch {
                        group,
                        expected,
                        got,
                    });
                }
            }
        }
        for (group, mo) in [
            ("screw_dir", &self.screw_dir),
            ("screw_point", &self.screw_point),
        ] {
            for got in [mo.m.len(), mo.v.len()] {
                if got != ns * 3 {
                    return Err(ShapeMismatch {
                        group,
                        expected: ns * 3,
                        got,
                    });
                }
            }
        }
        if self.steps.angles.len() != k {
            return Err(ShapeMismatch {
                group: "angle step counts",
                expected: k,
                got: self.steps.angles.len(),
            });
        }
        Ok(())
    }

    /// One Adam step on every group not `frozen`, with the position
    /// learning rate of training step `step` ([`LearningRates::means_lr`]);
    /// joint angles only for the configurations `grads` marks. Confidences
    /// of fixed-confidence screws are never updated. Screw parameters stay
    /// raw (no re-normalisation); a direction update that would leave
    /// `|dir| < MIN_DIR_NORM` is dropped.
    ///
    /// # Panics
    /// When `grads` or the optimiser state is not shaped like `model`.
    pub fn step(&mut self, model: &mut Model, grads: &Grads, step: u64, frozen: &Frozen) {
        self.step_scaled(model, grads, step, frozen, 1.0);
    }

    /// [`Self::step`] with the screw and joint-angle learning rates times
    /// `motion_factor` (the decaying rates of the joint refinement).
    ///
    /// # Panics
    /// As [`Self::step`].
    pub fn step_scaled(
        &mut self,
        model: &mut Model,
        grads: &Grads,
        step: u64,
        frozen: &Frozen,
        motion_factor: f32,
    ) {
        if let Err(e) = self.check_shapes(model) {
            panic!("optimiser out of sync with the model: {e}");
        }
        grads.assert_shape(model);
        let lr = self.lr;
        let g = &mut model.gaussians;

        self.steps.gaussians += 1;
        let t = self.steps.gaussians;
        adam_f32(
            g.means.as_flattened_mut(),
            grads.means.as_flattened(),
            self.means.both(),
            &[lr.means_lr(step)],
            t,
        );
        adam_f32(
            g.quats.as_flattened_mut(),
            grads.quats.as_flattened(),
            self.quats.both(),
            &[lr.rotation],
            t,
        );
        adam_f32(
            g.log_scales.as_flattened_mut(),
            grads.log_scales.as_flattened(),
            self.log_scales.both(),
            &[lr.scale],
            t,
        );
        adam_f32(
            &mut g.opacity_logits,
            &grads.opacity_logits,
            self.opacity.both(),
            &[lr.opacity],
            t,
        );
        // Row layout [coefficient][channel]: the first three values are DC.
        let sh_lrs: Vec<f32> = (0..self.sh_stride)
            .map(|c| if c < 3 { lr.sh_dc } else { lr.sh_rest })
            .collect();
        adam_f32(&mut g.sh, &grads.sh, self.sh.both(), &sh_lrs, t);
        if !frozen.part_logits {
            self.steps.part_logits += 1;
            adam_f32(
                &mut g.part_logits,
                &grads.part_logits,
                self.part_logits.both(),
                &[lr.part_logits],
                self.steps.part_logits,
            );
        }

        let items = &mut model.screws.items;
        if !frozen.screws && !items.is_empty() {
            self.steps.screws += 1;
            let t = self.steps.screws;
            let mut dir: Vec<f64> = items.iter().flat_map(|s| s.dir).collect();
            let mut point: Vec<f64> = items.iter().flat_map(|s| s.point).collect();
            let screw_lr = (lr.screw * motion_factor) as f64;
            self.screw_dir
                .step(&mut dir, grads.screw_dir.as_flattened(), screw_lr, t);
            self.screw_point
                .step(&mut point, grads.screw_point.as_flattened(), screw_lr, t);
            for (j, s) in items.iter_mut().enumerate() {
                let d = &dir[j * 3..j * 3 + 3];
                if d.iter().map(|x| x * x).sum::<f64>().sqrt() >= MIN_DIR_NORM {
                    s.dir.copy_from_slice(d);
                }
                s.point.copy_from_slice(&point[j * 3..j * 3 + 3]);
            }
        }
        if !frozen.gamma && !items.is_empty() {
            self.steps.gamma += 1;
            let t = self.steps.gamma;
            for (j, s) in items.iter_mut().enumerate() {
                if s.fixed_confidence {
                    continue;
                }
                let mo = (&mut self.gamma.m[j..j + 1], &mut self.gamma.v[j..j + 1]);
                let p = std::slice::from_mut(&mut s.gamma_logit);
                adam_f32(p, &grads.gamma_logits[j..j + 1], mo, &[lr.gamma], t);
            }
        }
        let ns = items.len();
        if !frozen.angles && ns > 0 {
            for (k, _) in grads.configs.iter().enumerate().filter(|(_, c)| **c) {
                self.steps.angles[k] += 1;
                let r = k * ns..(k + 1) * ns;
                let mo = (&mut self.angles.m[r.clone()], &mut self.angles.v[r.clone()]);
                adam_f32(
                    &mut model.angles.raw[r.clone()],
                    &grads.angles_raw[r],
                    mo,
                    &[lr.angles * motion_factor],
                    self.steps.angles[k],
                );
            }
        }
    }

    /// Rebuilds the per-Gaussian state for a new set of Gaussians: row `r`
    /// of the result takes old row `rows[r]` when `Some`, zero moments when
    /// `None` (a Gaussian created by densification). Step counts stay.
    pub fn gather_gaussians(&mut self, rows: &[Option<u32>]) {
        let n = self.len();
        assert!(
            rows.iter().flatten().all(|&i| (i as usize) < n),
            "row index out of range"
        );
        self.means.gather(rows, 3);
        self.quats.gather(rows, 4);
        self.log_scales.gather(rows, 3);
        self.opacity.gather(rows, 1);
        self.sh.gather(rows, self.sh_stride);
        self.part_logits.gather(rows, self.n_parts);
    }

    /// Keeps the Gaussian rows where `keep` is true, in order.
    pub fn select_rows(&mut self, keep: &[bool]) {
        assert_eq!(keep.len(), self.len(), "one flag per Gaussian");
        let rows: Vec<Option<u32>> = (0..keep.len() as u32)
            .filter(|&i| keep[i as usize])
            .map(Some)
            .collect();
        self.gather_gaussians(&rows);
    }

    /// Appends `n` Gaussian rows with zero moments.
    pub fn append_rows_zeroed(&mut self, n: usize) {
        let rows: Vec<Option<u32>> = (0..self.len() as u32)
            .map(Some)
            .chain(std::iter::repeat_n(None, n))
            .collect();
        self.gather_gaussians(&rows);
    }

    /// Zeroes the moments of one group, keeping its step count (3DGS's
    /// `replace_tensor_to_optimizer`, used by the opacity reset and the
    /// official re-initialisation).
    pub fn zero_moments(&mut self, group: Group) {
        match group {
            Group::Means => self.means.clear(),
            Group::Quats => self.quats.clear(),
            Group::LogScales => self.log_scales.clear(),
            Group::Opacity => self.opacity.clear(),
            Group::Sh => self.sh.clear(),
            Group::PartLogits => self.part_logits.clear(),
            Group::Screws => {
                self.screw_dir.clear();
                self.screw_point.clear();
            }
            Group::Gamma => self.gamma.clear(),
            Group::Angles => self.angles.clear(),
        }
    }

    /// After the number of screws changed (screw pruning): re-creates the
    /// screw, confidence, joint-angle and part-logit moments zeroed and
    /// shaped like `model`, keeping the step counts, as the official code's
    /// `replace_tensor_to_*optimizer` calls do. The Gaussian rows must
    /// already match (drop removed Gaussians with [`Self::select_rows`]
    /// first); the official code also zeroes the means, rotation and
    /// opacity moments at that point ([`Self::zero_moments`]).
    pub fn reset_screw_state(&mut self, model: &Model) {
        let g = &model.gaussians;
        assert_eq!(g.len(), self.len(), "Gaussian rows out of sync");
        let ns = model.screws.len();
        let k = model.n_configs();
        self.n_parts = g.n_parts;
        self.part_logits = Moments::zeros(g.part_logits.len());
        self.screw_dir = Moments::zeros(ns * 3);
        self.screw_point = Moments::zeros(ns * 3);
        self.gamma = Moments::zeros(ns);
        self.angles = Moments::zeros(k * ns);
        self.steps.angles.resize(k, 0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_subnormals_are_flushed() {
        for x in [1.0f32, -2.5e-3, f32::MIN_POSITIVE, -f32::MIN_POSITIVE, 3e38] {
            assert_eq!(x.flush().to_bits(), x.to_bits());
        }
        for x in [f32::MIN_POSITIVE / 2.0, -1e-40f32, f32::from_bits(1), 0.0] {
            assert_eq!(x.flush(), 0.0, "{x:e}");
        }
        for x in [1.0f64, -f64::MIN_POSITIVE] {
            assert_eq!(x.flush().to_bits(), x.to_bits());
        }
        assert_eq!((f64::MIN_POSITIVE / 4.0).flush(), 0.0);
    }

    #[test]
    fn a_decayed_first_moment_reaches_zero_not_a_subnormal() {
        let (mut p, mut m, mut v) = ([0.5f32], [1e-4f32], [1e-8f32]);
        for t in 1..=1000 {
            let (k, bc1) = Consts::<f32>::at(t);
            kernel(&mut p, &[0.0], &mut m, &mut v, k, (1e-3 / bc1) as f32);
            assert!(m[0] == 0.0 || m[0].abs() >= f32::MIN_POSITIVE, "{:e}", m[0]);
        }
        assert_eq!(m[0], 0.0);
    }
    use crate::grads::fixtures::{grads, model};
    use screwsplat_math::Screw;
    use screwsplat_model::ScrewPrimitive;

    #[test]
    fn two_steps_match_torch_by_hand() {
        // p = 1, lr = 0.01, g = 0.5 then -0.2.
        // Step 1: m = 0.05, v = 2.5e-4; m^ = 0.5, v^ = 0.25:
        //   p = 1 - 0.01 * 0.5 / (0.5 + 1e-15) = 0.99.
        // Step 2: m = 0.05 + 0.1 (-0.2 - 0.05) = 0.025,
        //   v = 0.999 * 2.5e-4 + 0.001 * 0.04 = 2.8975e-4,
        //   p = 0.99 - (0.01 / 0.19) * 0.025 / (sqrt(2.8975e-4) / sqrt(0.001999) + 1e-15)
        //     = 0.99 - 0.0526315789 * 0.025 / 0.3807197 = 0.9865439...
        let mut p = [1.0f32];
        let mut mo = Moments::zeros(1);
        adam_f32(&mut p, &[0.5], mo.both(), &[0.01], 1);
        assert!((p[0] - 0.99).abs() < 1e-7, "{}", p[0]);
        assert!((mo.m[0] - 0.05).abs() < 1e-9 && (mo.v[0] - 2.5e-4).abs() < 1e-10);
        adam_f32(&mut p, &[-0.2], mo.both(), &[0.01], 2);
        assert!((mo.m[0] - 0.025).abs() < 1e-9, "{}", mo.m[0]);
        assert!((mo.v[0] - 2.8975e-4).abs() < 1e-10, "{}", mo.v[0]);
        let expected = 0.99 - (0.01 / 0.19) * 0.025 / ((2.8975e-4f64).sqrt() / 0.001999f64.sqrt());
        assert!((expected - 0.986_543_9).abs() < 1e-6, "{expected}");
        assert!(
            (p[0] as f64 - expected).abs() < 1e-6,
            "{} vs {expected}",
            p[0]
        );

        // The same through the model optimiser, on an opacity logit.
        let mut m = model(1, 1);
        let mut opt = ModelOptimizer::new(
            &m,
            LearningRates {
                opacity: 0.01,
                ..LearningRates::default()
            },
        );
        m.gaussians.opacity_logits[0] = 1.0;
        let mut g = Grads::zeros(&m);
        g.opacity_logits[0] = 0.5;
        opt.step(&mut m, &g, 1, &Frozen::default());
        g.opacity_logits[0] = -0.2;
        opt.step(&mut m, &g, 2, &Frozen::default());
        assert!((m.gaussians.opacity_logits[0] as f64 - expected).abs() < 1e-6);
        // eps = 1e-15: a zero-gradient row with zero moments stays put.
        assert_eq!(m.gaussians.means[0], [0.0; 3]);
    }

    #[test]
    fn f64_matches_f32_formula() {
        let mut p = [1.0f64];
        let mut mo = Moments::zeros(1);
        mo.step(&mut p, &[0.5], 0.01, 1);
        mo.step(&mut p, &[-0.2], 0.01, 2);
        let expected = 0.99 - (0.01 / 0.19) * 0.025 / ((2.8975e-4f64).sqrt() / 0.001999f64.sqrt());
        assert!((p[0] - expected).abs() < 1e-12);
    }

    #[test]
    fn frozen_groups_do_not_change() {
        let mut m = model(5, 3);
        let mut opt = ModelOptimizer::new(&m, LearningRates::default());
        let frozen = Frozen {
            screws: true,
            angles: true,
            gamma: true,
            part_logits: true,
        };
        let before = m.clone();
        let g = grads(&m, 1);
        opt.step(&mut m, &g, 1, &frozen);
        assert_eq!(m.screws, before.screws);
        assert_eq!(m.angles, before.angles);
        assert_eq!(m.gaussians.part_logits, before.gaussians.part_logits);
        assert_ne!(m.gaussians.means, before.gaussians.means);
        assert_ne!(m.gaussians.sh, before.gaussians.sh);
        let s = opt.steps();
        assert_eq!(
            (s.gaussians, s.part_logits, s.screws, s.gamma),
            (1, 0, 0, 0)
        );
        assert_eq!(s.angles, vec![0, 0, 0]);
        // Unfrozen: everything moves.
        opt.step(&mut m, &g, 2, &Frozen::default());
        assert_ne!(m.screws, before.screws);
        assert_ne!(m.gaussians.part_logits, before.gaussians.part_logits);
        assert_eq!(opt.steps().part_logits, 1);
    }

    #[test]
    fn only_rendered_configurations_step_their_angles() {
        let mut m = model(3, 3);
        let mut opt = ModelOptimizer::new(&m, LearningRates::default());
        let g = grads(&m, 0);
        opt.step(&mut m, &g, 1, &Frozen::default());
        let after0 = m.angles.raw.clone();
        assert!(after0[0] != 0.0 && after0[1] != 0.0);
        assert!(after0[2..].iter().all(|&x| x == 0.0));
        // Config 0 has momentum but is not stepped while config 2 renders.
        let g = grads(&m, 2);
        opt.step(&mut m, &g, 2, &Frozen::default());
        assert_eq!(m.angles.raw[..2], after0[..2]);
        assert_eq!(m.angles.raw[2..4], [0.0, 0.0]);
        assert!(m.angles.raw[4] != 0.0);
        assert_eq!(opt.steps().angles, vec![1, 0, 1]);
    }

    #[test]
    fn zero_gradient_rows_keep_moving_with_their_moments() {
        let mut m = model(2, 1);
        let mut opt = ModelOptimizer::new(&m, LearningRates::default());
        let g = grads(&m, 0);
        opt.step(&mut m, &g, 1, &Frozen::default());
        let q = m.gaussians.log_scales.clone();
        let zero = Grads::zeros(&m);
        opt.step(&mut m, &zero, 2, &Frozen::default());
        assert_ne!(m.gaussians.log_scales, q);
    }

    #[test]
    fn fixed_confidence_is_never_updated_and_screws_stay_raw() {
        let mut m = model(4, 2);
        m.screws.items[1] = ScrewPrimitive::fixed(Screw::prismatic(glam::DVec3::Y));
        let mut opt = ModelOptimizer::new(&m, LearningRates::default());
        let g0 = m.screws.items[0].gamma_logit;
        for step in 1..=20 {
            let mut g = grads(&m, step % 2);
            g.gamma_logits.fill(0.0);
            g.add_gamma(&[0.3, 0.3]);
            g.screw_dir.iter_mut().for_each(|w| *w = [5.0, -3.0, 1.0]);
            g.screw_point[0] = [-2.0, 4.0, 1.0];
            // What `backward` gives a prismatic screw's point.
            g.screw_point[1] = [0.0; 3];
            opt.step(&mut m, &g, step as u64, &Frozen::default());
            assert_eq!(m.screws.items[1].gamma_logit, 0.0);
            assert_eq!(m.screws.gamma(1), 1.0);
            // The evaluated screws are unit whatever the raw values.
            let r = m.screws.screw(0);
            assert!((r.w.length() - 1.0).abs() < 1e-12);
            assert!(r.w.dot(r.v).abs() < 1e-12);
            let p = m.screws.screw(1);
            assert!((p.v.length() - 1.0).abs() < 1e-12 && p.w == glam::DVec3::ZERO);
            assert_eq!(m.screws.items[1].point, [0.0; 3]);
        }
        // Plain Adam on the raw values: 20 steps of about lr each.
        let d = glam::DVec3::from_array(m.screws.items[0].dir);
        let expected = glam::DVec3::new(-0.06, 0.06, 0.94);
        assert!(d.abs_diff_eq(expected, 1e-6), "{d}");
        assert!((d.length() - 1.0).abs() > 1e-3, "not re-normalised");
        assert!(m.screws.items[0].gamma_logit < g0);
        assert_eq!(opt.gamma.m[1], 0.0);
    }

    #[test]
    fn a_step_never_leaves_a_zero_direction() {
        let mut m = model(2, 1);
        let lr = LearningRates::default();
        // Adam's first step moves each element by about lr, so this one
        // would land on zero.
        m.screws.items[1].dir = [lr.screw as f64, 0.0, 0.0];
        let mut opt = ModelOptimizer::new(&m, lr);
        let mut g = Grads::zeros(&m);
        g.screw_dir[1] = [1.0, 0.0, 0.0];
        g.screw_dir[0] = [0.0, 1.0, 0.0];
        opt.step(&mut m, &g, 1, &Frozen::default());
        assert_eq!(m.screws.items[1].dir, [lr.screw as f64, 0.0, 0.0]);
        // The other screw stepped as usual, and so did the moments.
        let d0 = m.screws.items[0].dir;
        assert!((d0[1] + lr.screw as f64).abs() < 1e-9, "{d0:?}");
        assert!(opt.screw_dir.m[3] > 0.0);
        m.screws.validate().unwrap();
    }

    #[test]
    fn rows_follow_structural_edits() {
        let mut m = model(4, 1);
        let mut opt = ModelOptimizer::new(&m, LearningRates::default());
        let g = grads(&m, 0);
        opt.step(&mut m, &g, 1, &Frozen::default());
        let old = opt.clone();
        opt.gather_gaussians(&[Some(2), None, Some(0)]);
        assert_eq!(opt.len(), 3);
        assert_eq!(opt.sh.m[..12], old.sh.m[24..36]);
        assert!(opt.sh.v[12..24].iter().all(|&x| x == 0.0));
        assert_eq!(opt.part_logits.v[6..9], old.part_logits.v[0..3]);
        assert_eq!(opt.means.m[..3], old.means.m[6..9]);
        assert_eq!(opt.steps(), old.steps());
        opt.append_rows_zeroed(2);
        opt.select_rows(&[true, false, true, true, false]);
        assert_eq!(opt.len(), 3);
        assert_eq!(opt.quats.m[4..8], old.quats.m[0..4]);
        assert!(opt.quats.m[8..].iter().all(|&x| x == 0.0));

        // Fewer screws: screw-side state re-created, Gaussian rows kept.
        let mut m = model(4, 2);
        let mut opt = ModelOptimizer::new(&m, LearningRates::default());
        let g = grads(&m, 0);
        opt.step(&mut m, &g, 1, &Frozen::default());
        let sh = opt.sh.clone();
        m.prune_screws(0.1, 10.0, -1.0); // drops the revolute screw only
        opt.select_rows(&[true; 4]);
        assert!(opt.check_shapes(&m).is_err());
        opt.reset_screw_state(&m);
        opt.check_shapes(&m).unwrap();
        assert_eq!(opt.sh, sh);
        assert!(opt.part_logits.m.iter().all(|&x| x == 0.0));
        let g = grads(&m, 1);
        opt.step(&mut m, &g, 2, &Frozen::default());
    }
}
