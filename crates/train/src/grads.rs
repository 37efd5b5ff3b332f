//! Gradient buffers of one optimiser step, shaped like a [`Model`]: the
//! model gradients of each render, summed.

use rayon::prelude::*;
use screwsplat_model::{Model, ModelGrads};
use std::ops::AddAssign;

/// Elements per parallel work item.
pub(crate) const CHUNK: usize = 1 << 14;

/// Accumulated gradients of one optimiser step, shaped like a [`Model`].
///
/// Joint-angle gradients cover every configuration (`[config][screw]`);
/// `configs` marks those that were rendered: only their angle optimisers
/// are stepped (see [`crate::adam`]).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Grads {
    /// dL/d(means).
    pub means: Vec<[f32; 3]>,
    /// dL/d(quats).
    pub quats: Vec<[f32; 4]>,
    /// dL/d(log_scales).
    pub log_scales: Vec<[f32; 3]>,
    /// dL/d(opacity_logits).
    pub opacity_logits: Vec<f32>,
    /// dL/d(sh), `[gaussian][coefficient][channel]`.
    pub sh: Vec<f32>,
    /// dL/d(part_logits), `[gaussian][part]`.
    pub part_logits: Vec<f32>,
    /// dL/d(raw direction) per screw.
    pub screw_dir: Vec<[f64; 3]>,
    /// dL/d(raw point) per screw.
    pub screw_point: Vec<[f64; 3]>,
    /// dL/d(gamma_logit) per screw.
    pub gamma_logits: Vec<f32>,
    /// dL/d(raw joint angle), `[config][screw]`.
    pub angles_raw: Vec<f32>,
    /// Configurations that contributed a gradient.
    pub configs: Vec<bool>,
}

fn add_into(dst: &mut [f32], src: &[f32]) {
    assert_eq!(dst.len(), src.len(), "gradient shapes differ");
    dst.par_chunks_mut(CHUNK)
        .zip(src.par_chunks(CHUNK))
        .for_each(|(d, s)| d.iter_mut().zip(s).for_each(|(d, s)| *d += s));
}

impl Grads {
    /// Zero gradients shaped like `model`, no configuration rendered.
    pub fn zeros(model: &Model) -> Self {
        let g = &model.gaussians;
        let n = g.len();
        let ns = model.screws.len();
        let k = model.n_configs();
        Self {
            means: vec![[0.0; 3]; n],
            quats: vec![[0.0; 4]; n],
            log_scales: vec![[0.0; 3]; n],
            opacity_logits: vec![0.0; n],
            sh: vec![0.0; g.sh.len()],
            part_logits: vec![0.0; g.part_logits.len()],
            screw_dir: vec![[0.0; 3]; ns],
            screw_point: vec![[0.0; 3]; ns],
            gamma_logits: vec![0.0; ns],
            angles_raw: vec![0.0; k * ns],
            configs: vec![false; k],
        }
    }

    /// The gradients of one render, for a model with `n_configs`
    /// configurations.
    pub fn from_model_grads(g: &ModelGrads, n_configs: usize) -> Self {
        Self::from_model_grads_owned(g.clone(), n_configs)
    }

    /// As [`Self::from_model_grads`], reusing the per-Gaussian buffers.
    pub fn from_model_grads_owned(g: ModelGrads, n_configs: usize) -> Self {
        let ns = g.screw_dir.len();
        assert!(
            g.config < n_configs,
            "configuration {} out of range",
            g.config
        );
        assert_eq!(g.angles_raw.len(), ns, "angle gradients per screw");
        let mut angles_raw = vec![0.0; n_configs * ns];
        angles_raw[g.config * ns..(g.config + 1) * ns].copy_from_slice(&g.angles_raw);
        let mut configs = vec![false; n_configs];
        configs[g.config] = true;
        Self {
            means: g.means,
            quats: g.quats,
            log_scales: g.log_scales,
            opacity_logits: g.opacity_logits,
            sh: g.sh,
            part_logits: g.part_logits,
            screw_dir: g.screw_dir,
            screw_point: g.screw_point,
            gamma_logits: g.gamma_logits,
            angles_raw,
            configs,
        }
    }

    /// Adds the gradients of one more render.
    pub fn add_model_grads(&mut self, g: &ModelGrads) {
        let ns = self.gamma_logits.len();
        assert!(g.config < self.configs.len(), "configuration out of range");
        assert_eq!(g.angles_raw.len(), ns, "angle gradients per screw");
        self.add_gaussian_parts(
            &g.means,
            &g.quats,
            &g.log_scales,
            &g.opacity_logits,
            &g.sh,
            &g.part_logits,
        );
        self.add_screw_parts(&g.screw_dir, &g.screw_point, &g.gamma_logits);
        for (d, s) in self.angles_raw[g.config * ns..(g.config + 1) * ns]
            .iter_mut()
            .zip(&g.angles_raw)
        {
            *d += s;
        }
        self.configs[g.config] = true;
    }

    /// Adds a gradient on the confidence logits, such as the parsimony
    /// term's from [`screwsplat_model::parsimony`].
    pub fn add_gamma(&mut self, grad: &[f32]) {
        assert_eq!(grad.len(), self.gamma_logits.len(), "one value per screw");
        for (d, s) in self.gamma_logits.iter_mut().zip(grad) {
            *d += s;
        }
    }

    /// Name of the first tensor holding a NaN or infinity, if any.
    pub fn first_non_finite(&self) -> Option<&'static str> {
        let bad32 = |v: &[f32]| {
            v.par_chunks(CHUNK)
                .any(|c| !c.iter().fold(true, |ok, x| ok & x.is_finite()))
        };
        let bad64 = |v: &[f64]| v.iter().any(|x| !x.is_finite());
        [
            ("means", bad32(self.means.as_flattened())),
            ("quats", bad32(self.quats.as_flattened())),
            ("log_scales", bad32(self.log_scales.as_flattened())),
            ("opacity_logits", bad32(&self.opacity_logits)),
            ("sh", bad32(&self.sh)),
            ("part_logits", bad32(&self.part_logits)),
            ("screw_dir", bad64(self.screw_dir.as_flattened())),
            ("screw_point", bad64(self.screw_point.as_flattened())),
            ("gamma_logits", bad32(&self.gamma_logits)),
            ("angles_raw", bad32(&self.angles_raw)),
        ]
        .into_iter()
        .find_map(|(name, bad)| bad.then_some(name))
    }

    fn add_gaussian_parts(
        &mut self,
        means: &[[f32; 3]],
        quats: &[[f32; 4]],
        log_scales: &[[f32; 3]],
        opacity: &[f32],
        sh: &[f32],
        parts: &[f32],
    ) {
        add_into(self.means.as_flattened_mut(), means.as_flattened());
        add_into(self.quats.as_flattened_mut(), quats.as_flattened());
        add_into(
            self.log_scales.as_flattened_mut(),
            log_scales.as_flattened(),
        );
        add_into(&mut self.opacity_logits, opacity);
        add_into(&mut self.sh, sh);
        add_into(&mut self.part_logits, parts);
    }

    fn add_screw_parts(&mut self, dir: &[[f64; 3]], point: &[[f64; 3]], gamma: &[f32]) {
        assert!(
            dir.len() == self.screw_dir.len()
                && point.len() == self.screw_point.len()
                && gamma.len() == self.gamma_logits.len(),
            "gradient shapes differ"
        );
        for (d, s) in self.screw_dir.iter_mut().zip(dir) {
            (0..3).for_each(|a| d[a] += s[a]);
        }
        for (d, s) in self.screw_point.iter_mut().zip(point) {
            (0..3).for_each(|a| d[a] += s[a]);
        }
        for (d, s) in self.gamma_logits.iter_mut().zip(gamma) {
            *d += s;
        }
    }

    /// Panics unless the gradients are shaped like `model`.
    pub(crate) fn assert_shape(&self, model: &Model) {
        let g = &model.gaussians;
        let n = g.len();
        let ns = model.screws.len();
        let k = model.n_configs();
        assert!(
            self.means.len() == n
                && self.quats.len() == n
                && self.log_scales.len() == n
                && self.opacity_logits.len() == n
                && self.sh.len() == g.sh.len()
                && self.part_logits.len() == g.part_logits.len(),
            "Gaussian gradients are not shaped like the model ({n} Gaussians)"
        );
        assert!(
            self.screw_dir.len() == ns
                && self.screw_point.len() == ns
                && self.gamma_logits.len() == ns
                && self.angles_raw.len() == k * ns
                && self.configs.len() == k,
            "screw or angle gradients are not shaped like the model"
        );
    }
}

impl AddAssign<&Grads> for Grads {
    fn add_assign(&mut self, rhs: &Grads) {
        self.add_gaussian_parts(
            &rhs.means,
            &rhs.quats,
            &rhs.log_scales,
            &rhs.opacity_logits,
            &rhs.sh,
            &rhs.part_logits,
        );
        self.add_screw_parts(&rhs.screw_dir, &rhs.screw_point, &rhs.gamma_logits);
        add_into(&mut self.angles_raw, &rhs.angles_raw);
        assert_eq!(self.configs.len(), rhs.configs.len(), "configuration count");
        for (d, s) in self.configs.iter_mut().zip(&rhs.configs) {
            *d |= s;
        }
    }
}

/// A small model and gradients shaped like it, for the optimiser's tests.
#[cfg(test)]
pub(crate) mod fixtures {
    use super::Grads;
    use screwsplat_math::{JointKind, Screw};
    use screwsplat_model::{JointAngles, Model, PartGaussians, ScrewPrimitive, Screws};

    /// A small model: `n` Gaussians, one revolute and one prismatic screw,
    /// `k` configurations, SH degree 1 storage.
    pub(crate) fn model(n: usize, k: usize) -> Model {
        let screws = Screws {
            items: vec![
                ScrewPrimitive::new(
                    Screw {
                        kind: JointKind::Revolute,
                        w: glam::DVec3::Z,
                        v: glam::DVec3::new(0.1, 0.0, 0.0),
                    },
                    0.9,
                ),
                ScrewPrimitive::new(Screw::prismatic(glam::DVec3::X), 0.9),
            ],
        };
        let mut g = PartGaussians::empty(4, 3);
        for i in 0..n {
            let x = i as f32 * 0.1;
            g.push(
                [x, -x, 0.5 * x],
                [1.0, 0.0, 0.0, 0.0],
                [-3.0; 3],
                0.0,
                &[0.1; 12],
                &[0.0; 3],
            );
        }
        Model {
            angles: JointAngles::for_screws(k, &screws),
            gaussians: g,
            screws,
            sh_degree: 0,
            min_confidence: screwsplat_model::ACTIVE_CONFIDENCE,
        }
    }

    /// Gradients with a distinct non-zero value everywhere, for config `c`.
    pub(crate) fn grads(m: &Model, c: usize) -> Grads {
        let mut g = Grads::zeros(m);
        let mut x = 0.01f32;
        let mut next = || {
            x = -(x * 1.3 + 0.007) % 1.0;
            x
        };
        g.means
            .as_flattened_mut()
            .iter_mut()
            .for_each(|v| *v = next());
        g.quats
            .as_flattened_mut()
            .iter_mut()
            .for_each(|v| *v = next());
        g.log_scales
            .as_flattened_mut()
            .iter_mut()
            .for_each(|v| *v = next());
        g.opacity_logits.iter_mut().for_each(|v| *v = next());
        g.sh.iter_mut().for_each(|v| *v = next());
        g.part_logits.iter_mut().for_each(|v| *v = next());
        g.screw_dir
            .as_flattened_mut()
            .iter_mut()
            .for_each(|v| *v = next() as f64);
        g.screw_point
            .as_flattened_mut()
            .iter_mut()
            .for_each(|v| *v = next() as f64);
        g.gamma_logits.iter_mut().for_each(|v| *v = next());
        let ns = m.screws.len();
        for j in 0..ns {
            g.angles_raw[c * ns + j] = next();
        }
        g.configs[c] = true;
        g
    }
}

#[cfg(test)]
mod tests {
    use super::fixtures::{grads, model};
    use super::*;

    #[test]
    fn grads_accumulate() {
        let m = model(3, 2);
        let a = grads(&m, 0);
        let b = grads(&m, 1);
        let mut s = a.clone();
        s += &b;
        assert_eq!(s.configs, vec![true, true]);
        assert_eq!(s.means[1][2], a.means[1][2] + b.means[1][2]);
        assert_eq!(s.angles_raw[3], b.angles_raw[3]);
        let mg = ModelGrads {
            means: a.means.clone(),
            quats: a.quats.clone(),
            log_scales: a.log_scales.clone(),
            opacity_logits: a.opacity_logits.clone(),
            sh: a.sh.clone(),
            part_logits: a.part_logits.clone(),
            screw_dir: a.screw_dir.clone(),
            screw_point: a.screw_point.clone(),
            gamma_logits: a.gamma_logits.clone(),
            config: 1,
            angles_raw: vec![0.5, -0.5],
        };
        let mut f = Grads::from_model_grads(&mg, 2);
        assert_eq!(f.configs, vec![false, true]);
        assert_eq!(f.angles_raw, vec![0.0, 0.0, 0.5, -0.5]);
        f.add_model_grads(&mg);
        assert_eq!(f.angles_raw, vec![0.0, 0.0, 1.0, -1.0]);
        assert_eq!(f.sh[5], 2.0 * a.sh[5]);
    }
}
