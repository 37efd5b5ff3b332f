//! The whole ScrewSplat model and the structural operations of the schedule:
//! re-posing to a reference configuration (periodic re-initialisation) and
//! screw pruning.

use crate::params::{JointAngles, PartGaussians, Screws};
use glam::{DQuat, DVec3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use screwsplat_math::ScrewKind;
use serde::{Deserialize, Serialize};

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

    /// The reference configuration of the official code: the configuration
    /// holding the median angle of the most confident learnable screw.
    pub fn median_configuration(&self) -> usize {
        let k = self.n_configs();
        if self.screws.is_empty() || k == 0 {
            return 0;
        }
        let j = (0..self.screws.len())
            .max_by(|&a, &b| {
                self.screws
                    .gamma(a)
                    .partial_cmp(&self.screws.gamma(b))
                    .unwrap_or(std::cmp::Ordering::Equal)
            })
            .unwrap_or(0);
        let mut order: Vec<usize> = (0..k).collect();
        order.sort_by(|&a, &b| {
            self.angles
                .angle(a, j)
                .partial_cmp(&self.angles.angle(b, j))
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        order[k / 2]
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
            let t = &motions[p - 1];
            let mu = DVec3::from_array(self.gaussians.means[i].map(f64::from));
            self.gaussians.means[i] = t.transform_point(mu).as_vec3().to_array();
            let q = self.gaussians.quats[i].map(f64::from);
            let qi = DQuat::from_xyzw(q[1], q[2], q[3], q[0]);
            let qr = DQuat::from_mat3(&t.rotation);
            let out = qr * qi;
            self.gaussians.quats[i] = [out.w as f32, out.x as f32, out.y as f32, out.z as f32];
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
    /// Part logits are rebuilt for the kept screws.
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
                ScrewKind::Revolute => min_range_revolute,
                ScrewKind::Prismatic => min_range_prismatic,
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
        for i in 0..n {
            let p = self.dominant_part(i);
            if p == 0 {
                continue;
            }
            match fate[p - 1] {
                1 => keep[i] = false,
                2 => {
                    let t = &motions[p - 1];
                    let mu = DVec3::from_array(self.gaussians.means[i].map(f64::from));
                    self.gaussians.means[i] = t.transform_point(mu).as_vec3().to_array();
                    let q = self.gaussians.quats[i].map(f64::from);
                    let out = DQuat::from_mat3(&t.rotation) * DQuat::from_xyzw(q[1], q[2], q[3], q[0]);
                    self.gaussians.quats[i] =
                        [out.w as f32, out.x as f32, out.y as f32, out.z as f32];
                }
                _ => {}
            }
        }
        report.removed_gaussians = keep.iter().filter(|k| !**k).count();
        // Rebuild Gaussians with part logits over the kept screws only.
        let n_parts = report.kept.len() + 1;
        let g = &self.gaussians;
        let mut out = PartGaussians::empty(g.sh_coeffs, n_parts);
        let stride = g.sh_coeffs * 3;
        for i in (0..n).filter(|&i| keep[i]) {
            let old = g.logits(i);
            let mut logits = vec![0.0f32; n_parts];
            logits[0] = old[0];
            for (nj, &oj) in report.kept.iter().enumerate() {
                logits[nj + 1] = old[oj + 1];
            }
            let p = self.dominant_part(i);
            if p > 0 && fate[p - 1] == 2 {
                // The dropped part's share (with its confidence) joins the
                // base, so the Gaussian keeps its opacity.
                let gamma = self.screws.items[p - 1].gamma();
                let (a, b) = (old[0], old[p] + gamma.max(1e-12).ln());
                let m = a.max(b);
                logits[0] = m + ((a - m).exp() + (b - m).exp()).ln();
            }
            out.push(
                g.means[i],
                g.quats[i],
                g.log_scales[i],
                g.opacity_logits[i],
                &g.sh[i * stride..(i + 1) * stride],
                &logits,
            );
        }
        let kinds: Vec<ScrewKind> = report.kept.iter().map(|&j| self.screws.items[j].kind).collect();
        let mut angles = JointAngles::new(self.n_configs(), &kinds);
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
