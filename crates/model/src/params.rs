//! Model parameters: part-aware Gaussians, screw primitives and joint angles,
//! stored raw as the optimiser sees them.

use crate::error::ModelError;
use crate::knn::nearest_neighbour_log_scales;
use glam::DVec3;
use rand::Rng;
use screwsplat_math::{JointKind, Screw};
use serde::{Deserialize, Serialize};

/// The logistic function.
pub fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

fn sigmoid_f32(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// Half-range of the official bounded joint value: `h = 1.57` (radians)
/// for revolute and `h = 0.3` (scene units) for prismatic joints.
fn half_range(kind: JointKind) -> f64 {
    match kind {
        JointKind::Revolute => 1.57,
        JointKind::Prismatic => 0.3,
    }
}

/// How a joint value is computed from its raw, optimised parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AngleMap {
    /// `theta = (h / 2) x`: unbounded, with the slope the official map has
    /// at 0, so early steps move a joint as the official code does, while a
    /// door may swing a full turn and a slide run any length, and no value
    /// ever loses its gradient.
    #[default]
    Linear,
    /// The official code's `theta = 2 h sigmoid(x) - h` (`h` = 1.57 rad or
    /// 0.3 scene units): no configuration can lie more than 90 degrees (0.3
    /// units) from the reference configuration, and the gradient vanishes
    /// near those bounds.
    Sigmoid,
}

impl AngleMap {
    /// Files written before the map was recorded used the official one.
    pub fn official() -> Self {
        Self::Sigmoid
    }

    /// The joint value of raw parameter `raw` for a joint of `kind`.
    pub fn value(self, kind: JointKind, raw: f32) -> f64 {
        let h = half_range(kind);
        match self {
            Self::Linear => 0.5 * h * raw as f64,
            Self::Sigmoid => 2.0 * h * sigmoid(raw as f64) - h,
        }
    }

    /// `d value / d raw`.
    pub fn derivative(self, kind: JointKind, raw: f32) -> f64 {
        let h = half_range(kind);
        match self {
            Self::Linear => 0.5 * h,
            Self::Sigmoid => {
                let s = sigmoid(raw as f64);
                2.0 * h * s * (1.0 - s)
            }
        }
    }

    /// The raw parameter giving `value`; values outside the open range of
    /// [`AngleMap::Sigmoid`] are clamped just inside it.
    pub fn raw(self, kind: JointKind, value: f64) -> f32 {
        let h = half_range(kind);
        match self {
            Self::Linear => (2.0 * value / h) as f32,
            Self::Sigmoid => {
                // 1e-6 keeps the raw value finite (|x| < 14) and f32-representable.
                let s = ((value + h) / (2.0 * h)).clamp(1e-6, 1.0 - 1e-6);
                (s / (1.0 - s)).ln() as f32
            }
        }
    }

    /// The interval joint values of `kind` live in.
    pub fn bounds(self, kind: JointKind) -> (f64, f64) {
        match self {
            Self::Linear => (f64::NEG_INFINITY, f64::INFINITY),
            Self::Sigmoid => {
                let h = half_range(kind);
                (-h, h)
            }
        }
    }
}

impl std::fmt::Display for AngleMap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Linear => "linear",
            Self::Sigmoid => "sigmoid",
        })
    }
}

impl std::str::FromStr for AngleMap {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "linear" => Ok(Self::Linear),
            "sigmoid" => Ok(Self::Sigmoid),
            other => Err(format!(
                "unknown joint-value map '{other}' (expected linear or sigmoid)"
            )),
        }
    }
}

/// Part-aware Gaussians in structure-of-arrays layout (f32).
///
/// Each Gaussian carries the 3DGS parameters in the layout of
/// [`screwsplat_render::Gaussians`] plus `n_parts = n_screws + 1` part
/// logits; their softmax is the part probability `m_i` (part 0 is the static
/// base, part `j + 1` the part moved by screw `j`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PartGaussians {
    /// Centres in the canonical (rest) configuration.
    pub means: Vec<[f32; 3]>,
    /// Rotations as `(w, x, y, z)` quaternions, not necessarily unit.
    pub quats: Vec<[f32; 4]>,
    /// Log standard deviations along the local axes.
    pub log_scales: Vec<[f32; 3]>,
    /// Opacity before the sigmoid.
    pub opacity_logits: Vec<f32>,
    /// SH coefficients, `[gaussian][coefficient][channel]`.
    pub sh: Vec<f32>,
    /// Stored SH coefficients per channel (1, 4, 9 or 16).
    pub sh_coeffs: usize,
    /// Part logits, `[gaussian][part]`.
    pub part_logits: Vec<f32>,
    /// Parts per Gaussian (`n_screws + 1`).
    pub n_parts: usize,
}

impl PartGaussians {
    /// An empty set.
    pub fn empty(sh_coeffs: usize, n_parts: usize) -> Self {
        Self {
            sh_coeffs,
            n_parts,
            ..Self::default()
        }
    }

    /// Number of Gaussians.
    pub fn len(&self) -> usize {
        self.means.len()
    }

    /// Whether there are no Gaussians.
    pub fn is_empty(&self) -> bool {
        self.means.is_empty()
    }

    /// Number of screws the part logits refer to.
    pub fn n_screws(&self) -> usize {
        self.n_parts.saturating_sub(1)
    }

    /// Appends one Gaussian; `sh` holds `sh_coeffs * 3` values and
    /// `part_logits` `n_parts` values.
    pub fn push(
        &mut self,
        mean: [f32; 3],
        quat: [f32; 4],
        log_scale: [f32; 3],
        opacity_logit: f32,
        sh: &[f32],
        part_logits: &[f32],
    ) {
        assert_eq!(sh.len(), self.sh_coeffs * 3, "SH coefficient count");
        assert_eq!(part_logits.len(), self.n_parts, "part logit count");
        self.means.push(mean);
        self.quats.push(quat);
        self.log_scales.push(log_scale);
        self.opacity_logits.push(opacity_logit);
        self.sh.extend_from_slice(sh);
        self.part_logits.extend_from_slice(part_logits);
    }

    /// Keeps the Gaussians where `keep` is true, in order.
    ///
    /// # Panics
    /// When `keep` does not hold one flag per Gaussian.
    pub fn retain(&mut self, keep: &[bool]) {
        assert_eq!(keep.len(), self.len(), "one flag per Gaussian");
        fn rows<T: Copy>(v: &mut Vec<T>, keep: &[bool], stride: usize) {
            let mut w = 0;
            for (i, &k) in keep.iter().enumerate() {
                if k {
                    v.copy_within(i * stride..(i + 1) * stride, w * stride);
                    w += 1;
                }
            }
            v.truncate(w * stride);
        }
        rows(&mut self.means, keep, 1);
        rows(&mut self.quats, keep, 1);
        rows(&mut self.log_scales, keep, 1);
        rows(&mut self.opacity_logits, keep, 1);
        rows(&mut self.sh, keep, self.sh_coeffs * 3);
        rows(&mut self.part_logits, keep, self.n_parts);
    }

    /// Part logits of Gaussian `i`.
    pub fn logits(&self, i: usize) -> &[f32] {
        &self.part_logits[i * self.n_parts..(i + 1) * self.n_parts]
    }

    /// Part probabilities `m_i = softmax(logits_i)`.
    pub fn part_probs(&self, i: usize) -> Vec<f32> {
        let mut out = vec![0.0; self.n_parts];
        softmax_into(self.logits(i), &mut out);
        out
    }

    /// Opacity `sigmoid(logit)` of Gaussian `i`.
    pub fn opacity(&self, i: usize) -> f32 {
        sigmoid_f32(self.opacity_logits[i])
    }

    /// Resets every part distribution to uniform (the periodic
    /// re-initialisation of the paper).
    pub fn reset_part_logits(&mut self) {
        self.part_logits.fill(0.0);
    }

    /// Random initialisation of the official code: `n` Gaussians with
    /// positions uniform in `[-0.5, 0.5]^3`; see [`Self::init_random_in`].
    pub fn init_random<R: Rng + ?Sized>(
        n: usize,
        rng: &mut R,
        sh_coeffs: usize,
        n_parts: usize,
    ) -> Self {
        Self::init_random_in(n, 0.5, rng, sh_coeffs, n_parts)
    }

    /// Random initialisation with positions uniform in
    /// `[-half_extent, half_extent]^3`, as 3DGS initialises synthetic scenes:
    /// opacity 0.1, isotropic scales from the nearest-neighbour distances
    /// ([`nearest_neighbour_log_scales`]), identity rotations, SH DC uniform
    /// in `[0, 1/255)` (3DGS's near-grey random colours), higher SH bands 0
    /// and uniform part probabilities (logits 0).
    pub fn init_random_in<R: Rng + ?Sized>(
        n: usize,
        half_extent: f32,
        rng: &mut R,
        sh_coeffs: usize,
        n_parts: usize,
    ) -> Self {
        assert!(n_parts >= 1, "at least the base part is needed");
        let e = half_extent;
        let means: Vec<[f32; 3]> = (0..n)
            .map(|_| [0, 1, 2].map(|_| rng.random_range(-e..=e)))
            .collect();
        let log_scales = nearest_neighbour_log_scales(&means)
            .into_iter()
            .map(|s| [s; 3])
            .collect();
        let mut sh = vec![0.0f32; n * sh_coeffs * 3];
        for dc in sh.chunks_exact_mut(sh_coeffs * 3) {
            for c in &mut dc[..3] {
                *c = rng.random_range(0.0..1.0 / 255.0);
            }
        }
        Self {
            means,
            quats: vec![[1.0, 0.0, 0.0, 0.0]; n],
            log_scales,
            opacity_logits: vec![(0.1f32 / 0.9).ln(); n],
            sh,
            sh_coeffs,
            part_logits: vec![0.0; n * n_parts],
            n_parts,
        }
    }

    /// Checks shapes and finiteness.
    pub fn validate(&self) -> Result<(), ModelError> {
        let n = self.len();
        let len = |tensor, expected, got| {
            if expected == got {
                Ok(())
            } else {
                Err(ModelError::LengthMismatch {
                    tensor,
                    expected,
                    got,
                })
            }
        };
        len("quats", n, self.quats.len())?;
        len("log_scales", n, self.log_scales.len())?;
        len("opacity_logits", n, self.opacity_logits.len())?;
        if ![1, 4, 9, 16].contains(&self.sh_coeffs) {
            return Err(ModelError::InvalidSh(format!(
                "sh_coeffs must be 1, 4, 9 or 16, not {}",
                self.sh_coeffs
            )));
        }
        len("sh", n * self.sh_coeffs * 3, self.sh.len())?;
        if self.n_parts == 0 {
            return Err(ModelError::PartCount {
                n_parts: 0,
                expected: 0,
                got: 0,
            });
        }
        len("part_logits", n * self.n_parts, self.part_logits.len())?;
        let bad = |tensor, per: usize, idx: Option<usize>| match idx {
            Some(i) => Err(ModelError::NonFinite {
                tensor,
                index: i / per,
            }),
            None => Ok(()),
        };
        bad(
            "means",
            3,
            self.means
                .as_flattened()
                .iter()
                .position(|x| !x.is_finite()),
        )?;
        bad(
            "quats",
            4,
            self.quats
                .as_flattened()
                .iter()
                .position(|x| !x.is_finite()),
        )?;
        bad(
            "log_scales",
            3,
            self.log_scales
                .as_flattened()
                .iter()
                .position(|x| !x.is_finite()),
        )?;
        bad(
            "opacity_logits",
            1,
            self.opacity_logits.iter().position(|x| !x.is_finite()),
        )?;
        bad(
            "sh",
            self.sh_coeffs * 3,
            self.sh.iter().position(|x| !x.is_finite()),
        )?;
        bad(
            "part_logits",
            self.n_parts,
            self.part_logits.iter().position(|x| !x.is_finite()),
        )
    }
}

/// Numerically stable softmax of `logits` into `out`.
pub(crate) fn softmax_into(logits: &[f32], out: &mut [f32]) {
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let mut sum = 0.0;
    for (o, &l) in out.iter_mut().zip(logits) {
        *o = (l - max).exp();
        sum += *o;
    }
    let inv = 1.0 / sum;
    for o in out.iter_mut() {
        *o *= inv;
    }
}

/// One screw primitive `A_j = (S_j, gamma_j)`.
///
/// The axis is kept as the raw parameters of the official code
/// (`screw_from_vector`), which are optimised as they are and never
/// re-normalised: [`Self::screw`] maps them to a unit screw in every forward
/// pass, so the gradient follows that map (see
/// [`crate::replicate::backward`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ScrewPrimitive {
    /// Revolute or prismatic.
    pub kind: JointKind,
    /// Raw axis direction `x`, not normalised (the axis is `x / |x|`); never
    /// zero.
    pub dir: [f64; 3],
    /// Raw point `q` on a revolute axis, not necessarily the nearest one to
    /// anything. Unused for prismatic screws, where it stays zero.
    pub point: [f64; 3],
    /// Confidence before the sigmoid.
    pub gamma_logit: f32,
    /// Confidence fixed at 1 and not optimised (the ScrewSpawn ablation);
    /// such a screw is also left out of the parsimony term.
    pub fixed_confidence: bool,
}

impl ScrewPrimitive {
    /// A learnable primitive from a screw, with confidence `gamma` in (0, 1):
    /// the direction is the screw's and, for revolute screws, the point the
    /// one on the axis nearest the origin.
    pub fn new(screw: Screw, gamma: f32) -> Self {
        let g = gamma.clamp(1e-6, 1.0 - 1e-6);
        let point = match screw.kind {
            JointKind::Revolute => screw.point_nearest(DVec3::ZERO),
            JointKind::Prismatic => DVec3::ZERO,
        };
        Self {
            kind: screw.kind,
            dir: screw.direction().to_array(),
            point: point.to_array(),
            gamma_logit: (g / (1.0 - g)).ln(),
            fixed_confidence: false,
        }
    }

    /// A primitive whose confidence is fixed at 1 (ScrewSpawn).
    pub fn fixed(screw: Screw) -> Self {
        Self::new(screw, 0.5).with_fixed_confidence()
    }

    /// The same axis parameters with the confidence fixed at 1.
    pub fn with_fixed_confidence(self) -> Self {
        Self {
            fixed_confidence: true,
            gamma_logit: 0.0,
            ..self
        }
    }

    /// The unit screw of the raw parameters, as the official
    /// `screw_from_vector`: revolute `w = x / |x|`, `v = -w x q`; prismatic
    /// `w = 0`, `v = x / |x|`. A zero direction (which the optimiser never
    /// produces) falls back to `z` so the result is always a valid screw.
    pub fn screw(&self) -> Screw {
        let d = DVec3::from_array(self.dir)
            .try_normalize()
            .unwrap_or(DVec3::Z);
        match self.kind {
            JointKind::Revolute => Screw {
                kind: self.kind,
                w: d,
                v: -d.cross(DVec3::from_array(self.point)),
            },
            JointKind::Prismatic => Screw {
                kind: self.kind,
                w: DVec3::ZERO,
                v: d,
            },
        }
    }

    /// The gradient with respect to the raw `(dir, point)` from the gradient
    /// `(d_w, d_v)` with respect to the unit screw of [`Self::screw`], by the
    /// chain rule through that map. Revolute (`w = x/|x|`, `v = q x w`):
    /// `dL/dq = w x d_v`, `dL/dx = (I - w w^T)(d_w + d_v x q) / |x|`.
    /// Prismatic (`v = x/|x|`): `dL/dx = (I - v v^T) d_v / |x|`, `dL/dq = 0`.
    /// Zero for a zero direction, where the map is constant.
    pub fn raw_gradient(&self, d_w: DVec3, d_v: DVec3) -> ([f64; 3], [f64; 3]) {
        let x = DVec3::from_array(self.dir);
        let len = x.length();
        if len == 0.0 || !len.is_finite() {
            return ([0.0; 3], [0.0; 3]);
        }
        let u = x / len;
        // Only the component of a gradient orthogonal to the unit vector
        // survives the normalisation.
        let tangent = |g: DVec3| (g - u * u.dot(g)) / len;
        match self.kind {
            JointKind::Revolute => {
                let q = DVec3::from_array(self.point);
                let d_x = tangent(d_w + d_v.cross(q));
                (d_x.to_array(), u.cross(d_v).to_array())
            }
            JointKind::Prismatic => (tangent(d_v).to_array(), [0.0; 3]),
        }
    }

    /// Confidence `gamma = sigmoid(gamma_logit)`, or 1 when fixed.
    pub fn gamma(&self) -> f32 {
        if self.fixed_confidence {
            1.0
        } else {
            sigmoid_f32(self.gamma_logit)
        }
    }

    /// `d gamma / d gamma_logit` (0 when fixed).
    pub fn gamma_derivative(&self) -> f32 {
        if self.fixed_confidence {
            0.0
        } else {
            let g = sigmoid_f32(self.gamma_logit);
            g * (1.0 - g)
        }
    }
}

/// The screw primitives of a model.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Screws {
    /// One entry per screw; screw `j` moves part `j + 1`.
    pub items: Vec<ScrewPrimitive>,
}

impl Screws {
    /// Random initialisation of the paper (Appendix B.2): `n_revolute`
    /// revolute then `n_prismatic` prismatic screws. For each, `[x, q]` is
    /// drawn uniformly from `[-0.5, 0.5]^6`; revolute screws keep
    /// `dir = x`, `point = q` (so `w = x/|x|`, `v = -w x q`), prismatic ones
    /// `dir = q` (`v = q/|q|`) and a zero point; confidence 0.9. The raw
    /// draws are kept unnormalised, as in the official code.
    pub fn init<R: Rng + ?Sized>(n_revolute: usize, n_prismatic: usize, rng: &mut R) -> Self {
        let mut items = Vec::with_capacity(n_revolute + n_prismatic);
        for j in 0..n_revolute + n_prismatic {
            let mut draw = || [0, 1, 2].map(|_| rng.random_range(-0.5..=0.5));
            let x = draw();
            let q = draw();
            let (kind, dir, point) = if j < n_revolute {
                (JointKind::Revolute, x, q)
            } else {
                (JointKind::Prismatic, q, [0.0; 3])
            };
            let g = 0.9f32;
            items.push(ScrewPrimitive {
                kind,
                dir,
                point,
                gamma_logit: (g / (1.0 - g)).ln(),
                fixed_confidence: false,
            });
        }
        Self { items }
    }

    /// Number of screws.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// Whether there are no screws.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Kind of every screw, in order.
    pub fn kinds(&self) -> Vec<JointKind> {
        self.items.iter().map(|s| s.kind).collect()
    }

    /// The unit screw of primitive `j` ([`ScrewPrimitive::screw`]).
    pub fn screw(&self, j: usize) -> Screw {
        self.items[j].screw()
    }

    /// Confidence of screw `j`.
    pub fn gamma(&self, j: usize) -> f32 {
        self.items[j].gamma()
    }

    /// Sets every learnable confidence to at least `gamma` (the periodic
    /// re-initialisation uses 0.9).
    pub fn raise_confidence(&mut self, gamma: f32) {
        let g = gamma.clamp(1e-6, 1.0 - 1e-6);
        let logit = (g / (1.0 - g)).ln();
        for s in &mut self.items {
            s.gamma_logit = s.gamma_logit.max(logit);
        }
    }

    /// Checks finiteness and that every direction is non-zero.
    pub fn validate(&self) -> Result<(), ModelError> {
        for (j, s) in self.items.iter().enumerate() {
            if !(s.dir.iter().chain(&s.point).all(|x| x.is_finite()) && s.gamma_logit.is_finite()) {
                return Err(ModelError::NonFinite {
                    tensor: "screws",
                    index: j,
                });
            }
            if DVec3::from_array(s.dir).length_squared() == 0.0 {
                return Err(ModelError::DegenerateScrew { index: j });
            }
        }
        Ok(())
    }
}

/// Joint angles `theta_kj`, stored raw `[config][screw]` and mapped to
/// values by an [`AngleMap`].
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct JointAngles {
    /// Raw values, `[config][screw]`.
    pub raw: Vec<f32>,
    kinds: Vec<JointKind>,
    n_configs: usize,
    #[serde(default = "AngleMap::official")]
    map: AngleMap,
}

impl JointAngles {
    /// All angles 0 (raw 0) for `n_configs` configurations of screws of the
    /// given kinds, with the default (linear) map.
    pub fn new(n_configs: usize, kinds: &[JointKind]) -> Self {
        Self::with_map(n_configs, kinds, AngleMap::default())
    }

    /// All angles 0 with the given map.
    pub fn with_map(n_configs: usize, kinds: &[JointKind], map: AngleMap) -> Self {
        Self {
            raw: vec![0.0; n_configs * kinds.len()],
            kinds: kinds.to_vec(),
            n_configs,
            map,
        }
    }

    /// The map from raw parameters to values.
    pub fn map(&self) -> AngleMap {
        self.map
    }

    /// Changes the map, keeping every value (clamped into the new map's
    /// range).
    pub fn set_map(&mut self, map: AngleMap) {
        for k in 0..self.n_configs {
            for j in 0..self.kinds.len() {
                let v = self.angle(k, j);
                let i = self.index(k, j);
                self.raw[i] = map.raw(self.kinds[j], v);
            }
        }
        self.map = map;
    }

    /// All angles 0 for the screws of `screws`.
    pub fn for_screws(n_configs: usize, screws: &Screws) -> Self {
        Self::new(n_configs, &screws.kinds())
    }

    /// Number of configurations.
    pub fn n_configs(&self) -> usize {
        self.n_configs
    }

    /// Number of screws.
    pub fn n_screws(&self) -> usize {
        self.kinds.len()
    }

    /// Kind of every screw, in order.
    pub fn kinds(&self) -> &[JointKind] {
        &self.kinds
    }

    fn index(&self, k: usize, j: usize) -> usize {
        assert!(
            k < self.n_configs && j < self.kinds.len(),
            "angle ({k}, {j}) out of range"
        );
        k * self.kinds.len() + j
    }

    /// Raw value of angle `(k, j)`.
    pub fn raw(&self, k: usize, j: usize) -> f32 {
        self.raw[self.index(k, j)]
    }

    /// Angle of screw `j` in configuration `k` (radians or scene units).
    pub fn angle(&self, k: usize, j: usize) -> f64 {
        self.map.value(self.kinds[j], self.raw(k, j))
    }

    /// `d angle(k, j) / d raw(k, j)`.
    pub fn angle_derivative(&self, k: usize, j: usize) -> f64 {
        self.map.derivative(self.kinds[j], self.raw(k, j))
    }

    /// Sets angle `(k, j)` by inverting the map (see [`AngleMap::raw`]).
    pub fn set_angle(&mut self, k: usize, j: usize, value: f64) {
        let i = self.index(k, j);
        self.raw[i] = self.map.raw(self.kinds[j], value);
    }

    /// Checks that the angles belong to `screws` and are finite.
    pub fn validate(&self, screws: &Screws) -> Result<(), ModelError> {
        if self.kinds != screws.kinds() {
            return Err(ModelError::AngleMismatch(format!(
                "angles for {:?}, screws {:?}",
                self.kinds,
                screws.kinds()
            )));
        }
        if self.raw.len() != self.n_configs * self.kinds.len() {
            return Err(ModelError::LengthMismatch {
                tensor: "joint angles",
                expected: self.n_configs * self.kinds.len(),
                got: self.raw.len(),
            });
        }
        if let Some(i) = self.raw.iter().position(|x| !x.is_finite()) {
            return Err(ModelError::NonFinite {
                tensor: "joint angles",
                index: i / self.kinds.len().max(1),
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn angles_start_at_zero_and_invert() {
        let kinds = [JointKind::Revolute, JointKind::Prismatic];
        for map in [AngleMap::Linear, AngleMap::Sigmoid] {
            let mut a = JointAngles::with_map(3, &kinds, map);
            for k in 0..3 {
                for j in 0..2 {
                    assert_eq!(a.angle(k, j), 0.0);
                }
            }
            a.set_angle(1, 0, 0.7);
            a.set_angle(2, 1, -0.21);
            assert!((a.angle(1, 0) - 0.7).abs() < 1e-6);
            assert!((a.angle(2, 1) + 0.21).abs() < 1e-6);
            // Derivative against central differences, at 0 and away from it.
            for (k, j) in [(0, 0), (0, 1), (1, 0), (2, 1)] {
                let h = 1e-3f32;
                let mut p = a.clone();
                let mut m = a.clone();
                let i = k * 2 + j;
                p.raw[i] += h;
                m.raw[i] -= h;
                let fd = (p.angle(k, j) - m.angle(k, j)) / (p.raw[i] - m.raw[i]) as f64;
                assert!((fd - a.angle_derivative(k, j)).abs() < 1e-5, "{map:?}");
            }
        }
        // Both maps have the official slope at 0: h / 2.
        for (kind, h) in [(JointKind::Revolute, 1.57), (JointKind::Prismatic, 0.3)] {
            for map in [AngleMap::Linear, AngleMap::Sigmoid] {
                assert!((map.derivative(kind, 0.0) - 0.5 * h).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn only_the_official_map_is_bounded() {
        let kinds = [JointKind::Revolute, JointKind::Prismatic];
        let mut a = JointAngles::with_map(1, &kinds, AngleMap::Sigmoid);
        a.set_angle(0, 0, 5.0);
        assert!(a.angle(0, 0) < 1.57 && a.angle(0, 0) > 1.569);
        assert!(a.raw(0, 0).is_finite());
        assert_eq!(AngleMap::Sigmoid.bounds(JointKind::Prismatic), (-0.3, 0.3));
        // A lid opened 177 degrees and a 0.45-unit slide are representable,
        // and keep their full gradient.
        let mut b = JointAngles::new(1, &kinds);
        b.set_angle(0, 0, 3.09);
        b.set_angle(0, 1, -0.45);
        assert!((b.angle(0, 0) - 3.09).abs() < 1e-6);
        assert!((b.angle(0, 1) + 0.45).abs() < 1e-6);
        assert_eq!(b.angle_derivative(0, 0), 0.5 * 1.57);
        // Changing the map keeps the values.
        b.set_angle(0, 0, 1.2);
        b.set_map(AngleMap::Sigmoid);
        assert!((b.angle(0, 0) - 1.2).abs() < 1e-6);
        assert!(
            (b.angle(0, 1) + 0.3).abs() < 1e-5,
            "clamped into the official range"
        );
        assert_eq!(b.map(), AngleMap::Sigmoid);
        for map in [AngleMap::Linear, AngleMap::Sigmoid] {
            assert_eq!(map.to_string().parse::<AngleMap>(), Ok(map));
        }
        assert!("tanh".parse::<AngleMap>().is_err());
    }

    #[test]
    fn files_without_a_map_read_as_the_official_one() {
        let a = JointAngles::new(2, &[JointKind::Revolute]);
        let mut v = serde_json::to_value(&a).unwrap();
        assert_eq!(v["map"], "linear");
        v.as_object_mut().unwrap().remove("map");
        let back: JointAngles = serde_json::from_value(v).unwrap();
        assert_eq!(back.map(), AngleMap::Sigmoid);
    }

    #[test]
    fn screw_init_follows_the_paper() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let s = Screws::init(8, 8, &mut rng);
        assert_eq!(s.len(), 16);
        for (j, p) in s.items.iter().enumerate() {
            let sc = p.screw();
            assert!((p.gamma() - 0.9).abs() < 1e-6);
            assert!(p.dir.iter().chain(&p.point).all(|x| x.abs() <= 0.5));
            let x = DVec3::from_array(p.dir);
            if j < 8 {
                assert_eq!(p.kind, JointKind::Revolute);
                assert!((sc.w.length() - 1.0).abs() < 1e-12);
                assert!(sc.w.dot(sc.v).abs() < 1e-12);
                assert!(sc.w.abs_diff_eq(x / x.length(), 1e-15));
                assert!(sc.v.abs_diff_eq(-sc.w.cross(DVec3::from_array(p.point)), 1e-15));
                // The axis passes through q, inside the sampling cube.
                let q = sc.point_nearest(DVec3::from_array(p.point));
                assert!(q.abs_diff_eq(DVec3::from_array(p.point), 1e-12));
            } else {
                assert_eq!(p.kind, JointKind::Prismatic);
                assert_eq!(p.point, [0.0; 3]);
                assert_eq!(sc.w, DVec3::ZERO);
                assert!(sc.v.abs_diff_eq(x / x.length(), 1e-15));
            }
        }
        // The draws are kept raw, not projected onto the unit sphere.
        assert!(
            s.items
                .iter()
                .all(|p| (DVec3::from_array(p.dir).length() - 1.0).abs() > 1e-9)
        );
        s.validate().unwrap();
    }

    #[test]
    fn primitive_from_a_screw_gives_it_back() {
        let r = Screw::revolute(DVec3::new(0.3, -0.5, 0.8), DVec3::new(0.1, 0.2, -0.3));
        let p = ScrewPrimitive::new(r, 0.7);
        let back = p.screw();
        assert!(back.w.abs_diff_eq(r.w, 1e-15) && back.v.abs_diff_eq(r.v, 1e-15));
        // The stored point is the axis point nearest the origin.
        assert!(DVec3::from_array(p.point).abs_diff_eq(r.point_nearest(DVec3::ZERO), 1e-15));
        let t = Screw::prismatic(DVec3::new(0.0, 2.0, 1.0));
        let p = ScrewPrimitive::new(t, 0.7);
        assert_eq!(p.point, [0.0; 3]);
        assert!(p.screw().v.abs_diff_eq(t.v, 1e-15) && p.screw().w == DVec3::ZERO);
        // Scaling the raw direction changes nothing.
        let mut scaled = ScrewPrimitive::new(r, 0.7);
        scaled.dir = scaled.dir.map(|x| 3.5 * x);
        let s = scaled.screw();
        assert!(s.w.abs_diff_eq(r.w, 1e-15) && s.v.abs_diff_eq(r.v, 1e-15));
        // A zero direction is rejected.
        let bad = Screws {
            items: vec![ScrewPrimitive {
                dir: [0.0; 3],
                ..scaled
            }],
        };
        assert_eq!(
            bad.validate(),
            Err(ModelError::DegenerateScrew { index: 0 })
        );
    }

    #[test]
    fn gaussian_init() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let g = PartGaussians::init_random(2000, &mut rng, 16, 17);
        g.validate().unwrap();
        assert_eq!(g.len(), 2000);
        assert!(g.means.iter().flatten().all(|x| x.abs() <= 0.5));
        assert!((g.opacity(0) - 0.1).abs() < 1e-6);
        let m = g.part_probs(5);
        assert!(m.iter().all(|&p| (p - 1.0 / 17.0).abs() < 1e-7));
        // 2000 points in a unit cube: neighbours about 0.06 apart.
        let s = (g.log_scales.iter().map(|s| s[0]).sum::<f32>() / 2000.0).exp();
        assert!(s > 0.03 && s < 0.12, "{s}");
        assert!(g.sh.chunks(48).all(|c| c[3..].iter().all(|&x| x == 0.0)));
    }

    #[test]
    fn fixed_confidence() {
        let p = ScrewPrimitive::fixed(Screw::prismatic(DVec3::X));
        assert_eq!(p.gamma(), 1.0);
        assert_eq!(p.gamma_derivative(), 0.0);
    }
}
