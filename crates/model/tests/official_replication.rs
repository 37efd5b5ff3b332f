//! Our replication and its backward pass against the official ScrewSplat
//! code's part-aware replication (`render_with_screw` with
//! `ScrewGaussianModel`), run by PyTorch in float64 on a small case: 12
//! Gaussians with SH degree 1, two revolute screws (one below the confidence
//! cut) and a prismatic one, three configurations (the first with every
//! angle 0). The fixture and the script that made it are in
//! `tests/fixtures/official_replication/`.
//!
//! # Mapping between the two conventions
//! - **Gaussians.** Official `_xyz`, `_rotation` (`(w, x, y, z)`),
//!   `_scaling` (log), `_opacity` (logit) are our `means`, `quats`,
//!   `log_scales`, `opacity_logits` as they are; our SH of Gaussian `i`
//!   (`[coefficient][channel]`) is `_features_dc[i]` followed by
//!   `_features_rest[i]`; `_part_indices` are our part logits.
//! - **Screws.** The official rows `[x, q]` (revolutes first): our `dir` is
//!   `x` and, for revolute screws, our `point` is `q`; a prismatic screw
//!   ignores `q` (its official gradient is 0) and our `point` stays 0.
//!   `_screw_confs` are our `gamma_logit`s.
//! - **Angles.** The official `3.14 sigmoid(x) - 1.57` (revolute) and
//!   `0.6 sigmoid(x) - 0.3` (prismatic) are our [`AngleMap::Sigmoid`]; the
//!   raw values are our `JointAngles::raw`.
//! - **Replicas.** Both order them per Gaussian, base copy first, then the
//!   active screws in order, and both replicate only screws with confidence
//!   above 0.1. The official code keeps every copy; ours drops those below
//!   the rasterizer's alpha cut, so the full comparison runs with
//!   `min_alpha = 0` and a second one with the cut, against official
//!   gradients whose weights on those copies are 0 (what the rasterizer
//!   does with them).
//! - **Outputs.** The official copy carries the opacity `sigmoid(o) m gamma`,
//!   the scale `exp(s)` and the unit quaternion `matrix_to_quaternion(R_j
//!   R(q / |q|))` with a non-negative real part; ours carries the shared
//!   logit `o` with the multiplier `m gamma`, the log scale and the
//!   unnormalised `q_Rj ⊗ q` (the rasterizer normalises). The test turns
//!   ours into theirs, and the official upstream weights `W` into ours by
//!   the chain rule of those maps: `dL/do = W_a m gamma sigmoid'(o)`,
//!   `dL/d(m gamma) = W_a sigmoid(o)`, `dL/ds = W_s exp(s)` and `dL/dq' =
//!   sign (W_q - n (n . W_q)) / |q'|` with `n = q' / |q'|`.
//! - **SH.** Both copy the coefficients unchanged; ours also gives copies
//!   moved by a revolute screw an SH frame `R_j` (the official renderer
//!   evaluates their colour in the world frame), checked here against the
//!   rotation between the official moved and base copies.

use glam::{DMat3, DQuat};
use screwsplat_math::JointKind;
use screwsplat_model::{
    AngleMap, JointAngles, ModelGrads, PartGaussians, ReplicateOptions, ScrewPrimitive, Screws,
    backward, replicate,
};
use screwsplat_render::{Gaussians, Gradients};
use serde::Deserialize;

const FIXTURE: &str = include_str!("fixtures/official_replication/replication.json");

/// Official parameters (or their gradients), flattened row-major.
#[derive(Deserialize)]
struct Params {
    xyz: Vec<f64>,
    features_dc: Vec<f64>,
    features_rest: Vec<f64>,
    scaling: Vec<f64>,
    rotation: Vec<f64>,
    opacity: Vec<f64>,
    screws: Vec<f64>,
    screw_confs: Vec<f64>,
    part_indices: Vec<f64>,
    /// Inputs: the raw angles of every configuration.
    #[serde(default)]
    joint_angles: Vec<f64>,
    /// Gradients: those of the configuration's raw angles.
    #[serde(default)]
    joint_angle: Vec<f64>,
}

/// The five replicated tensors handed to the rasterizer.
#[derive(Deserialize)]
struct Replicas {
    means: Vec<f64>,
    quats: Vec<f64>,
    scales: Vec<f64>,
    opacities: Vec<f64>,
    colors: Vec<f64>,
}

#[derive(Deserialize)]
struct Config {
    art_idx: usize,
    joint_angles: Vec<f64>,
    activated_screw_indices: Vec<usize>,
    n_replicas: usize,
    outputs: Replicas,
    weights: Replicas,
    grads: Params,
    grads_visible: Params,
}

#[derive(Deserialize)]
struct Fixture {
    official_commit: String,
    dtype: String,
    n_gaussians: usize,
    n_revol: usize,
    n_pris: usize,
    sh_degree: u32,
    activate_screw_thres: f32,
    alpha_min: f64,
    inputs: Params,
    configs: Vec<Config>,
}

fn fixture() -> Fixture {
    let f: Fixture = serde_json::from_str(FIXTURE).expect("fixture parses");
    assert_eq!(f.official_commit.len(), 40, "fixture records its commit");
    assert_eq!(f.dtype, "float64");
    f
}

/// Our model from the official parameters (see the module docs).
fn model(f: &Fixture) -> (PartGaussians, Screws, JointAngles) {
    let n = f.n_gaussians;
    let ns = f.n_revol + f.n_pris;
    let kc = ((f.sh_degree + 1) * (f.sh_degree + 1)) as usize;
    let p = &f.inputs;
    let v32 = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
    let mut g = PartGaussians::empty(kc, ns + 1);
    for i in 0..n {
        let mut sh = v32(&p.features_dc[3 * i..3 * i + 3]);
        sh.extend(v32(
            &p.features_rest[3 * (kc - 1) * i..3 * (kc - 1) * (i + 1)]
        ));
        g.push(
            v32(&p.xyz[3 * i..3 * i + 3]).try_into().unwrap(),
            v32(&p.rotation[4 * i..4 * i + 4]).try_into().unwrap(),
            v32(&p.scaling[3 * i..3 * i + 3]).try_into().unwrap(),
            p.opacity[i] as f32,
            &sh,
            &v32(&p.part_indices[(ns + 1) * i..(ns + 1) * (i + 1)]),
        );
    }
    let items = (0..ns)
        .map(|j| {
            let row = &p.screws[6 * j..6 * j + 6];
            let kind = if j < f.n_revol {
                JointKind::Revolute
            } else {
                JointKind::Prismatic
            };
            ScrewPrimitive {
                kind,
                dir: [row[0], row[1], row[2]],
                point: match kind {
                    JointKind::Revolute => [row[3], row[4], row[5]],
                    JointKind::Prismatic => [0.0; 3],
                },
                gamma_logit: p.screw_confs[j] as f32,
                fixed_confidence: false,
            }
        })
        .collect();
    let screws = Screws { items };
    let mut angles = JointAngles::with_map(f.configs.len(), &screws.kinds(), AngleMap::Sigmoid);
    angles.raw = v32(&p.joint_angles);
    (g, screws, angles)
}

/// Largest error found per quantity, for the report at the end.
#[derive(Default)]
struct Report(Vec<(String, f64, f64)>);

impl Report {
    /// Asserts `|ours - theirs| <= atol + rtol |theirs|` element-wise and
    /// records the largest absolute and relative errors.
    fn close(&mut self, name: &str, ours: &[f64], theirs: &[f64], atol: f64, rtol: f64) {
        assert_eq!(ours.len(), theirs.len(), "{name}: lengths");
        let (mut worst_abs, mut worst_rel) = (0.0f64, 0.0f64);
        for (k, (&a, &b)) in ours.iter().zip(theirs).enumerate() {
            let err = (a - b).abs();
            assert!(
                err <= atol + rtol * b.abs(),
                "{name}[{k}]: ours {a} vs official {b} (error {err:e})"
            );
            worst_abs = worst_abs.max(err);
            if b.abs() > 1e-3 {
                worst_rel = worst_rel.max(err / b.abs());
            }
        }
        self.0.push((name.to_string(), worst_abs, worst_rel));
    }

    fn print(&self) {
        for (name, a, r) in &self.0 {
            eprintln!("{name:<40} max abs {a:9.2e}  max rel {r:9.2e}");
        }
    }
}

fn sig(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

fn quat(q: &[f64]) -> DQuat {
    DQuat::from_xyzw(q[1], q[2], q[3], q[0])
}

/// Our replicated Gaussians in the official output convention.
fn official_view(out: &Gaussians) -> Replicas {
    let scale = out.opacity_scale.as_ref().unwrap();
    let mut r = Replicas {
        means: vec![],
        quats: vec![],
        scales: vec![],
        opacities: vec![],
        colors: vec![],
    };
    let stride = out.sh_coeffs * 3;
    for (k, &m) in scale.iter().enumerate() {
        r.means.extend(out.means[k].map(|x| x as f64));
        let q = out.quats[k].map(|x| x as f64);
        let len = q.iter().map(|x| x * x).sum::<f64>().sqrt();
        let s = if q[0] < 0.0 { -1.0 } else { 1.0 };
        r.quats.extend(q.map(|x| s * x / len));
        r.scales.extend(out.log_scales[k].map(|x| (x as f64).exp()));
        r.opacities
            .push(sig(out.opacity_logits[k] as f64) * m as f64);
        r.colors.extend(
            out.sh[k * stride..(k + 1) * stride]
                .iter()
                .map(|&x| x as f64),
        );
    }
    r
}

/// Our upstream gradients from the official weights on the official
/// outputs, by the chain rule of the maps in the module docs; `rows[k]` is
/// the official replica of our replica `k`.
fn our_upstream(out: &Gaussians, w: &Replicas, theirs: &Replicas, rows: &[usize]) -> Gradients {
    let scale = out.opacity_scale.as_ref().unwrap();
    let stride = out.sh_coeffs * 3;
    let mut g = Gradients::zeros(out.len(), out.sh_coeffs);
    for (k, &r) in rows.iter().enumerate() {
        g.means[k] = [0, 1, 2].map(|a| w.means[3 * r + a] as f32);
        let q = out.quats[k].map(|x| x as f64);
        let len = q.iter().map(|x| x * x).sum::<f64>().sqrt();
        let n = q.map(|x| x / len);
        let u = &theirs.quats[4 * r..4 * r + 4];
        let s = if (0..4).map(|a| n[a] * u[a]).sum::<f64>() < 0.0 {
            -1.0
        } else {
            1.0
        };
        let wq = &w.quats[4 * r..4 * r + 4];
        let nw: f64 = (0..4).map(|a| n[a] * wq[a]).sum();
        g.quats[k] = [0, 1, 2, 3].map(|a| (s * (wq[a] - n[a] * nw) / len) as f32);
        g.log_scales[k] =
            [0, 1, 2].map(|a| (w.scales[3 * r + a] * (out.log_scales[k][a] as f64).exp()) as f32);
        let o = sig(out.opacity_logits[k] as f64);
        g.opacity_logits[k] = (w.opacities[r] * scale[k] as f64 * o * (1.0 - o)) as f32;
        g.opacity_scale[k] = (w.opacities[r] * o) as f32;
        for c in 0..stride {
            g.sh[k * stride + c] = w.colors[r * stride + c] as f32;
        }
    }
    g
}

/// Compares our gradients with the official ones.
fn check_grads(
    rep: &mut Report,
    tag: &str,
    ours: &ModelGrads,
    theirs: &Params,
    f: &Fixture,
    config: usize,
) {
    let n = f.n_gaussians;
    let ns = f.n_revol + f.n_pris;
    let kc = ((f.sh_degree + 1) * (f.sh_degree + 1)) as usize;
    let v = |x: &[f32]| x.iter().map(|&a| a as f64).collect::<Vec<f64>>();
    // f32 sums of a few O(1) terms: errors of a few 1e-7.
    let (atol, rtol) = (2e-6, 2e-6);
    let mut c = |name: &str, a: &[f64], b: &[f64]| {
        rep.close(&format!("{tag} grad {name}"), a, b, atol, rtol)
    };
    c("means", &v(ours.means.as_flattened()), &theirs.xyz);
    c("quats", &v(ours.quats.as_flattened()), &theirs.rotation);
    c(
        "log_scales",
        &v(ours.log_scales.as_flattened()),
        &theirs.scaling,
    );
    c("opacity_logits", &v(&ours.opacity_logits), &theirs.opacity);
    let mut dc = vec![];
    let mut rest = vec![];
    for i in 0..n {
        dc.extend(v(&ours.sh[i * kc * 3..i * kc * 3 + 3]));
        rest.extend(v(&ours.sh[i * kc * 3 + 3..(i + 1) * kc * 3]));
    }
    c("sh dc", &dc, &theirs.features_dc);
    c("sh rest", &rest, &theirs.features_rest);
    c("part_logits", &v(&ours.part_logits), &theirs.part_indices);
    let mut dir = vec![];
    let mut point = vec![];
    for j in 0..ns {
        dir.extend(&theirs.screws[6 * j..6 * j + 3]);
        point.extend(&theirs.screws[6 * j + 3..6 * j + 6]);
    }
    c("screw dir", ours.screw_dir.as_flattened(), &dir);
    c("screw point", ours.screw_point.as_flattened(), &point);
    c("gamma_logits", &v(&ours.gamma_logits), &theirs.screw_confs);
    assert_eq!(ours.config, config);
    c("angles_raw", &v(&ours.angles_raw), &theirs.joint_angle);
    // Screws below the confidence cut get no gradient from either.
    for j in 0..ns {
        if !f.configs[config].activated_screw_indices.contains(&j) {
            assert!(theirs.screws[6 * j..6 * j + 6].iter().all(|&x| x == 0.0));
            assert_eq!(theirs.joint_angle[j], 0.0);
            assert_eq!(
                (ours.screw_dir[j], ours.screw_point[j]),
                ([0.0; 3], [0.0; 3])
            );
            assert_eq!((ours.gamma_logits[j], ours.angles_raw[j]), (0.0, 0.0));
        }
    }
}

#[test]
fn replication_matches_the_official_code() {
    let f = fixture();
    let (g, screws, angles) = model(&f);
    g.validate().unwrap();
    screws.validate().unwrap();
    angles.validate(&screws).unwrap();
    let ns = screws.len();
    let kc = g.sh_coeffs;
    let mut rep = Report::default();
    // Every element of every official tensor takes part in the loss, so
    // these bounds cover forward values of order 1.
    let (atol, rtol) = (1e-6, 1e-6);
    let mut rotated = false;
    for (k, cf) in f.configs.iter().enumerate() {
        assert_eq!(cf.art_idx, k);
        let theta: Vec<f64> = (0..ns).map(|j| angles.angle(k, j)).collect();
        rep.close(
            &format!("config {k} joint angles"),
            &theta,
            &cf.joint_angles,
            1e-12,
            0.0,
        );

        // Every copy, as the official code makes them.
        let opts = ReplicateOptions {
            active_gamma: f.activate_screw_thres,
            min_alpha: 0.0,
            sh_degree: f.sh_degree,
        };
        let (out, map, cache) = replicate(&g, &screws, &angles, k, &opts);
        let active: Vec<usize> = (0..ns).filter(|&j| cache.is_active(j)).collect();
        assert_eq!(active, cf.activated_screw_indices, "config {k}");
        assert_eq!(out.len(), cf.n_replicas, "config {k}");
        let per = active.len() + 1;
        for r in 0..out.len() {
            assert_eq!(map.source[r] as usize, r / per, "order of replicas");
            let part = if r % per == 0 {
                0
            } else {
                active[r % per - 1] + 1
            };
            assert_eq!(map.part[r] as usize, part, "order of replicas");
        }
        let rows: Vec<usize> = (0..out.len()).collect();
        let view = official_view(&out);
        let o = &cf.outputs;
        let tag = format!("config {k} all copies");
        rep.close(&format!("{tag} means"), &view.means, &o.means, atol, rtol);
        rep.close(&format!("{tag} quats"), &view.quats, &o.quats, atol, rtol);
        rep.close(
            &format!("{tag} scales"),
            &view.scales,
            &o.scales,
            atol,
            rtol,
        );
        rep.close(
            &format!("{tag} opacities"),
            &view.opacities,
            &o.opacities,
            atol,
            rtol,
        );
        // Copies, equal but for the last bit serde_json's float parsing may
        // round differently.
        rep.close(
            &format!("{tag} colors"),
            &view.colors,
            &o.colors,
            1e-15,
            0.0,
        );
        // The SH frame is the rotation from the official base copy to each
        // moved copy (identity for the base and prismatic copies).
        let frames = out.sh_frame.as_ref().expect("a revolute screw is active");
        let mut ours_f = vec![];
        let mut theirs_f = vec![];
        for (r, frame) in frames.iter().enumerate() {
            let base = r - r % per;
            let rel = DMat3::from_quat(quat(&o.quats[4 * r..4 * r + 4]))
                * DMat3::from_quat(quat(&o.quats[4 * base..4 * base + 4])).transpose();
            for row in 0..3 {
                theirs_f.extend(rel.row(row).to_array());
            }
            ours_f.extend(frame.map(|x| x as f64));
            let turn = (rel - DMat3::IDENTITY).to_cols_array();
            rotated |= turn.iter().any(|x| x.abs() > 1e-2);
        }
        rep.close(&format!("{tag} sh frames"), &ours_f, &theirs_f, 2e-6, 0.0);
        if k > 0 {
            // Moved copies really move: no test passes by a zero motion.
            let moved = (0..out.len()).any(|r| {
                map.part[r] as usize == ns
                    && (0..3)
                        .any(|a| (o.means[3 * r + a] - o.means[3 * (r - r % per) + a]).abs() > 1e-3)
            });
            assert!(moved, "config {k}: the prismatic copies move");
        }
        let up = our_upstream(&out, &cf.weights, o, &rows);
        let grads = backward(&g, &screws, &angles, k, &map, &cache, &up);
        check_grads(&mut rep, &tag, &grads, &cf.grads, &f, k);

        // With the alpha cut: ours keeps exactly the official copies the
        // rasterizer can see, and their gradients.
        let opts = ReplicateOptions {
            min_alpha: f.alpha_min as f32,
            ..opts
        };
        let (out, map, cache) = replicate(&g, &screws, &angles, k, &opts);
        let rows: Vec<usize> = (0..cf.n_replicas)
            .filter(|&r| o.opacities[r] >= f.alpha_min)
            .collect();
        assert!(rows.len() < cf.n_replicas, "some copies are cut");
        assert_eq!(out.len(), rows.len(), "config {k}: copies kept");
        for (q, &r) in rows.iter().enumerate() {
            assert_eq!(map.source[q] as usize, r / per);
        }
        let view = official_view(&out);
        let pick = |v: &[f64], d: usize| -> Vec<f64> {
            rows.iter()
                .flat_map(|&r| v[d * r..d * (r + 1)].to_vec())
                .collect()
        };
        let tag = format!("config {k} visible copies");
        rep.close(
            &format!("{tag} means"),
            &view.means,
            &pick(&o.means, 3),
            atol,
            rtol,
        );
        rep.close(
            &format!("{tag} quats"),
            &view.quats,
            &pick(&o.quats, 4),
            atol,
            rtol,
        );
        rep.close(
            &format!("{tag} opacities"),
            &view.opacities,
            &pick(&o.opacities, 1),
            atol,
            rtol,
        );
        rep.close(
            &format!("{tag} colors"),
            &view.colors,
            &pick(&o.colors, kc * 3),
            1e-15,
            0.0,
        );
        let up = our_upstream(&out, &cf.weights, o, &rows);
        let grads = backward(&g, &screws, &angles, k, &map, &cache, &up);
        check_grads(&mut rep, &tag, &grads, &cf.grads_visible, &f, k);
    }
    assert!(rotated, "the revolute copies turn");
    rep.print();
}
