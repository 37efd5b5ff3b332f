//! Replication of part-aware Gaussians into renderable Gaussians for one
//! configuration (paper Section 4.1, Eq. 5), and its backward pass.
//!
//! # Conventions
//! - **Order.** Replicas are interleaved per Gaussian: all kept copies of
//!   Gaussian 0 in part order (base, then screw 0, 1, ...), then those of
//!   Gaussian 1, and so on. The copies of one Gaussian are therefore
//!   contiguous, which lets the backward pass gather per Gaussian without
//!   scattering. The order depends only on the inputs.
//! - **Pruned copies.** Only screws with `gamma > active_gamma` are
//!   replicated (paper B.2), and a copy whose effective opacity
//!   `sigmoid(o_i) * scale` is below `min_alpha` is left out: the rasterizer
//!   would skip it at every pixel, so it has neither an image nor a gradient.
//! - **Motion.** Screw `j` moves its copies by `(R_j, t_j) = exp([S_j]
//!   theta_kj)` (computed once per screw in f64 by [`Screw::exp`], applied in
//!   f32): `mu' = R_j mu + t_j`, `q' = q_Rj ⊗ q_i` (Hamilton product,
//!   `(w, x, y, z)`). The rotation's quaternion is the closed form
//!   `q_R = (cos(theta/2), sin(theta/2) w)` for revolute screws and the
//!   identity for prismatic ones. Both take the unit screw
//!   [`crate::ScrewPrimitive::screw`] maps the raw `(dir, point)` to; the
//!   backward pass differentiates them with respect to `(w, v)`, like
//!   [`Screw::jacobian`], then carries that gradient through the map to the
//!   raw parameters ([`crate::ScrewPrimitive::raw_gradient`]).
//! - **Opacity.** The base copy carries `opacity_scale = m_i0`, the copy of
//!   screw `j` carries `gamma_j m_i(j+1)`; the logit is shared.
//! - **Colour.** Copies moved by a revolute screw carry `sh_frame = R_j` so
//!   view-dependent colour turns with the part; the SH frame is not
//!   differentiated (the rasterizer gives it no gradient), so with SH degree
//!   above 0 the screw and angle gradients ignore how view-dependent colour
//!   changes with the rotation. Only the active SH coefficients
//!   (`(sh_degree + 1)^2`) are copied.
//! - **Determinism.** Both passes work on fixed chunks of Gaussians and the
//!   backward pass reduces the per-chunk screw sums in chunk order, so
//!   results are bit-identical whatever the thread count.

use crate::params::{JointAngles, PartGaussians, Screws, softmax_into};
use glam::{DMat3, DVec3};
use rayon::prelude::*;
use screwsplat_math::{JointKind, Screw};
use screwsplat_render::{Gaussians, Gradients, Labels, sh_coeffs_for_degree};

/// Gaussians per parallel work item; fixed so that reductions are
/// reproducible.
const CHUNK: usize = 1024;

/// SH floats of one Gaussian at degree 3 (16 coefficients, RGB).
const MAX_SH_FLOATS: usize = 48;

/// Row-major identity, the SH frame of copies that do not rotate.
const IDENTITY9: [f32; 9] = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];

/// Screws with a confidence above this are rendered and reported (the
/// paper's 0.1): the default of `fit --min-confidence` and of everything
/// that renders a fitted model.
pub const ACTIVE_CONFIDENCE: f32 = 0.1;

/// Settings of [`replicate`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplicateOptions {
    /// Only screws with a confidence above this are replicated (paper: 0.1).
    pub active_gamma: f32,
    /// Copies whose effective opacity `sigmoid(o) * scale` is below this are
    /// dropped; match the rasterizer's `alpha_min` (1/255, or 0 for its
    /// smooth test configuration).
    pub min_alpha: f32,
    /// SH degree to render (0..=3), at most the stored degree.
    pub sh_degree: u32,
}

impl Default for ReplicateOptions {
    /// The paper's thresholds and SH degree 0 (always available).
    fn default() -> Self {
        Self {
            active_gamma: ACTIVE_CONFIDENCE,
            min_alpha: screwsplat_render::ALPHA_MIN,
            sh_degree: 0,
        }
    }
}

/// Where every replicated Gaussian came from.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ReplicaMap {
    /// Index of the part-aware Gaussian each replica copies.
    pub source: Vec<u32>,
    /// Part of each replica: 0 for the base copy, `j + 1` for the copy moved
    /// by screw `j`.
    pub part: Vec<u16>,
}

/// The motion of one active screw for the configuration replicated.
#[derive(Debug, Clone, Copy)]
struct Motion {
    theta: f64,
    gamma: f32,
    /// Rotation part of `exp([S] theta)`, row-major.
    r: [f32; 9],
    t: [f32; 3],
    /// `q_R` as `(w, x, y, z)`.
    q: [f32; 4],
}

/// What [`replicate`] keeps for [`backward`].
#[derive(Debug, Clone)]
pub struct ReplicaCache {
    config: usize,
    n_gaussians: usize,
    n_parts: usize,
    /// Replicas of Gaussian `i` are `offsets[i]..offsets[i + 1]`.
    offsets: Vec<u32>,
    /// Per screw: its motion when active, `None` when not replicated.
    motions: Vec<Option<Motion>>,
    /// SH coefficients per channel in the replicated set.
    sh_out: usize,
}

impl ReplicaCache {
    /// The configuration replicated.
    pub fn config(&self) -> usize {
        self.config
    }

    /// Replica offsets per Gaussian (`n + 1` entries): the copies of
    /// Gaussian `i` are `offsets[i]..offsets[i + 1]`.
    pub fn offsets(&self) -> &[u32] {
        &self.offsets
    }

    /// Whether screw `j` was replicated (its confidence was above the
    /// threshold).
    pub fn is_active(&self, j: usize) -> bool {
        self.motions[j].is_some()
    }

    /// The angle screw `j` was evaluated at, when active.
    pub fn theta(&self, j: usize) -> Option<f64> {
        self.motions[j].map(|m| m.theta)
    }
}

/// Gradients of a loss with respect to every model parameter, for the
/// configuration of one [`replicate`] call.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ModelGrads {
    /// dL/d(means).
    pub means: Vec<[f32; 3]>,
    /// dL/d(quats).
    pub quats: Vec<[f32; 4]>,
    /// dL/d(log_scales).
    pub log_scales: Vec<[f32; 3]>,
    /// dL/d(opacity_logits).
    pub opacity_logits: Vec<f32>,
    /// dL/d(sh), in the layout of [`PartGaussians::sh`]; coefficients above
    /// the rendered degree get zeros.
    pub sh: Vec<f32>,
    /// dL/d(part_logits), through the softmax and the opacity multipliers.
    pub part_logits: Vec<f32>,
    /// dL/d(dir) per screw (the raw direction of
    /// [`crate::ScrewPrimitive::dir`]).
    pub screw_dir: Vec<[f64; 3]>,
    /// dL/d(point) per screw (the raw axis point; 0 for prismatic screws).
    pub screw_point: Vec<[f64; 3]>,
    /// dL/d(gamma_logit) per screw (0 for fixed confidences).
    pub gamma_logits: Vec<f32>,
    /// The configuration the angle gradients belong to.
    pub config: usize,
    /// dL/d(raw joint angle) of this configuration, per screw.
    pub angles_raw: Vec<f32>,
}

/// Hamilton product `a ⊗ b` of `(w, x, y, z)` quaternions.
#[inline]
fn qmul<T>(a: [T; 4], b: [T; 4]) -> [T; 4]
where
    T: Copy + std::ops::Mul<Output = T> + std::ops::Add<Output = T> + std::ops::Sub<Output = T>,
{
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

#[inline]
fn conj<T: Copy + std::ops::Neg<Output = T>>(q: [T; 4]) -> [T; 4] {
    [q[0], -q[1], -q[2], -q[3]]
}

#[inline]
fn sigmoid32(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// `q_R` of a screw motion; see the module docs.
fn motion_quat(screw: &Screw, theta: f64) -> [f64; 4] {
    match screw.kind {
        JointKind::Prismatic => [1.0, 0.0, 0.0, 0.0],
        JointKind::Revolute => {
            let (s, c) = (0.5 * theta).sin_cos();
            [c, s * screw.w.x, s * screw.w.y, s * screw.w.z]
        }
    }
}

fn motions(
    screws: &Screws,
    angles: &JointAngles,
    config: usize,
    opts: &ReplicateOptions,
) -> Vec<Option<Motion>> {
    (0..screws.len())
        .map(|j| {
            let gamma = screws.gamma(j);
            if gamma <= opts.active_gamma {
                return None;
            }
            let screw = screws.screw(j);
            let theta = angles.angle(config, j);
            let m = screw.exp(theta);
            let r = m.rotation.transpose().to_cols_array().map(|x| x as f32);
            Some(Motion {
                theta,
                gamma,
                r,
                t: m.translation.to_array().map(|x| x as f32),
                q: motion_quat(&screw, theta).map(|x| x as f32),
            })
        })
        .collect()
}

/// Opacity multiplier of part `p` of a Gaussian with probabilities `m`, or
/// `None` when that copy is not made. Shared by both passes of
/// [`replicate`] so they agree bit for bit.
#[inline]
fn replica_scale(
    p: usize,
    m: &[f32],
    opacity: f32,
    motions: &[Option<Motion>],
    min_alpha: f32,
) -> Option<f32> {
    let scale = if p == 0 {
        m[0]
    } else {
        motions[p - 1].as_ref()?.gamma * m[p]
    };
    (opacity * scale >= min_alpha).then_some(scale)
}

fn check_inputs(g: &PartGaussians, screws: &Screws, angles: &JointAngles, config: usize) {
    assert_eq!(
        g.n_parts,
        screws.len() + 1,
        "the Gaussians have {} parts but there are {} screws",
        g.n_parts,
        screws.len()
    );
    assert!(
        g.n_parts <= u16::MAX as usize,
        "too many parts for u16 labels"
    );
    assert_eq!(
        angles.kinds(),
        screws.kinds().as_slice(),
        "joint angles belong to other screws"
    );
    assert!(
        config < angles.n_configs(),
        "configuration {config} out of range"
    );
}

/// One chunk's disjoint view of the replicated tensors.
struct OutChunk<'a> {
    means: &'a mut [[f32; 3]],
    quats: &'a mut [[f32; 4]],
    log_scales: &'a mut [[f32; 3]],
    logits: &'a mut [f32],
    sh: &'a mut [f32],
    scale: &'a mut [f32],
    frame: Option<&'a mut [[f32; 9]]>,
    labels: &'a mut [u16],
    source: &'a mut [u32],
}

/// Splits `v` into consecutive pieces of `lens[c] * stride` elements.
fn split_lens<'a, T>(mut v: &'a mut [T], lens: &[usize], stride: usize) -> Vec<&'a mut [T]> {
    let mut out = Vec::with_capacity(lens.len());
    for &l in lens {
        let (a, b) = v.split_at_mut(l * stride);
        out.push(a);
        v = b;
    }
    out
}

/// Replicates the part-aware Gaussians for configuration `config` (see the
/// module docs for order and conventions). Returns the Gaussians to render
/// (with `opacity_scale`, `labels` with `n_screws + 1` labels, and
/// `sh_frame` when a revolute screw is active), the source of every replica,
/// and the cache [`backward`] needs.
///
/// # Panics
/// When the parts, screws and angles do not belong together, `config` is out
/// of range, or `opts.sh_degree` exceeds the stored SH.
pub fn replicate(
    g: &PartGaussians,
    screws: &Screws,
    angles: &JointAngles,
    config: usize,
    opts: &ReplicateOptions,
) -> (Gaussians, ReplicaMap, ReplicaCache) {
    check_inputs(g, screws, angles, config);
    let sh_out = sh_coeffs_for_degree(opts.sh_degree);
    assert!(
        opts.sh_degree <= 3 && sh_out <= g.sh_coeffs,
        "SH degree {} needs more than the {} stored coefficients",
        opts.sh_degree,
        g.sh_coeffs
    );
    let n = g.len();
    let np = g.n_parts;
    let motions = motions(screws, angles, config, opts);
    let any_rotation = motions
        .iter()
        .zip(&screws.items)
        .any(|(m, s)| m.is_some() && s.kind == JointKind::Revolute);

    // Pass 1: how many copies each Gaussian keeps.
    let mut counts = vec![0u32; n];
    counts
        .par_chunks_mut(CHUNK)
        .enumerate()
        .for_each(|(c, out)| {
            let mut m = vec![0.0f32; np];
            for (k, cnt) in out.iter_mut().enumerate() {
                let i = c * CHUNK + k;
                softmax_into(g.logits(i), &mut m);
                let op = sigmoid32(g.opacity_logits[i]);
                *cnt = (0..np)
                    .filter(|&p| replica_scale(p, &m, op, &motions, opts.min_alpha).is_some())
                    .count() as u32;
            }
        });
    let mut offsets = Vec::with_capacity(n + 1);
    let mut total = 0u64;
    offsets.push(0u32);
    for &c in &counts {
        total += c as u64;
        offsets.push(u32::try_from(total).expect("more than 2^32 replicas"));
    }
    let total = total as usize;

    // Pass 2: fill each chunk's disjoint output range.
    let mut out = Gaussians {
        means: vec![[0.0; 3]; total],
        quats: vec![[0.0; 4]; total],
        log_scales: vec![[0.0; 3]; total],
        opacity_logits: vec![0.0; total],
        sh: vec![0.0; total * sh_out * 3],
        sh_coeffs: sh_out,
        sh_degree: opts.sh_degree,
        opacity_scale: None,
        sh_frame: None,
        labels: None,
    };
    let mut scale = vec![0.0f32; total];
    let mut frame = if any_rotation {
        vec![[0.0; 9]; total]
    } else {
        Vec::new()
    };
    let mut labels = vec![0u16; total];
    let mut source = vec![0u32; total];
    let lens: Vec<usize> = (0..n.div_ceil(CHUNK))
        .map(|c| (offsets[((c + 1) * CHUNK).min(n)] - offsets[c * CHUNK]) as usize)
        .collect();
    let frames: Vec<Option<&mut [[f32; 9]]>> = if any_rotation {
        split_lens(&mut frame, &lens, 1)
            .into_iter()
            .map(Some)
            .collect()
    } else {
        (0..lens.len()).map(|_| None).collect()
    };
    let chunks: Vec<OutChunk<'_>> = split_lens(&mut out.means, &lens, 1)
        .into_iter()
        .zip(split_lens(&mut out.quats, &lens, 1))
        .zip(split_lens(&mut out.log_scales, &lens, 1))
        .zip(split_lens(&mut out.opacity_logits, &lens, 1))
        .zip(split_lens(&mut out.sh, &lens, sh_out * 3))
        .zip(split_lens(&mut scale, &lens, 1))
        .zip(frames)
        .zip(split_lens(&mut labels, &lens, 1))
        .zip(split_lens(&mut source, &lens, 1))
        .map(
            |((((((((means, quats), log_scales), logits), sh), scale), frame), labels), source)| {
                OutChunk {
                    means,
                    quats,
                    log_scales,
                    logits,
                    sh,
                    scale,
                    frame,
                    labels,
                    source,
                }
            },
        )
        .collect();
    let stride_in = g.sh_coeffs * 3;
    let stride_out = sh_out * 3;
    chunks.into_par_iter().enumerate().for_each(|(c, mut o)| {
        let mut m = vec![0.0f32; np];
        let mut r = 0usize;
        for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
            softmax_into(g.logits(i), &mut m);
            let op = sigmoid32(g.opacity_logits[i]);
            let mu = g.means[i];
            let q = g.quats[i];
            let sh = &g.sh[i * stride_in..i * stride_in + stride_out];
            for p in 0..np {
                let Some(s) = replica_scale(p, &m, op, &motions, opts.min_alpha) else {
                    continue;
                };
                if p == 0 {
                    o.means[r] = mu;
                    o.quats[r] = q;
                    if let Some(f) = o.frame.as_deref_mut() {
                        f[r] = IDENTITY9;
                    }
                } else {
                    let mo = motions[p - 1].as_ref().expect("kept copies have a motion");
                    let a = &mo.r;
                    o.means[r] = [
                        a[0] * mu[0] + a[1] * mu[1] + a[2] * mu[2] + mo.t[0],
                        a[3] * mu[0] + a[4] * mu[1] + a[5] * mu[2] + mo.t[1],
                        a[6] * mu[0] + a[7] * mu[1] + a[8] * mu[2] + mo.t[2],
                    ];
                    o.quats[r] = qmul(mo.q, q);
                    if let Some(f) = o.frame.as_deref_mut() {
                        f[r] = mo.r;
                    }
                }
                o.log_scales[r] = g.log_scales[i];
                o.logits[r] = g.opacity_logits[i];
                o.sh[r * stride_out..(r + 1) * stride_out].copy_from_slice(sh);
                o.scale[r] = s;
                o.labels[r] = p as u16;
                o.source[r] = i as u32;
                r += 1;
            }
        }
        debug_assert_eq!(r, o.labels.len());
    });
    out.opacity_scale = Some(scale);
    if any_rotation {
        out.sh_frame = Some(frame);
    }
    out.labels = Some(Labels {
        ids: labels.clone(),
        count: np,
    });
    let map = ReplicaMap {
        source,
        part: labels,
    };
    let cache = ReplicaCache {
        config,
        n_gaussians: n,
        n_parts: np,
        offsets,
        motions,
        sh_out,
    };
    (out, map, cache)
}

/// Per-screw sums of one chunk: dL/dR (column-major, 9), dL/dt (3),
/// dL/dq_R (4) and dL/dgamma (1).
type ScrewAcc = [f64; 17];

/// Frobenius inner product.
fn frob(a: &DMat3, b: &DMat3) -> f64 {
    a.x_axis.dot(b.x_axis) + a.y_axis.dot(b.y_axis) + a.z_axis.dot(b.z_axis)
}

/// Back-propagates the rasterizer's gradients `grads` (for the Gaussians
/// [`replicate`] returned with `map` and `cache`) onto the model parameters.
/// Replica gradients are summed per source Gaussian; screw and angle
/// gradients flow through the position and orientation of every moved copy;
/// part logits and confidences through the opacity multipliers. The SH
/// frame is not differentiated (see the module docs).
///
/// # Panics
/// When the inputs are not those of the matching [`replicate`] call.
pub fn backward(
    g: &PartGaussians,
    screws: &Screws,
    angles: &JointAngles,
    config: usize,
    map: &ReplicaMap,
    cache: &ReplicaCache,
    grads: &Gradients,
) -> ModelGrads {
    check_inputs(g, screws, angles, config);
    let n = g.len();
    let np = g.n_parts;
    let ns = screws.len();
    let total = map.source.len();
    assert!(
        cache.config == config && cache.n_gaussians == n && cache.n_parts == np,
        "the cache belongs to another replication"
    );
    assert_eq!(cache.offsets.len(), n + 1, "cache offsets");
    assert_eq!(cache.offsets[n] as usize, total, "map and cache disagree");
    assert_eq!(map.part.len(), total, "map parts");
    let sh_out = cache.sh_out;
    assert!(
        grads.means.len() == total
            && grads.quats.len() == total
            && grads.log_scales.len() == total
            && grads.opacity_logits.len() == total
            && grads.opacity_scale.len() == total
            && grads.sh.len() == total * sh_out * 3,
        "gradients are not shaped like the replicated Gaussians"
    );

    let mut out = ModelGrads {
        means: vec![[0.0; 3]; n],
        quats: vec![[0.0; 4]; n],
        log_scales: vec![[0.0; 3]; n],
        opacity_logits: vec![0.0; n],
        sh: vec![0.0; g.sh.len()],
        part_logits: vec![0.0; n * np],
        screw_dir: vec![[0.0; 3]; ns],
        screw_point: vec![[0.0; 3]; ns],
        gamma_logits: vec![0.0; ns],
        config,
        angles_raw: vec![0.0; ns],
    };
    let motions = &cache.motions;
    let off = &cache.offsets;
    let stride_in = g.sh_coeffs * 3;
    let stride_out = sh_out * 3;

    let partials: Vec<Vec<ScrewAcc>> = (
        out.means.par_chunks_mut(CHUNK),
        out.quats.par_chunks_mut(CHUNK),
        out.log_scales.par_chunks_mut(CHUNK),
        out.opacity_logits.par_chunks_mut(CHUNK),
        out.sh.par_chunks_mut(CHUNK * stride_in),
        out.part_logits.par_chunks_mut(CHUNK * np),
    )
        .into_par_iter()
        .enumerate()
        .map(|(c, (d_mean, d_quat, d_ls, d_logit, d_sh, d_part))| {
            let mut acc = vec![[0.0f64; 17]; ns];
            let mut m = vec![0.0f32; np];
            let mut dm = vec![0.0f32; np];
            for k in 0..d_mean.len() {
                let i = c * CHUNK + k;
                softmax_into(g.logits(i), &mut m);
                dm.fill(0.0);
                let mu = g.means[i];
                let mu64 = DVec3::new(mu[0] as f64, mu[1] as f64, mu[2] as f64);
                let qi_conj64 = conj(g.quats[i].map(|x| x as f64));
                let mut gm = [0.0f32; 3];
                let mut gq = [0.0f32; 4];
                let mut gls = [0.0f32; 3];
                let mut go = 0.0f32;
                // Summed on the stack and stored once: a first read of the
                // freshly zeroed output would map the shared zero page, and
                // the write after it would then fault again and flush the
                // other threads' TLBs (a third of a two-thread step).
                let mut gsh = [0.0f32; MAX_SH_FLOATS];
                let gsh = &mut gsh[..stride_out];
                for r in off[i] as usize..off[i + 1] as usize {
                    let p = map.part[r] as usize;
                    let gmr = grads.means[r];
                    let gqr = grads.quats[r];
                    let gs = grads.opacity_scale[r];
                    if p == 0 {
                        for a in 0..3 {
                            gm[a] += gmr[a];
                        }
                        for a in 0..4 {
                            gq[a] += gqr[a];
                        }
                        dm[0] += gs;
                    } else {
                        let j = p - 1;
                        let mo = motions[j].as_ref().expect("replica of an inactive screw");
                        let a = &mo.r;
                        // d/dmu of R mu + t is R^T.
                        gm[0] += a[0] * gmr[0] + a[3] * gmr[1] + a[6] * gmr[2];
                        gm[1] += a[1] * gmr[0] + a[4] * gmr[1] + a[7] * gmr[2];
                        gm[2] += a[2] * gmr[0] + a[5] * gmr[1] + a[8] * gmr[2];
                        // q' = L(q_R) q_i, and L(q_R)^T g = conj(q_R) ⊗ g.
                        let d = qmul(conj(mo.q), gqr);
                        for a in 0..4 {
                            gq[a] += d[a];
                        }
                        dm[p] += mo.gamma * gs;
                        let s = &mut acc[j];
                        let g64 = DVec3::new(gmr[0] as f64, gmr[1] as f64, gmr[2] as f64);
                        // dL/dR += g mu^T, stored column-major.
                        for (col, &mc) in mu64.to_array().iter().enumerate() {
                            s[col * 3] += g64.x * mc;
                            s[col * 3 + 1] += g64.y * mc;
                            s[col * 3 + 2] += g64.z * mc;
                        }
                        s[9] += g64.x;
                        s[10] += g64.y;
                        s[11] += g64.z;
                        // q' = R(q_i) q_R, and R(q_i)^T g = g ⊗ conj(q_i).
                        let dq = qmul(gqr.map(|x| x as f64), qi_conj64);
                        for a in 0..4 {
                            s[12 + a] += dq[a];
                        }
                        s[16] += m[p] as f64 * gs as f64;
                    }
                    let gl = grads.log_scales[r];
                    for a in 0..3 {
                        gls[a] += gl[a];
                    }
                    go += grads.opacity_logits[r];
                    for (d, s) in gsh
                        .iter_mut()
                        .zip(&grads.sh[r * stride_out..(r + 1) * stride_out])
                    {
                        *d += s;
                    }
                }
                d_sh[k * stride_in..k * stride_in + stride_out].copy_from_slice(gsh);
                d_mean[k] = gm;
                d_quat[k] = gq;
                d_ls[k] = gls;
                d_logit[k] = go;
                // Softmax backward: dl_p = m_p (dm_p - sum_q m_q dm_q).
                let dot: f32 = m.iter().zip(&dm).map(|(a, b)| a * b).sum();
                for p in 0..np {
                    d_part[k * np + p] = m[p] * (dm[p] - dot);
                }
            }
            acc
        })
        .collect();

    let mut acc = vec![[0.0f64; 17]; ns];
    for part in &partials {
        for (a, b) in acc.iter_mut().zip(part) {
            for (x, y) in a.iter_mut().zip(b) {
                *x += y;
            }
        }
    }
    for j in 0..ns {
        let Some(mo) = motions[j].as_ref() else {
            continue;
        };
        let s = &acc[j];
        let screw = screws.screw(j);
        let jac = screw.jacobian(mo.theta);
        let d_r = DMat3::from_cols_array(&[s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8]]);
        let d_t = DVec3::new(s[9], s[10], s[11]);
        let d_q = [s[12], s[13], s[14], s[15]];
        let mut d_theta = frob(&d_r, &jac.dr_dtheta) + d_t.dot(jac.dt_dtheta);
        let mut d_w = [0.0f64; 3];
        for (a, dw) in d_w.iter_mut().enumerate() {
            *dw = frob(&d_r, &jac.dr_dw[a]) + d_t.dot(jac.dt_dw[a]);
        }
        if screw.kind == JointKind::Revolute {
            // q_R = (cos(theta/2), sin(theta/2) w).
            let (sn, cs) = (0.5 * mo.theta).sin_cos();
            let wv = screw.w;
            d_theta +=
                -0.5 * sn * d_q[0] + 0.5 * cs * (wv.x * d_q[1] + wv.y * d_q[2] + wv.z * d_q[3]);
            for a in 0..3 {
                d_w[a] += sn * d_q[1 + a];
            }
        }
        let d_v = jac.dt_dv.transpose() * d_t;
        let (d_dir, d_point) = screws.items[j].raw_gradient(DVec3::from_array(d_w), d_v);
        out.screw_dir[j] = d_dir;
        out.screw_point[j] = d_point;
        out.gamma_logits[j] = (s[16] * screws.items[j].gamma_derivative() as f64) as f32;
        out.angles_raw[j] = (d_theta * angles.angle_derivative(config, j)) as f32;
    }
    out
}

/// The parsimony term of the official code, `beta * mean_j sqrt(gamma_j +
/// 1e-10)` over the screws whose confidence is learnable, and its gradient
/// with respect to every `gamma_logit` (0 for fixed confidences). With no
/// learnable screw the term is 0.
pub fn parsimony(screws: &Screws, beta: f32) -> (f32, Vec<f32>) {
    let learnable = screws.items.iter().filter(|s| !s.fixed_confidence).count();
    let mut grad = vec![0.0f32; screws.len()];
    if learnable == 0 {
        return (0.0, grad);
    }
    let scale = beta as f64 / learnable as f64;
    let mut loss = 0.0f64;
    for (d, s) in grad.iter_mut().zip(&screws.items) {
        if s.fixed_confidence {
            continue;
        }
        let gamma = s.gamma() as f64;
        let root = (gamma + 1e-10).sqrt();
        loss += scale * root;
        *d = (scale * 0.5 / root * s.gamma_derivative() as f64) as f32;
    }
    (loss as f32, grad)
}
