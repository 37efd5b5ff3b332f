//! The whole ScrewSplat model and the structural operations of the schedule:
//! re-posing to a reference configuration (periodic re-initialisation) and
//! screw pruning.

use crate::params::{JointAngles, PartGaussians, ScrewPrimitive, Screws, sigmoid};
use glam::{DQuat, DVec3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use screwsplat_math::JointKind;
use serde::{Deserialize, Serialize};

/// Applies a rigid motion to Gaussian `i` (centre and orientation).
fn move_gaussian(g: &mut PartGaussians, i: usize, t: &screwsplat_math::Rigid) {
    let mu = DVec3::from_array(g.means[i].map(f64::from));
    g.means[i] = t.transform_point(mu).as_vec3().to_array();
    let q = g.quats[i].map(f64::from);
    let out = DQuat::from_mat3(&t.rotation) * DQuat::from_xyzw(q[1], q[2], q[3], q[0]);
    g.quats[i] = [out.w as f32, out.x as f32, out.y as f32, out.z as f32];
}

fn active_confidence() -> f32 {
    crate::ACTIVE_CONFIDENCE
}

/// Part-aware Gaussians, screw primitives and joint angles for `K`
/// configurations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Model {
    /// Part-aware Gaussians in the canonical configuration.
    pub gaussians: PartGaussians,
    /// Screw primitives; screw `j` moves part `j + 1`.
    pub screws: Screws,
    /// Joint angle of every screw in every configuration.
    pub angles: JointAngles,
    /// Active SH degree (raised during training).
    pub sh_degree: u32,
    /// Screws with a confidence above this are active: rendered and
    /// reported. The fit that made the model chose it (`--min-confidence`),
    /// so every later render uses the same cut.
    #[serde(default = "active_confidence")]
    pub min_confidence: f32,
}

/// What [`Model::prune_screws`] did.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PruneReport {
    /// Indices (before pruning) of screws kept, in their new order.
    pub kept: Vec<usize>,
    /// Screws dropped for low confidence (their Gaussians were removed).
    pub low_confidence: Vec<usize>,
    /// Screws dropped because their angle barely changed (their Gaussians
    /// were moved to the base).
    pub static_range: Vec<usize>,
    /// Gaussians removed with low-confidence screws.
    pub removed_gaussians: usize,
    /// Per Gaussian before pruning: whether it was kept (so optimiser state
    /// can follow).
    pub kept_gaussians: Vec<bool>,
}

impl Model {
    /// The paper's initialisation: `n_gaussians` random Gaussians in
    /// `[-half_extent, half_extent]^3`, `n_revolute` + `n_prismatic` random
    /// screws with confidence 0.9, all angles 0.
    pub fn init(
        n_gaussians: usize,
        half_extent: f32,
        n_revolute: usize,
        n_prismatic: usize,
        n_configs: usize,
        sh_coeffs: usize,
        seed: u64,
    ) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let screws = Screws::init(n_revolute, n_prismatic, &mut rng);
        let gaussians = PartGaussians::init_random_in(
            n_gaussians,
            half_extent,
            &mut rng,
            sh_coeffs,
            screws.len() + 1,
        );
        let angles = JointAngles::for_screws(n_configs, &screws);
        Self {
            gaussians,
            screws,
            angles,
            sh_degree: 0,
            min_confidence: crate::ACTIVE_CONFIDENCE,
        }
    }

    /// What [`crate::replicate`] needs to render the model as fitted: its
    /// confidence cut, the rasterizer's alpha cut and its active SH degree.
    pub fn replicate_options(&self) -> crate::ReplicateOptions {
        crate::ReplicateOptions {
            active_gamma: self.min_confidence,
            min_alpha: screwsplat_render::ALPHA_MIN,
            sh_degree: self.sh_degree,
        }
    }

    /// Number of configurations.
    pub fn n_configs(&self) -> usize {
        self.angles.n_configs()
    }

    /// Most probable part of Gaussian `i` (0 = base).
    pub fn dominant_part(&self, i: usize) -> usize {
        let l = self.gaussians.logits(i);
        let mut best = 0;
        for (p, v) in l.iter().enumerate() {
            if *v > l[best] {
                best = p;
            }
        }
        best
    }

    /// The reference configuration of the official code: each screw with
    /// confidence above `min_gamma` votes for the configuration holding its
    /// (lower) median angle, and the most common vote wins (ties: the lowest
    /// index). `None` when no screw is confident (the caller then picks one
    /// at random).
    pub fn median_configuration(&self, min_gamma: f32) -> Option<usize> {
        let k = self.n_configs();
        if k == 0 {
            return None;
        }
        let mut votes = vec![0usize; k];
        for j in (0..self.screws.len()).filter(|&j| self.screws.gamma(j) > min_gamma) {
            let mut order: Vec<usize> = (0..k).collect();
            order.sort_by(|&a, &b| {
                self.angles
                    .angle(a, j)
                    .partial_cmp(&self.angles.angle(b, j))
                    .unwrap_or(std::cmp::Ordering::Equal)
                    .then(a.cmp(&b))
            });
            votes[order[(k - 1) / 2]] += 1;
        }
        let best = (0..k).max_by_key(|&c| (votes[c], std::cmp::Reverse(c)))?;
        (votes[best] > 0).then_some(best)
    }

    /// Moves every Gaussian whose dominant part is a screw part to that
    /// screw's pose in configuration `m` and makes `m` the zero of every
    /// angle (`theta_k <- theta_k - theta_m`). For Gaussians that belong to
    /// one part only this leaves every rendered configuration unchanged.
    pub fn repose(&mut self, m: usize) {
        let ns = self.screws.len();
        let motions: Vec<_> = (0..ns)
            .map(|j| self.screws.screw(j).exp(self.angles.angle(m, j)))
            .collect();
        for i in 0..self.gaussians.len() {
            let p = self.dominant_part(i);
            if p == 0 {
                continue;
            }
            move_gaussian(&mut self.gaussians, i, &motions[p - 1]);
        }
        for j in 0..ns {
            let tm = self.angles.angle(m, j);
            for k in 0..self.n_configs() {
                let v = self.angles.angle(k, j) - tm;
                self.angles.set_angle(k, j, v);
            }
        }
    }

    /// The rest of the periodic re-initialisation: confidences back up to at
    /// least `gamma` and part probabilities uniform.
    pub fn reset_parts(&mut self, gamma: f32) {
        self.screws.raise_confidence(gamma);
        self.gaussians.reset_part_logits();
    }

    /// Angle range (max - min over configurations) of screw `j`.
    pub fn angle_range(&self, j: usize) -> f64 {
        let (mut lo, mut hi) = (f64::MAX, f64::MIN);
        for k in 0..self.n_configs() {
            let a = self.angles.angle(k, j);
            lo = lo.min(a);
            hi = hi.max(a);
        }
        hi - lo
    }

    /// Screw pruning of the paper: screws with confidence `<= min_gamma` are
    /// dropped with the Gaussians that belong to them; screws whose angle
    /// range is `<= min_range_revolute` / `min_range_prismatic` are dropped
    /// and their Gaussians moved to the base at that screw's angle in the
    /// first configuration (any one of them would do: the range is tiny).
    /// Part logits are rebuilt for the kept screws, and opacities scaled so
    /// that every copy still rendered keeps its effective opacity.
    pub fn prune_screws(
        &mut self,
        min_gamma: f32,
        min_range_revolute: f64,
        min_range_prismatic: f64,
    ) -> PruneReport {
        let ns = self.screws.len();
        let mut report = PruneReport::default();
        let mut fate = vec![0u8; ns]; // 0 keep, 1 low confidence, 2 static
        for (j, f) in fate.iter_mut().enumerate() {
            let s = &self.screws.items[j];
            let min_range = match s.kind {
                JointKind::Revolute => min_range_revolute,
                JointKind::Prismatic => min_range_prismatic,
            };
            if !s.fixed_confidence && s.gamma() <= min_gamma {
                *f = 1;
                report.low_confidence.push(j);
            } else if self.angle_range(j) <= min_range {
                *f = 2;
                report.static_range.push(j);
            } else {
                report.kept.push(j);
            }
        }
        // Gaussians of statically moving screws go to the base at their pose.
        let motions: Vec<_> = (0..ns)
            .map(|j| self.screws.screw(j).exp(self.angles.angle(0, j)))
            .collect();
        let n = self.gaussians.len();
        let mut keep = vec![true; n];
        for (i, kept) in keep.iter_mut().enumerate() {
            let p = self.dominant_part(i);
            if p == 0 {
                continue;
            }
            match fate[p - 1] {
                1 => *kept = false,
                2 => move_gaussian(&mut self.gaussians, i, &motions[p - 1]),
                _ => {}
            }
        }
        report.removed_gaussians = keep.iter().filter(|k| !**k).count();
        report.kept_gaussians = keep.clone();
        // Rebuild Gaussians with part logits over the kept screws only. The
        // opacity drops by the share of every dropped column, so each copy
        // that is still rendered keeps exactly its effective opacity: plain
        // renormalisation would brighten the base and kept-screw copies of
        // Gaussians whose probabilities were spread over static screws.
        let n_parts = report.kept.len() + 1;
        let g = &self.gaussians;
        let mut out = PartGaussians::empty(g.sh_coeffs, n_parts);
        let stride = g.sh_coeffs * 3;
        for i in (0..n).filter(|&i| keep[i]) {
            let old = g.logits(i);
            let mx = old.iter().fold(f32::MIN, |a, &b| a.max(b)) as f64;
            let e: Vec<f64> = old.iter().map(|&l| (l as f64 - mx).exp()).collect();
            let total: f64 = e.iter().sum();
            let mut logits = vec![0.0f32; n_parts];
            logits[0] = old[0];
            let mut share = e[0];
            for (nj, &oj) in report.kept.iter().enumerate() {
                logits[nj + 1] = old[oj + 1];
                share += e[oj + 1];
            }
            let p = self.dominant_part(i);
            if p > 0 && fate[p - 1] == 2 {
                // The dropped part's copy becomes the base copy, weighted
                // by that screw's confidence as it was rendered.
                let gamma = self.screws.items[p - 1].gamma() as f64;
                let w = e[0] + e[p] * gamma;
                logits[0] = (mx + w.ln()) as f32;
                share += e[p] * gamma;
            }
            out.push(
                g.means[i],
                g.quats[i],
                g.log_scales[i],
                scaled_opacity_logit(g.opacity_logits[i], share, total),
                &g.sh[i * stride..(i + 1) * stride],
                &logits,
            );
        }
        let kinds: Vec<JointKind> = report
            .kept
            .iter()
            .map(|&j| self.screws.items[j].kind)
            .collect();
        let mut angles = JointAngles::with_map(self.n_configs(), &kinds, self.angles.map());
        for k in 0..self.n_configs() {
            for (nj, &oj) in report.kept.iter().enumerate() {
                angles.set_angle(k, nj, self.angles.angle(k, oj));
            }
        }
        self.screws.items = report.kept.iter().map(|&j| self.screws.items[j]).collect();
        self.angles = angles;
        self.gaussians = out;
        report
    }
}

/// How far below the kept part's logit [`Model::harden_parts`] puts every
/// other part: their share, `e^-30`, is far under any alpha cut.
pub const HARD_PART_MARGIN: f32 = 30.0;

impl Model {
    /// Gives every Gaussian to its most probable part alone, as a rigid-part
    /// segmentation does: the other parts' logits drop [`HARD_PART_MARGIN`]
    /// below it, and the opacity is scaled by the kept part's probability,
    /// so the copy that carried most of the Gaussian renders exactly as
    /// before while the smaller copies of the other parts vanish.
    pub fn harden_parts(&mut self) {
        let np = self.gaussians.n_parts;
        for i in 0..self.gaussians.len() {
            let p = self.dominant_part(i);
            let share = self.gaussians.part_probs(i)[p] as f64;
            let ol = &mut self.gaussians.opacity_logits[i];
            *ol = scaled_opacity_logit(*ol, share, 1.0);
            let l = &mut self.gaussians.part_logits[i * np..(i + 1) * np];
            for (q, v) in l.iter_mut().enumerate() {
                *v = if q == p { 0.0 } else { -HARD_PART_MARGIN };
            }
        }
    }
}

/// The opacity logit whose opacity is `num / den` times that of `logit`,
/// kept just inside (0, 1) so the logit stays finite: how a Gaussian keeps
/// the opacity a share of it rendered, here and in exported splats.
pub fn scaled_opacity_logit(logit: f32, num: f64, den: f64) -> f32 {
    let s = (sigmoid(logit as f64) * num / den).clamp(1e-7, 1.0 - 1e-7);
    (s / (1.0 - s)).ln() as f32
}

impl Model {
    /// Whether Gaussian `i` has a replica at or above `min_alpha` effective
    /// opacity in some configuration; screws at or below `active_gamma` are
    /// not rendered. A Gaussian without one is culled in every render, so it
    /// receives no gradient and can never become visible again unless part
    /// probabilities are renormalised.
    pub fn is_visible(&self, i: usize, min_alpha: f32, active_gamma: f32) -> bool {
        let g = &self.gaussians;
        let probs = g.part_probs(i);
        let sigma = g.opacity(i);
        (0..g.n_parts).any(|p| {
            let gamma = if p == 0 {
                1.0
            } else {
                let gm = self.screws.gamma(p - 1);
                if gm <= active_gamma {
                    return false;
                }
                gm
            };
            sigma * probs[p] * gamma >= min_alpha
        })
    }

    /// Removes every Gaussian [`Model::is_visible`] rejects; renders do not
    /// change. Returns which Gaussians were kept.
    pub fn remove_invisible(&mut self, min_alpha: f32, active_gamma: f32) -> Vec<bool> {
        let keep: Vec<bool> = (0..self.gaussians.len())
            .map(|i| self.is_visible(i, min_alpha, active_gamma))
            .collect();
        self.gaussians.retain(&keep);
        keep
    }
}

/// Where [`Model::fold_screw`] sends the Gaussians of the screw it removes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum FoldTarget {
    /// The base, frozen where the screw put them in `config`.
    Base {
        /// Configuration whose pose is kept.
        config: usize,
    },
    /// Another screw: the Gaussians are re-expressed so that in `config`
    /// they sit where the removed screw put them, and move with `screw`
    /// from there.
    Screw {
        /// Index of the screw that takes them over.
        screw: usize,
        /// Configuration where both motions are made to agree.
        config: usize,
    },
}

impl Model {
    /// Removes screw `j` and hands the Gaussians that belong to it to
    /// `target`, keeping their opacity share. Used to drop a screw that
    /// duplicates another one or whose motion the images do not need.
    /// Returns `false` (and changes nothing) when the indices are invalid.
    pub fn fold_screw(&mut self, j: usize, target: FoldTarget) -> bool {
        let ns = self.screws.len();
        let k = self.n_configs();
        let (t_part, config) = match target {
            FoldTarget::Base { config } => (0, config),
            FoldTarget::Screw { screw, config } => (screw + 1, config),
        };
        if j >= ns || config >= k || t_part == j + 1 || t_part > ns {
            return false;
        }
        let from = self.screws.screw(j).exp(self.angles.angle(config, j));
        let motion = if t_part == 0 {
            from
        } else {
            let to = self
                .screws
                .screw(t_part - 1)
                .exp(self.angles.angle(config, t_part - 1));
            to.inverse() * from
        };
        let gamma_t = if t_part == 0 {
            1.0
        } else {
            self.screws.gamma(t_part - 1) as f64
        };
        let gamma_p = self.screws.gamma(j) as f64;
        let np = self.gaussians.n_parts;
        let p = j + 1;
        for i in 0..self.gaussians.len() {
            if self.dominant_part(i) != p {
                // Its share of part `p` goes; the opacity drops with it so
                // that the shares of the other parts, renormalised once the
                // column is gone, render exactly as before.
                let probs = self.gaussians.part_probs(i);
                let ol = &mut self.gaussians.opacity_logits[i];
                *ol = scaled_opacity_logit(*ol, 1.0 - probs[p] as f64, 1.0);
                continue;
            }
            move_gaussian(&mut self.gaussians, i, &motion);
            let l = &mut self.gaussians.part_logits[i * np..(i + 1) * np];
            let (a, b) = (l[t_part] as f64, l[p] as f64);
            let mx = a.max(b);
            let (ea, eb) = ((a - mx).exp(), (b - mx).exp());
            l[t_part] = (mx + (ea + eb).ln()) as f32;
            let ol = &mut self.gaussians.opacity_logits[i];
            *ol = scaled_opacity_logit(*ol, ea * gamma_t + eb * gamma_p, (ea + eb) * gamma_t);
        }
        // Drop the column of part `p` and the screw itself.
        let old = std::mem::take(&mut self.gaussians.part_logits);
        self.gaussians.part_logits = old
            .chunks_exact(np)
            .flat_map(|row| {
                row.iter()
                    .enumerate()
                    .filter(|(c, _)| *c != p)
                    .map(|(_, v)| *v)
            })
            .collect();
        self.gaussians.n_parts = np - 1;
        let kept: Vec<usize> = (0..ns).filter(|&s| s != j).collect();
        let kinds: Vec<JointKind> = kept.iter().map(|&s| self.screws.items[s].kind).collect();
        let mut angles = JointAngles::with_map(k, &kinds, self.angles.map());
        for c in 0..k {
            for (nj, &oj) in kept.iter().enumerate() {
                angles.set_angle(c, nj, self.angles.angle(c, oj));
            }
        }
        self.screws.items.remove(j);
        self.angles = angles;
        true
    }
}

impl Model {
    /// Gives the Gaussians of part `j + 1` for which `members` is true a
    /// screw of their own: a copy of screw `j`, with its values, appended as
    /// the last screw. Renders do not change until the two screws' values
    /// differ. Used when one screw carries two parts that move differently.
    /// Returns the new screw's index, or `None` (changing nothing) when `j`
    /// is out of range or `members` does not hold one flag per Gaussian.
    pub fn split_screw(&mut self, j: usize, members: &[bool]) -> Option<usize> {
        let ns = self.screws.len();
        let n = self.gaussians.len();
        if j >= ns || members.len() != n {
            return None;
        }
        let np = self.gaussians.n_parts;
        let p = j + 1;
        let old = std::mem::take(&mut self.gaussians.part_logits);
        let mut logits = Vec::with_capacity(n * (np + 1));
        for (row, &member) in old.chunks_exact(np).zip(members) {
            let low = row.iter().copied().fold(f32::INFINITY, f32::min) - HARD_PART_MARGIN;
            let start = logits.len();
            logits.extend_from_slice(row);
            if member {
                logits[start + p] = low;
                logits.push(row[p]);
            } else {
                logits.push(low);
            }
        }
        self.gaussians.part_logits = logits;
        self.gaussians.n_parts = np + 1;
        let k = self.n_configs();
        let mut raw = Vec::with_capacity(k * (ns + 1));
        for c in 0..k {
            raw.extend_from_slice(&self.angles.raw[c * ns..(c + 1) * ns]);
            raw.push(self.angles.raw[c * ns + j]);
        }
        self.screws.items.push(self.screws.items[j]);
        let mut angles = JointAngles::with_map(k, &self.screws.kinds(), self.angles.map());
        angles.raw = raw;
        self.angles = angles;
        Some(ns)
    }
}

impl Model {
    /// Replaces screw `j` by `primitive`, which may be of the other kind,
    /// with value `values[k]` in configuration `k`; its part's Gaussians and
    /// confidence stay. Returns `false` (changing nothing) when `j` is out of
    /// range or `values` does not hold one finite value per configuration.
    pub fn retype_screw(&mut self, j: usize, primitive: ScrewPrimitive, values: &[f64]) -> bool {
        let (ns, k) = (self.screws.len(), self.n_configs());
        if j >= ns || values.len() != k || values.iter().any(|v| !v.is_finite()) {
            return false;
        }
        let old = std::mem::take(&mut self.angles);
        self.screws.items[j] = ScrewPrimitive {
            gamma_logit: self.screws.items[j].gamma_logit,
            fixed_confidence: self.screws.items[j].fixed_confidence,
            ..primitive
        };
        let mut angles = JointAngles::with_map(k, &self.screws.kinds(), old.map());
        for (c, &value) in values.iter().enumerate() {
            for t in 0..ns {
                if t == j {
                    angles.set_angle(c, t, value);
                } else {
                    angles.raw[c * ns + t] = old.raw(c, t);
                }
            }
        }
        self.angles = angles;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::replicate::{ReplicateOptions, replicate};
    use glam::DVec3;
    use screwsplat_math::{Camera, Intrinsics, Screw};
    use screwsplat_render::{CpuBackend, RasterBackend, RasterConfig};

    #[test]
    fn a_retyped_screw_takes_its_new_kind_and_values_and_nothing_else_moves() {
        let mut m = one_hot_model();
        for k in 0..3 {
            m.angles.set_angle(k, 0, 0.1 * k as f64);
            m.angles.set_angle(k, 1, 0.02 * k as f64);
        }
        let before = m.clone();
        let slide = crate::ScrewPrimitive::new(Screw::prismatic(DVec3::X), 0.5);
        assert!(!m.retype_screw(2, slide, &[0.0; 3]), "no screw 2");
        assert!(
            !m.retype_screw(0, slide, &[0.0; 2]),
            "one value per configuration"
        );
        assert!(!m.retype_screw(0, slide, &[0.0, f64::NAN, 0.0]));
        assert_eq!(m, before, "a refused retype changes nothing");
        assert!(m.retype_screw(0, slide, &[0.0, 0.05, -0.05]));
        assert_eq!(m.screws.items[0].kind, JointKind::Prismatic);
        assert_eq!(
            m.angles.kinds(),
            &[JointKind::Prismatic, JointKind::Prismatic]
        );
        assert_eq!(
            m.screws.items[0].gamma_logit,
            before.screws.items[0].gamma_logit
        );
        for (k, v) in [0.0, 0.05, -0.05].into_iter().enumerate() {
            assert!((m.angles.angle(k, 0) - v).abs() < 1e-6);
            assert_eq!(m.angles.raw(k, 1), before.angles.raw(k, 1));
        }
        assert_eq!(m.gaussians, before.gaussians);
        m.angles.validate(&m.screws).unwrap();
    }

    /// A small model whose Gaussians each belong to exactly one part.
    fn one_hot_model() -> Model {
        let mut m = Model::init(300, 0.2, 1, 1, 3, 1, 7);
        m.screws.items[0] = crate::ScrewPrimitive::new(
            Screw::revolute(DVec3::new(0.0, 1.0, 0.2), DVec3::new(0.05, 0.0, -0.02)),
            0.95,
        );
        m.screws.items[1] =
            crate::ScrewPrimitive::new(Screw::prismatic(DVec3::new(1.0, 0.3, 0.0)), 0.95);
        for i in 0..m.gaussians.len() {
            let p = i % 3;
            let l = &mut m.gaussians.part_logits[i * 3..i * 3 + 3];
            l.fill(-30.0);
            l[p] = 30.0;
            m.gaussians.opacity_logits[i] = 1.0;
            m.gaussians.log_scales[i] = [(0.015f32).ln(); 3];
            m.gaussians.sh[i * 3] = (i % 7) as f32 * 0.2 - 0.6;
            m.gaussians.sh[i * 3 + 1] = (i % 5) as f32 * 0.2 - 0.4;
        }
        for (k, (a, b)) in [(0.3, 0.05), (-0.2, 0.1), (0.5, -0.04)]
            .into_iter()
            .enumerate()
        {
            m.angles.set_angle(k, 0, a);
            m.angles.set_angle(k, 1, b);
        }
        m
    }

    fn render(m: &Model, k: usize) -> Vec<f32> {
        let cam = Camera::look_at(
            Intrinsics {
                fx: 60.0,
                fy: 60.0,
                cx: 32.0,
                cy: 24.0,
                width: 64,
                height: 48,
            },
            DVec3::new(0.8, 0.5, 0.4),
            DVec3::ZERO,
            DVec3::Z,
        );
        let opts = ReplicateOptions {
            active_gamma: 0.1,
            min_alpha: 1.0 / 255.0,
            sh_degree: 0,
        };
        let (g, _, _) = replicate(&m.gaussians, &m.screws, &m.angles, k, &opts);
        let cfg = RasterConfig {
            background: [1.0; 3],
            ..RasterConfig::default()
        };
        CpuBackend.forward(&g, &cam, &cfg).unwrap().images.rgb
    }

    fn max_diff(a: &[f32], b: &[f32]) -> f32 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f32::max)
    }

    #[test]
    fn reposing_leaves_every_configuration_unchanged() {
        let mut m = one_hot_model();
        let before: Vec<_> = (0..3).map(|k| render(&m, k)).collect();
        let r = m.median_configuration(0.1).unwrap();
        m.repose(r);
        assert!(m.angles.angle(r, 0).abs() < 1e-5);
        for (k, b) in before.iter().enumerate() {
            let d = max_diff(b, &render(&m, k));
            assert!(d < 2e-3, "configuration {k} changed by {d}");
        }
    }

    #[test]
    fn splitting_a_screw_changes_no_render_until_its_values_part() {
        let mut m = one_hot_model();
        mix_parts(&mut m);
        let before: Vec<_> = (0..3).map(|k| render(&m, k)).collect();
        // Half of the revolute screw's part, by position, goes to the copy.
        let members: Vec<bool> = (0..m.gaussians.len())
            .map(|i| m.dominant_part(i) == 1 && m.gaussians.means[i][0] > 0.0)
            .collect();
        let moved = members.iter().filter(|&&b| b).count();
        assert!(moved > 10, "only {moved} Gaussians to move");
        let mut split = m.clone();
        assert_eq!(split.split_screw(0, &members), Some(2));
        split.gaussians.validate().unwrap();
        assert_eq!(split.screws.len(), 3);
        assert_eq!(split.gaussians.n_parts, 4);
        for (i, &member) in members.iter().enumerate() {
            let want = if member { 3 } else { m.dominant_part(i) };
            assert_eq!(split.dominant_part(i), want, "Gaussian {i}");
        }
        for (k, b) in before.iter().enumerate() {
            assert_eq!(split.angles.angle(k, 2), m.angles.angle(k, 0));
            let d = max_diff(b, &render(&split, k));
            assert!(d < 1e-4, "configuration {k} changed by {d}");
        }
        // Moving the copy moves only its half.
        split.angles.set_angle(1, 2, m.angles.angle(1, 0) + 0.4);
        assert!(max_diff(&before[1], &render(&split, 1)) > 0.05);
        assert!(max_diff(&before[0], &render(&split, 0)) < 1e-4);
        assert_eq!(split.split_screw(3, &members), None);
        assert_eq!(split.split_screw(0, &members[1..]), None);
    }

    #[test]
    fn pruning_a_static_screw_keeps_the_render_at_its_angle() {
        let mut m = one_hot_model();
        // Make the prismatic screw static: the same value everywhere.
        for k in 0..3 {
            m.angles.set_angle(k, 1, 0.07);
        }
        let before = render(&m, 0);
        let rep = m.prune_screws(0.1, 0.1, 0.03);
        assert_eq!(rep.static_range, vec![1]);
        assert_eq!(rep.kept, vec![0]);
        assert_eq!(m.gaussians.n_parts, 2);
        assert_eq!(m.gaussians.len(), 300);
        let d = max_diff(&before, &render(&m, 0));
        assert!(d < 2e-3, "render changed by {d}");
    }

    #[test]
    fn pruning_keeps_the_rendered_opacity_of_every_kept_copy() {
        let mut m = one_hot_model();
        mix_parts(&mut m);
        for k in 0..3 {
            m.angles.set_angle(k, 1, 0.07);
        }
        let before = m.clone();
        let rep = m.prune_screws(0.1, 0.1, 0.03);
        assert_eq!(
            (rep.kept.clone(), rep.static_range.clone()),
            (vec![0], vec![1])
        );
        // Base copy and the revolute screw's copy, as rendered.
        let g1 = before.screws.gamma(0);
        assert!(copies_kept(&before, &m, 2, &[(0, 0, 1.0), (1, 1, g1)]) > 150);
    }

    #[test]
    fn pruning_a_low_confidence_screw_drops_its_gaussians() {
        let mut m = one_hot_model();
        m.screws.items[0].gamma_logit = -5.0;
        let rep = m.prune_screws(0.1, 0.1, 0.03);
        assert_eq!(rep.low_confidence, vec![0]);
        assert_eq!(rep.removed_gaussians, 100);
        assert_eq!(m.gaussians.len(), 200);
        assert_eq!(m.screws.len(), 1);
        assert_eq!(m.angles.n_screws(), 1);
    }

    #[test]
    fn folding_a_duplicate_screw_keeps_every_configuration() {
        let mut m = one_hot_model();
        // Screw 1 duplicates screw 0 with the opposite direction sign, so
        // its angles are negated: the same motion.
        let s0 = m.screws.items[0];
        m.screws.items[1] = crate::ScrewPrimitive {
            dir: s0.dir.map(|v| -v),
            point: s0.point,
            kind: s0.kind,
            ..m.screws.items[1]
        };
        m.angles = JointAngles::for_screws(3, &m.screws);
        for (k, a) in [0.3, -0.2, 0.5].into_iter().enumerate() {
            m.angles.set_angle(k, 0, a);
            m.angles.set_angle(k, 1, -a);
        }
        let before: Vec<_> = (0..3).map(|k| render(&m, k)).collect();
        assert!(m.fold_screw(
            1,
            FoldTarget::Screw {
                screw: 0,
                config: 2
            }
        ));
        assert_eq!(m.screws.len(), 1);
        assert_eq!(m.gaussians.n_parts, 2);
        assert_eq!(m.gaussians.part_logits.len(), 2 * m.gaussians.len());
        for (k, b) in before.iter().enumerate() {
            let d = max_diff(b, &render(&m, k));
            assert!(d < 2e-3, "configuration {k} changed by {d}");
        }
    }

    #[test]
    fn folding_into_the_base_keeps_the_chosen_configuration() {
        let mut m = one_hot_model();
        let before = render(&m, 1);
        let other = render(&m, 2);
        assert!(m.fold_screw(0, FoldTarget::Base { config: 1 }));
        assert_eq!(m.screws.len(), 1);
        assert_eq!(m.screws.items[0].kind, JointKind::Prismatic);
        let d = max_diff(&before, &render(&m, 1));
        assert!(d < 2e-3, "render changed by {d}");
        // The folded part no longer moves, so another configuration differs.
        assert!(max_diff(&other, &render(&m, 2)) > 0.05);
        assert!(!m.fold_screw(3, FoldTarget::Base { config: 0 }));
        assert!(!m.fold_screw(
            0,
            FoldTarget::Screw {
                screw: 0,
                config: 0
            }
        ));
    }

    /// Checks, for every Gaussian whose dominant part in `before` is not
    /// `skip`, that opacity x share x `w` of part `q0` before equals that of
    /// part `q1` after, for each `(q0, q1, w)`; returns how many it checked.
    fn copies_kept(
        before: &Model,
        after: &Model,
        skip: usize,
        parts: &[(usize, usize, f32)],
    ) -> usize {
        let mut checked = 0;
        for i in 0..after.gaussians.len() {
            if before.dominant_part(i) == skip {
                continue;
            }
            let (p0, p1) = (
                before.gaussians.part_probs(i),
                after.gaussians.part_probs(i),
            );
            let (s0, s1) = (before.gaussians.opacity(i), after.gaussians.opacity(i));
            for &(q0, q1, w) in parts {
                let (a, b) = (s0 * p0[q0] * w, s1 * p1[q1] * w);
                assert!(
                    (a - b).abs() < 1e-5 * a.max(1e-3),
                    "Gaussian {i}: {a} vs {b}"
                );
            }
            checked += 1;
        }
        checked
    }

    /// Gives some Gaussians mixed part probabilities.
    fn mix_parts(m: &mut Model) {
        for i in (0..m.gaussians.len()).step_by(4) {
            let l = &mut m.gaussians.part_logits[i * 3..i * 3 + 3];
            l.copy_from_slice(&[0.3, -0.2, 0.1]);
        }
    }

    #[test]
    fn folding_keeps_the_other_shares_of_every_other_gaussian() {
        let mut m = one_hot_model();
        mix_parts(&mut m);
        let before = m.clone();
        assert!(m.fold_screw(1, FoldTarget::Base { config: 0 }));
        assert!(copies_kept(&before, &m, 2, &[(0, 0, 1.0), (1, 1, 1.0)]) > 150);
    }

    #[test]
    fn hardening_keeps_each_dominant_copy_and_drops_the_rest() {
        let mut m = one_hot_model();
        mix_parts(&mut m);
        let before = m.clone();
        m.harden_parts();
        for i in 0..m.gaussians.len() {
            let p = before.dominant_part(i);
            assert_eq!(m.dominant_part(i), p);
            let (p0, p1) = (before.gaussians.part_probs(i), m.gaussians.part_probs(i));
            let (s0, s1) = (before.gaussians.opacity(i), m.gaussians.opacity(i));
            assert!((s0 * p0[p] - s1 * p1[p]).abs() < 1e-6, "Gaussian {i}");
            for (q, &v) in p1.iter().enumerate() {
                if q != p {
                    assert!(v * s1 < 1e-12, "Gaussian {i} keeps part {q}: {v}");
                }
            }
        }
        // One-hot Gaussians render as before.
        let mut one_hot = one_hot_model();
        let r0 = render(&one_hot, 1);
        one_hot.harden_parts();
        assert!(max_diff(&r0, &render(&one_hot, 1)) < 1e-5);
    }

    #[test]
    fn removing_invisible_gaussians_changes_no_render() {
        let mut m = one_hot_model();
        mix_parts(&mut m);
        for i in (0..m.gaussians.len()).step_by(3) {
            m.gaussians.opacity_logits[i] = -6.5; // sigma 0.0015 < 1/255
        }
        let before: Vec<_> = (0..3).map(|k| render(&m, k)).collect();
        let n = m.gaussians.len();
        let keep = m.remove_invisible(1.0 / 255.0, 0.1);
        let removed = keep.iter().filter(|k| !**k).count();
        assert_eq!(removed, n.div_ceil(3));
        assert_eq!(m.gaussians.len(), n - removed);
        assert_eq!(m.gaussians.part_logits.len(), m.gaussians.len() * 3);
        for (k, b) in before.iter().enumerate() {
            let d = max_diff(b, &render(&m, k));
            assert!(d < 1e-6, "configuration {k} changed by {d}");
        }
    }
}
