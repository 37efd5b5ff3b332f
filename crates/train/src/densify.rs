//! 3DGS adaptive density control over the part-aware Gaussians: gradient
//! statistics, clone / split / prune, and the opacity reset, keeping the
//! optimiser rows in step with the model.
//!
//! # Statistics with replicas
//! A render draws every part-aware Gaussian as several replicas
//! ([`screwsplat_model::replicate`]); the per-replica screen-space gradient
//! norms and radii are mapped back to their source through
//! [`ReplicaMap::source`]. Two reductions are offered:
//! - [`DensifyStats::accumulate_weighted`], the official ScrewSplat code: the
//!   gradient is the **sum** of the replica norms; the radius is
//!   `floor(sum_r m_{i,p_r} radius_r)` (part-probability weighted, truncated
//!   to an integer as the official code's cast back to the radii's integer
//!   type does); the Gaussian counts as visible when that radius is `> 0`.
//!   Use this to reproduce the official schedule: its threshold 0.0006 was
//!   tuned against these sums.
//! - [`DensifyStats::accumulate`]: visible when any replica has a radius, the
//!   gradient is the **max** over the visible replicas and the radius their
//!   max. Per rendered primitive this is the closest analogue of 3DGS's
//!   "this Gaussian is under-reconstructed somewhere", and it does not grow
//!   with the number of screws.
//!
//! # Units of the gradient threshold
//! [`screwsplat_render::Gradients::grad2d_norm`] already is 3DGS's quantity:
//! the pixel-space gradient of the projected centre scaled by `(W/2, H/2)`
//! (the NDC viewspace gradient), which is also what the official code
//! computes from gsplat's pixel gradients. The threshold 0.0006 is therefore
//! used unchanged.
//!
//! # Order and determinism
//! [`densify_and_prune`] reproduces 3DGS's tensor order: surviving
//! originals, then clones, then split children (all first children, then all
//! second children), each in index order. Split offsets are drawn from the
//! caller's generator in that order, so a seeded generator gives identical
//! results.

use crate::adam::{Group, ModelOptimizer};
use rand::Rng;
use screwsplat_model::{Model, PartGaussians, ReplicaMap};
use serde::{Deserialize, Serialize};

/// Per part-aware Gaussian: accumulated screen-space gradient norm, number
/// of renders it was visible in, and its largest screen radius (pixels).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct DensifyStats {
    grad_accum: Vec<f32>,
    denom: Vec<u32>,
    max_radii: Vec<f32>,
}

impl DensifyStats {
    /// Zero statistics for `n` Gaussians.
    pub fn new(n: usize) -> Self {
        Self {
            grad_accum: vec![0.0; n],
            denom: vec![0; n],
            max_radii: vec![0.0; n],
        }
    }

    /// Number of Gaussians tracked.
    pub fn len(&self) -> usize {
        self.denom.len()
    }

    /// Whether no Gaussian is tracked.
    pub fn is_empty(&self) -> bool {
        self.denom.is_empty()
    }

    /// Statistics from their arrays (as saved), or `None` when their lengths
    /// differ.
    pub fn from_parts(grad_accum: Vec<f32>, denom: Vec<u32>, max_radii: Vec<f32>) -> Option<Self> {
        (grad_accum.len() == denom.len() && denom.len() == max_radii.len()).then_some(Self {
            grad_accum,
            denom,
            max_radii,
        })
    }

    /// Clears the statistics and resizes them to `n` Gaussians.
    pub fn reset(&mut self, n: usize) {
        *self = Self::new(n);
    }

    /// Keeps the Gaussians where `keep` is true (when Gaussians are removed
    /// outside densification, e.g. by screw pruning).
    pub fn select_rows(&mut self, keep: &[bool]) {
        assert_eq!(keep.len(), self.len(), "one flag per Gaussian");
        let pick = |v: &mut Vec<_>| {
            let mut k = keep.iter();
            v.retain(|_| *k.next().expect("lengths checked"));
        };
        pick(&mut self.grad_accum);
        let mut k = keep.iter();
        self.denom.retain(|_| *k.next().expect("lengths checked"));
        pick(&mut self.max_radii);
    }

    /// Accumulated gradient norms.
    pub fn grad_accum(&self) -> &[f32] {
        &self.grad_accum
    }

    /// Renders in which each Gaussian was visible.
    pub fn denom(&self) -> &[u32] {
        &self.denom
    }

    /// Largest screen radius (pixels) since the last reset.
    pub fn max_radii(&self) -> &[f32] {
        &self.max_radii
    }

    /// Mean gradient norm per visible render, 0 where never visible (3DGS's
    /// `grads[grads.isnan()] = 0`).
    pub fn mean_grads(&self) -> Vec<f32> {
        self.grad_accum
            .iter()
            .zip(&self.denom)
            .map(|(&a, &d)| {
                let g = a / d as f32;
                if g.is_nan() { 0.0 } else { g }
            })
            .collect()
    }

    fn check_inputs(&self, map: &ReplicaMap, grad2d_norm: &[f32], radii: &[u32]) {
        let r = map.source.len();
        assert!(
            grad2d_norm.len() == r && radii.len() == r,
            "{} replicas but {} gradient norms and {} radii",
            r,
            grad2d_norm.len(),
            radii.len()
        );
        assert!(
            map.source.iter().all(|&s| (s as usize) < self.len()),
            "replica source out of range"
        );
    }

    /// Adds one render, reducing replicas by their maximum (see the module
    /// docs): a Gaussian with any replica of radius `> 0` gets the largest
    /// norm among those replicas added and its visible count incremented;
    /// its max radius becomes `max(max_radius, largest replica radius)`.
    pub fn accumulate(&mut self, map: &ReplicaMap, grad2d_norm: &[f32], radii: &[u32]) {
        self.check_inputs(map, grad2d_norm, radii);
        // Per source: largest visible norm and radius in this render (-1: unseen).
        let n = self.len();
        let mut grad = vec![-1.0f32; n];
        let mut radius = vec![0u32; n];
        for ((&s, &g), &r) in map.source.iter().zip(grad2d_norm).zip(radii) {
            if r == 0 {
                continue;
            }
            let s = s as usize;
            grad[s] = grad[s].max(g);
            radius[s] = radius[s].max(r);
        }
        for i in 0..n {
            if grad[i] >= 0.0 {
                self.grad_accum[i] += grad[i];
                self.denom[i] += 1;
                self.max_radii[i] = self.max_radii[i].max(radius[i] as f32);
            }
        }
    }

    /// Adds one render the way the official ScrewSplat code does (see the
    /// module docs): per source Gaussian the radius
    /// `floor(sum_r m_{i,p_r} radius_r)` with `m` the part probabilities of
    /// `gaussians`; where it is `> 0`, the sum of all its replicas' norms is
    /// added, the visible count incremented and the max radius updated.
    pub fn accumulate_weighted(
        &mut self,
        map: &ReplicaMap,
        gaussians: &PartGaussians,
        grad2d_norm: &[f32],
        radii: &[u32],
    ) {
        self.check_inputs(map, grad2d_norm, radii);
        assert_eq!(gaussians.len(), self.len(), "statistics out of sync");
        assert_eq!(map.part.len(), map.source.len(), "replica parts");
        let n = self.len();
        let np = gaussians.n_parts;
        let mut grad = vec![0.0f32; n];
        let mut radius = vec![0.0f32; n];
        let mut probs = vec![0.0f32; np];
        let mut current = u32::MAX;
        for (((&s, &p), &g), &r) in map.source.iter().zip(&map.part).zip(grad2d_norm).zip(radii) {
            // Replicas of one source are contiguous: one softmax per source.
            if s != current {
                softmax(gaussians.logits(s as usize), &mut probs);
                current = s;
            }
            let s = s as usize;
            grad[s] += g;
            radius[s] += probs[p as usize] * r as f32;
        }
        for i in 0..n {
            let r = radius[i].trunc();
            if r > 0.0 {
                self.grad_accum[i] += grad[i];
                self.denom[i] += 1;
                self.max_radii[i] = self.max_radii[i].max(r);
            }
        }
    }
}

fn softmax(logits: &[f32], out: &mut [f32]) {
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let mut sum = 0.0;
    for (o, &l) in out.iter_mut().zip(logits) {
        *o = (l - max).exp();
        sum += *o;
    }
    out.iter_mut().for_each(|o| *o /= sum);
}

/// Settings of [`densify_and_prune`] (official values by default).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DensifyConfig {
    /// Mean screen-space gradient norm (3DGS's NDC units, see the module
    /// docs) at or above which a Gaussian is cloned or split.
    pub grad_threshold: f32,
    /// Gaussians whose largest scale is at most `percent_dense *
    /// scene_extent` are cloned, larger ones split.
    pub percent_dense: f32,
    /// Scene extent (3DGS's `cameras_extent`).
    pub scene_extent: f32,
    /// Gaussians with `sigmoid(opacity_logit)` below this are pruned.
    pub min_opacity: f32,
    /// With `prune_big`, Gaussians whose max screen radius exceeds this
    /// (pixels) are pruned; `None` skips that test.
    pub max_screen_size: Option<f32>,
    /// With `prune_big`, Gaussians whose largest scale exceeds this fraction
    /// of the extent are pruned (3DGS's `big_points_ws`).
    pub max_world_size_frac: f32,
    /// 3DGS (and the official code) reset the max radii while appending the
    /// new Gaussians, before the screen-size test, so that test never
    /// fires; `true` keeps that behaviour. `false` tests the radii gathered
    /// since the last densification (clones inherit theirs, split children
    /// start at 0).
    pub reset_radii_before_prune: bool,
}

impl Default for DensifyConfig {
    fn default() -> Self {
        Self {
            grad_threshold: 0.0006,
            percent_dense: 0.01,
            scene_extent: 2.0,
            min_opacity: 0.005,
            max_screen_size: Some(20.0),
            max_world_size_frac: 0.1,
            reset_radii_before_prune: true,
        }
    }
}

/// What [`densify_and_prune`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct DensifyReport {
    /// Gaussians cloned (one copy each).
    pub cloned: usize,
    /// Gaussians split (each replaced by two).
    pub split: usize,
    /// Gaussians removed by the prune tests (clones and children included).
    pub pruned: usize,
}

/// Where a Gaussian of the densified set comes from.
#[derive(Debug, Clone, Copy)]
enum Source {
    /// An original kept as it is.
    Original(u32),
    /// A copy of an original.
    Clone(u32),
    /// Index into the split children.
    Child(u32),
}

struct Child {
    source: u32,
    mean: [f32; 3],
    log_scale: [f32; 3],
}

/// A standard normal sample (Box-Muller, one value per two uniforms).
fn standard_normal<R: Rng + ?Sized>(rng: &mut R) -> f32 {
    let u1 = 1.0 - rng.random::<f64>(); // in (0, 1]
    let u2 = rng.random::<f64>();
    ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()) as f32
}

/// Row-major rotation of a `(w, x, y, z)` quaternion after normalising it
/// (3DGS's `build_rotation`); the identity for a zero quaternion.
fn rotation(q: [f32; 4]) -> [[f32; 3]; 3] {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let [w, x, y, z] = if n > 0.0 {
        q.map(|c| c / n)
    } else {
        [1.0, 0.0, 0.0, 0.0]
    };
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

fn max_scale(log_scale: &[f32; 3]) -> f32 {
    log_scale.map(f32::exp).into_iter().fold(f32::MIN, f32::max)
}

/// 3DGS's `densify_and_prune` on the part-aware Gaussians.
///
/// With `g` the mean gradient ([`DensifyStats::mean_grads`]) and
/// `limit = percent_dense * scene_extent`:
/// 1. Gaussians with `g >= grad_threshold` and largest scale `<= limit`
///    are cloned (every parameter copied, part logits and SH included).
/// 2. Those with `g >= grad_threshold` and largest scale `> limit` are
///    split: two children at `mean + R(q) x`, `x ~ N(0, diag(scale^2))`,
///    with scales divided by 1.6 (`0.8 * 2`) and everything else copied;
///    the originals are removed.
/// 3. Gaussians with `sigmoid(opacity_logit) < min_opacity` are pruned, and
///    with `prune_big` also those whose screen radius exceeds
///    `max_screen_size` (see [`DensifyConfig::reset_radii_before_prune`])
///    or whose largest scale exceeds `max_world_size_frac * scene_extent`.
///
/// New Gaussians get zero optimiser moments. The statistics describe the
/// old Gaussians: reset them afterwards (`DensifyStats::new` with the new
/// count, as 3DGS zeroes its accumulators here).
///
/// # Panics
/// When `stats` or `opt` do not have one row per Gaussian.
pub fn densify_and_prune<R: Rng + ?Sized>(
    model: &mut Model,
    opt: &mut ModelOptimizer,
    stats: &DensifyStats,
    cfg: &DensifyConfig,
    prune_big: bool,
    rng: &mut R,
) -> DensifyReport {
    let g = &model.gaussians;
    let n = g.len();
    assert_eq!(stats.len(), n, "densification statistics out of sync");
    assert_eq!(opt.len(), n, "optimiser rows out of sync");
    let grads = stats.mean_grads();
    let limit = cfg.percent_dense * cfg.scene_extent;
    let scales: Vec<f32> = g.log_scales.iter().map(max_scale).collect();
    let hot = |i: usize| grads[i] >= cfg.grad_threshold;
    let cloned: Vec<u32> = (0..n)
        .filter(|&i| hot(i) && scales[i] <= limit)
        .map(|i| i as u32)
        .collect();
    let split: Vec<u32> = (0..n)
        .filter(|&i| hot(i) && scales[i] > limit)
        .map(|i| i as u32)
        .collect();
    let mut is_split = vec![false; n];
    split.iter().for_each(|&i| is_split[i as usize] = true);

    // torch.normal over the (2 * n_split, 3) stds: child copy, then source,
    // then axis.
    let mut children = Vec::with_capacity(2 * split.len());
    for _ in 0..2 {
        for &i in &split {
            let iu = i as usize;
            let ls = g.log_scales[iu];
            let x: [f32; 3] = std::array::from_fn(|a| standard_normal(rng) * ls[a].exp());
            let r = rotation(g.quats[iu]);
            let mu = g.means[iu];
            let mean =
                std::array::from_fn(|a| r[a][0] * x[0] + r[a][1] * x[1] + r[a][2] * x[2] + mu[a]);
            children.push(Child {
                source: i,
                mean,
                log_scale: ls.map(|s| (s.exp() / 1.6).ln()),
            });
        }
    }

    let candidates = (0..n as u32)
        .filter(|&i| !is_split[i as usize])
        .map(Source::Original)
        .chain(cloned.iter().map(|&i| Source::Clone(i)))
        .chain((0..children.len() as u32).map(Source::Child));
    let big_ws = cfg.max_world_size_frac * cfg.scene_extent;
    let mut kept = Vec::with_capacity(n + cloned.len() + children.len());
    let mut pruned = 0;
    for c in candidates {
        let (src, scale, radius) = match c {
            Source::Original(i) | Source::Clone(i) => {
                (i as usize, scales[i as usize], stats.max_radii[i as usize])
            }
            Source::Child(k) => {
                let ch = &children[k as usize];
                (ch.source as usize, max_scale(&ch.log_scale), 0.0)
            }
        };
        let radius = if cfg.reset_radii_before_prune {
            0.0
        } else {
            radius
        };
        let mut prune = g.opacity(src) < cfg.min_opacity;
        if prune_big {
            prune |= cfg.max_screen_size.is_some_and(|s| radius > s);
            prune |= scale > big_ws;
        }
        if prune {
            pruned += 1;
        } else {
            kept.push(c);
        }
    }

    let stride = g.sh_coeffs * 3;
    let mut out = PartGaussians::empty(g.sh_coeffs, g.n_parts);
    let mut rows = Vec::with_capacity(kept.len());
    for c in &kept {
        let (src, mean, log_scale) = match *c {
            Source::Original(i) | Source::Clone(i) => {
                let iu = i as usize;
                (iu, g.means[iu], g.log_scales[iu])
            }
            Source::Child(k) => {
                let ch = &children[k as usize];
                (ch.source as usize, ch.mean, ch.log_scale)
            }
        };
        out.push(
            mean,
            g.quats[src],
            log_scale,
            g.opacity_logits[src],
            &g.sh[src * stride..(src + 1) * stride],
            g.logits(src),
        );
        rows.push(match *c {
            Source::Original(i) => Some(i),
            Source::Clone(_) | Source::Child(_) => None,
        });
    }
    model.gaussians = out;
    opt.gather_gaussians(&rows);
    DensifyReport {
        cloned: cloned.len(),
        split: split.len(),
        pruned,
    }
}

/// 3DGS's opacity reset: every opacity is capped at `max_opacity` (0.01 in
/// the official schedule), `logit <- min(logit, logit(max_opacity))`, and
/// the opacity moments are zeroed for all rows, as 3DGS's
/// `replace_tensor_to_optimizer` does.
pub fn reset_opacity(model: &mut Model, opt: &mut ModelOptimizer, max_opacity: f32) {
    let p = max_opacity.clamp(1e-7, 1.0 - 1e-7);
    let cap = (p / (1.0 - p)).ln();
    model
        .gaussians
        .opacity_logits
        .iter_mut()
        .for_each(|l| *l = l.min(cap));
    opt.zero_moments(Group::Opacity);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grads::Grads;
    use crate::schedule::{Frozen, LearningRates};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use screwsplat_math::Screw;
    use screwsplat_model::{JointAngles, ScrewPrimitive, Screws};

    fn logit(p: f32) -> f32 {
        (p / (1.0 - p)).ln()
    }

    /// Gaussians given as (mean, scale, opacity), one prismatic screw.
    fn model(spec: &[([f32; 3], f32, f32)]) -> Model {
        let screws = Screws {
            items: vec![ScrewPrimitive::new(Screw::prismatic(glam::DVec3::X), 0.9)],
        };
        let mut g = PartGaussians::empty(4, 2);
        for (i, &(mean, scale, opacity)) in spec.iter().enumerate() {
            let f = i as f32;
            let sh: Vec<f32> = (0..12).map(|c| 0.01 * c as f32 + f).collect();
            g.push(
                mean,
                [0.9, 0.1 * f, -0.2, 0.3],
                [scale.ln(), (0.5 * scale).ln(), (0.7 * scale).ln()],
                logit(opacity),
                &sh,
                &[0.3 * f, -0.1],
            );
        }
        Model {
            angles: JointAngles::for_screws(2, &screws),
            gaussians: g,
            screws,
            sh_degree: 0,
            min_confidence: screwsplat_model::ACTIVE_CONFIDENCE,
        }
    }

    /// An optimiser that has taken one step with non-zero gradients.
    fn stepped(m: &mut Model) -> ModelOptimizer {
        let mut opt = ModelOptimizer::new(m, LearningRates::default());
        let mut g = Grads::zeros(m);
        g.means.as_flattened_mut().fill(0.1);
        g.quats.as_flattened_mut().fill(0.1);
        g.log_scales.as_flattened_mut().fill(-0.1);
        g.opacity_logits.fill(0.1);
        g.sh.fill(0.1);
        g.part_logits.fill(0.1);
        opt.step(m, &g, 1, &Frozen::default());
        opt
    }

    /// Statistics giving Gaussian `i` the mean gradient `grads[i]`.
    fn stats(grads: &[f32]) -> DensifyStats {
        let mut s = DensifyStats::new(grads.len());
        let map = ReplicaMap {
            source: (0..grads.len() as u32).collect(),
            part: vec![0; grads.len()],
        };
        for _ in 0..2 {
            s.accumulate(&map, grads, &vec![5; grads.len()]);
        }
        s
    }

    fn assert_in_sync(m: &Model, opt: &ModelOptimizer, s: &DensifyStats) {
        let n = m.gaussians.len();
        m.gaussians.validate().unwrap();
        opt.check_shapes(m).unwrap();
        assert_eq!(opt.len(), n);
        assert_eq!(opt.means.m.len(), 3 * n);
        assert_eq!(opt.quats.v.len(), 4 * n);
        assert_eq!(opt.log_scales.m.len(), 3 * n);
        assert_eq!(opt.opacity.v.len(), n);
        assert_eq!(opt.sh.m.len(), 12 * n);
        assert_eq!(opt.part_logits.v.len(), 2 * n);
        assert_eq!(s.len(), n);
        assert!(s.grad_accum().iter().all(|&x| x == 0.0));
    }

    fn row<T: Copy>(v: &[T], i: usize, stride: usize) -> Vec<T> {
        v[i * stride..(i + 1) * stride].to_vec()
    }

    #[test]
    fn small_hot_gaussian_is_cloned() {
        // Scale 0.01 <= 0.01 * 2: clone.
        let mut m = model(&[([0.0; 3], 0.01, 0.5), ([0.2; 3], 0.01, 0.5)]);
        let mut opt = stepped(&mut m);
        let before = m.gaussians.clone();
        let old = opt.clone();
        let mut s = stats(&[0.001, 0.0001]);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let r = densify_and_prune(
            &mut m,
            &mut opt,
            &s,
            &DensifyConfig::default(),
            false,
            &mut rng,
        );
        s.reset(m.gaussians.len());
        assert_eq!(
            r,
            DensifyReport {
                cloned: 1,
                split: 0,
                pruned: 0
            }
        );
        let g = &m.gaussians;
        assert_eq!(g.len(), 3);
        assert_eq!(g.means[2], before.means[0]);
        assert_eq!(g.quats[2], before.quats[0]);
        assert_eq!(g.log_scales[2], before.log_scales[0]);
        assert_eq!(g.opacity_logits[2], before.opacity_logits[0]);
        assert_eq!(g.logits(2), before.logits(0));
        assert_eq!(row(&g.sh, 2, 12), row(&before.sh, 0, 12));
        assert_eq!(g.means[..2], before.means[..]);
        // Originals keep their moments, the clone starts at zero.
        assert_eq!(opt.sh.m[..24], old.sh.m[..]);
        assert_eq!(opt.means.v[..6], old.means.v[..]);
        assert!(row(&opt.sh.m, 2, 12).iter().all(|&x| x == 0.0));
        assert!(row(&opt.means.v, 2, 3).iter().all(|&x| x == 0.0));
        assert_eq!(opt.opacity.m[2], 0.0);
        assert_eq!(opt.part_logits.v[4..6], [0.0, 0.0]);
        assert_in_sync(&m, &opt, &s);
    }

    #[test]
    fn large_hot_gaussian_is_split() {
        let mut m = model(&[([0.0; 3], 0.01, 0.5), ([0.3, -0.1, 0.2], 0.05, 0.5)]);
        let mut opt = stepped(&mut m);
        let before = m.gaussians.clone();
        let mut s = stats(&[0.0, 0.0006]);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let r = densify_and_prune(
            &mut m,
            &mut opt,
            &s,
            &DensifyConfig::default(),
            false,
            &mut rng,
        );
        s.reset(m.gaussians.len());
        assert_eq!(
            r,
            DensifyReport {
                cloned: 0,
                split: 1,
                pruned: 0
            }
        );
        let g = &m.gaussians;
        assert_eq!(g.len(), 3);
        // The original is gone; the untouched one comes first.
        assert_eq!(g.means[0], before.means[0]);
        assert!(!g.means.contains(&before.means[1]));
        let rot = rotation(before.quats[1]);
        for c in 1..3 {
            for a in 0..3 {
                let want = (before.log_scales[1][a].exp() / 1.6).ln();
                assert!((g.log_scales[c][a] - want).abs() < 1e-6);
                assert!(
                    (g.log_scales[c][a].exp() * 1.6 - before.log_scales[1][a].exp()).abs() < 1e-6
                );
            }
            assert_eq!(g.quats[c], before.quats[1]);
            assert_eq!(g.opacity_logits[c], before.opacity_logits[1]);
            assert_eq!(g.logits(c), before.logits(1));
            assert_eq!(row(&g.sh, c, 12), row(&before.sh, 1, 12));
            // The offset in the Gaussian's frame is within 5 sigma per axis.
            let d: [f32; 3] = std::array::from_fn(|a| g.means[c][a] - before.means[1][a]);
            for (a, ls) in before.log_scales[1].iter().enumerate() {
                let local = rot[0][a] * d[0] + rot[1][a] * d[1] + rot[2][a] * d[2];
                assert!(local.abs() < 5.0 * ls.exp(), "{local}");
            }
        }
        assert_ne!(g.means[1], g.means[2]);
        assert!(
            row(&opt.quats.m, 1, 4)
                .iter()
                .chain(&row(&opt.quats.m, 2, 4))
                .all(|&x| x == 0.0)
        );
        assert_ne!(opt.quats.m[0], 0.0);
        assert_in_sync(&m, &opt, &s);
    }

    #[test]
    fn pruning() {
        let spec = [
            ([0.0; 3], 0.01, 0.5),
            ([0.1; 3], 0.01, 0.004), // transparent
            ([0.2; 3], 0.3, 0.5),    // larger than 0.1 * extent
            ([0.3; 3], 0.01, 0.5),   // big on screen
        ];
        let run = |prune_big: bool, cfg: DensifyConfig| {
            let mut m = model(&spec);
            let mut opt = stepped(&mut m);
            let mut s = DensifyStats::new(4);
            let map = ReplicaMap {
                source: vec![0, 1, 2, 3],
                part: vec![0; 4],
            };
            s.accumulate(&map, &[0.0; 4], &[5, 5, 5, 30]);
            let mut rng = ChaCha8Rng::seed_from_u64(0);
            let r = densify_and_prune(&mut m, &mut opt, &s, &cfg, prune_big, &mut rng);
            s.reset(m.gaussians.len());
            assert_in_sync(&m, &opt, &s);
            // Means moved slightly in the step: identify them by tenths.
            let ids: Vec<i32> = m
                .gaussians
                .means
                .iter()
                .map(|p| (p[0] * 10.0).round() as i32)
                .collect();
            (ids, r.pruned, opt)
        };
        let (means, pruned, _) = run(false, DensifyConfig::default());
        assert_eq!(pruned, 1);
        assert_eq!(means, vec![0, 2, 3]);
        // 3DGS's radii reset: only the world-size test acts.
        let (means, pruned, opt) = run(true, DensifyConfig::default());
        assert_eq!(pruned, 2);
        assert_eq!(means, vec![0, 3]);
        assert!(
            opt.sh.m.iter().all(|&x| x != 0.0),
            "kept rows keep their moments"
        );
        let cfg = DensifyConfig {
            reset_radii_before_prune: false,
            ..DensifyConfig::default()
        };
        let (means, pruned, _) = run(true, cfg);
        assert_eq!(pruned, 3);
        assert_eq!(means, vec![0]);
        let cfg = DensifyConfig {
            max_screen_size: None,
            ..cfg
        };
        assert_eq!(run(true, cfg).1, 2);
    }

    #[test]
    fn deterministic_with_a_seed() {
        let spec: Vec<_> = (0..40)
            .map(|i| {
                let f = i as f32 / 40.0;
                (
                    [f, 1.0 - f, 0.5 * f],
                    0.005 + 0.002 * i as f32,
                    0.02 + 0.02 * f,
                )
            })
            .collect();
        let grads: Vec<f32> = (0..40)
            .map(|i| if i % 3 == 0 { 0.0 } else { 0.001 })
            .collect();
        let run = |seed: u64| {
            let mut m = model(&spec);
            let mut opt = stepped(&mut m);
            let mut s = stats(&grads);
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let r = densify_and_prune(
                &mut m,
                &mut opt,
                &s,
                &DensifyConfig::default(),
                true,
                &mut rng,
            );
            s.reset(m.gaussians.len());
            assert_in_sync(&m, &opt, &s);
            (m, opt, r)
        };
        let (a, oa, ra) = run(11);
        let (b, ob, rb) = run(11);
        assert_eq!(a, b);
        assert_eq!(oa, ob);
        assert_eq!(ra, rb);
        assert!(ra.cloned > 0 && ra.split > 0, "{ra:?}");
        assert_eq!(a.gaussians.len(), 40 + ra.cloned + ra.split - ra.pruned);
        let (c, _, _) = run(12);
        assert_ne!(a.gaussians.means, c.gaussians.means);
    }

    #[test]
    fn opacity_reset_caps_at_one_percent() {
        let mut m = model(&[
            ([0.0; 3], 0.01, 0.9),
            ([0.1; 3], 0.01, 0.005),
            ([0.2; 3], 0.01, 0.3),
        ]);
        let mut opt = stepped(&mut m);
        let low = m.gaussians.opacity_logits[1];
        reset_opacity(&mut m, &mut opt, 0.01);
        for i in 0..3 {
            assert!(
                m.gaussians.opacity(i) <= 0.01 + 1e-6,
                "{}",
                m.gaussians.opacity(i)
            );
        }
        assert!((m.gaussians.opacity(0) - 0.01).abs() < 1e-6);
        assert_eq!(m.gaussians.opacity_logits[1], low);
        assert!(
            opt.opacity
                .m
                .iter()
                .chain(&opt.opacity.v)
                .all(|&x| x == 0.0)
        );
        assert!(opt.means.m.iter().all(|&x| x != 0.0));
        assert_eq!(opt.steps().gaussians, 1);
    }

    #[test]
    fn replica_reductions() {
        // Gaussian 0 has three replicas, 1 has two (one culled), 2 is culled.
        let m = model(&[
            ([0.0; 3], 0.01, 0.5),
            ([0.1; 3], 0.01, 0.5),
            ([0.2; 3], 0.01, 0.5),
        ]);
        let map = ReplicaMap {
            source: vec![0, 0, 1, 1, 2],
            part: vec![0, 1, 0, 1, 0],
        };
        let norms = [0.1, 0.3, 0.2, 0.05, 0.7];
        let radii = [4, 10, 0, 3, 0];
        let mut s = DensifyStats::new(3);
        s.accumulate(&map, &norms, &radii);
        assert_eq!(s.grad_accum(), &[0.3, 0.05, 0.0]);
        assert_eq!(s.denom(), &[1, 1, 0]);
        assert_eq!(s.max_radii(), &[10.0, 3.0, 0.0]);
        assert_eq!(s.mean_grads(), vec![0.3, 0.05, 0.0]);

        let mut w = DensifyStats::new(3);
        w.accumulate_weighted(&map, &m.gaussians, &norms, &radii);
        let p0 = m.gaussians.part_probs(0);
        let p1 = m.gaussians.part_probs(1);
        let r0 = (p0[0] * 4.0 + p0[1] * 10.0).trunc();
        let r1 = (p1[1] * 3.0).trunc();
        assert!(r0 > 0.0 && r1 > 0.0);
        assert!((w.grad_accum()[0] - 0.4).abs() < 1e-7);
        assert!((w.grad_accum()[1] - 0.25).abs() < 1e-7);
        assert_eq!(w.denom(), &[1, 1, 0]);
        assert_eq!(w.max_radii(), &[r0, r1, 0.0]);
        // A weighted radius below one pixel is not visible.
        let mut t = DensifyStats::new(3);
        t.accumulate_weighted(&map, &m.gaussians, &norms, &[0, 1, 0, 0, 0]);
        assert_eq!(t.denom(), &[0, 0, 0]);

        let mut k = s.clone();
        k.select_rows(&[false, true, true]);
        assert_eq!(k.denom(), &[1, 0]);
        assert_eq!(k.max_radii(), &[3.0, 0.0]);
    }
}
