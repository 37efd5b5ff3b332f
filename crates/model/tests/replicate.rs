//! The replication step and its backward pass against an independent f64
//! reference, plus the paper's properties of the replicated Gaussians.

mod common;

use common::*;
use glam::DVec3;
use rand::Rng;
use screwsplat_math::{JointKind, Screw};
use screwsplat_model::*;
use screwsplat_render::{Gaussians, Gradients};

// ---------------------------------------------------------------------------
// f64 reference of `replicate`, written from the paper's equations.

/// All parameters in one flat f64 vector, grouped.
struct Flat {
    x: Vec<f64>,
    groups: Vec<(&'static str, usize, usize)>,
}

impl Flat {
    fn group(&self, name: &str) -> std::ops::Range<usize> {
        let &(_, s, l) = self.groups.iter().find(|g| g.0 == name).unwrap();
        s..s + l
    }
    fn get(&self, name: &str) -> &[f64] {
        &self.x[self.group(name)]
    }
}

fn flatten(g: &PartGaussians, s: &Screws, a: &JointAngles, config: usize) -> Flat {
    let mut x = Vec::new();
    let mut groups = Vec::new();
    let mut add = |name, v: Vec<f64>| {
        groups.push((name, x.len(), v.len()));
        x.extend(v);
    };
    let f = |v: &[f32]| v.iter().map(|&x| x as f64).collect::<Vec<_>>();
    add("means", f(g.means.as_flattened()));
    add("quats", f(g.quats.as_flattened()));
    add("log_scales", f(g.log_scales.as_flattened()));
    add("opacity_logits", f(&g.opacity_logits));
    add("sh", f(&g.sh));
    add("part_logits", f(&g.part_logits));
    add("screw_dir", s.items.iter().flat_map(|p| p.dir).collect());
    add(
        "screw_point",
        s.items.iter().flat_map(|p| p.point).collect(),
    );
    add(
        "gamma_logits",
        s.items.iter().map(|p| p.gamma_logit as f64).collect(),
    );
    add(
        "angles_raw",
        (0..s.len()).map(|j| a.raw(config, j) as f64).collect(),
    );
    Flat { x, groups }
}

fn sig(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

fn qmul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    // Via glam's (x, y, z, w) Hamilton product, independently of the crate.
    let qa = glam::DQuat::from_xyzw(a[1], a[2], a[3], a[0]);
    let qb = glam::DQuat::from_xyzw(b[1], b[2], b[3], b[0]);
    let p = qa * qb;
    [p.w, p.x, p.y, p.z]
}

/// What the reference needs besides the parameters.
struct Layout {
    kinds: Vec<JointKind>,
    map: AngleMap,
    fixed: Vec<bool>,
    n_parts: usize,
    sh_coeffs: usize,
    sh_out: usize,
}

/// `sum_r <weights_r, replica_r(params)>` for the replicas listed in `map`.
fn reference_loss(p: &Flat, layout: &Layout, map: &ReplicaMap, w: &Gradients) -> f64 {
    let Layout {
        kinds,
        map: angle_map,
        fixed,
        n_parts,
        sh_coeffs,
        sh_out,
    } = layout;
    let (n_parts, sh_coeffs, sh_out) = (*n_parts, *sh_coeffs, *sh_out);
    let (means, quats, ls, logits, sh, parts) = (
        p.get("means"),
        p.get("quats"),
        p.get("log_scales"),
        p.get("opacity_logits"),
        p.get("sh"),
        p.get("part_logits"),
    );
    let (sd, sp, gl, ar) = (
        p.get("screw_dir"),
        p.get("screw_point"),
        p.get("gamma_logits"),
        p.get("angles_raw"),
    );
    let mut loss = 0.0;
    for (r, (&i, &part)) in map.source.iter().zip(&map.part).enumerate() {
        let i = i as usize;
        let part = part as usize;
        let l = &parts[i * n_parts..(i + 1) * n_parts];
        let z: f64 = l.iter().map(|x| x.exp()).sum();
        let m: Vec<f64> = l.iter().map(|x| x.exp() / z).collect();
        let mu = DVec3::new(means[3 * i], means[3 * i + 1], means[3 * i + 2]);
        let q = [
            quats[4 * i],
            quats[4 * i + 1],
            quats[4 * i + 2],
            quats[4 * i + 3],
        ];
        let (mean, quat, scale) = if part == 0 {
            (mu, q, m[0])
        } else {
            let j = part - 1;
            // The official `screw_from_vector`, from the raw parameters.
            let x = DVec3::new(sd[3 * j], sd[3 * j + 1], sd[3 * j + 2]);
            let pt = DVec3::new(sp[3 * j], sp[3 * j + 1], sp[3 * j + 2]);
            let u = x / x.length();
            let screw = match kinds[j] {
                JointKind::Revolute => Screw {
                    kind: kinds[j],
                    w: u,
                    v: -u.cross(pt),
                },
                JointKind::Prismatic => Screw {
                    kind: kinds[j],
                    w: DVec3::ZERO,
                    v: u,
                },
            };
            let h = if kinds[j] == JointKind::Revolute {
                1.57
            } else {
                0.3
            };
            let theta = match angle_map {
                AngleMap::Linear => 0.5 * h * ar[j],
                AngleMap::Sigmoid => 2.0 * h * sig(ar[j]) - h,
            };
            let motion = screw.exp(theta);
            let qr = match kinds[j] {
                JointKind::Revolute => {
                    let (s, c) = (theta / 2.0).sin_cos();
                    [c, s * screw.w.x, s * screw.w.y, s * screw.w.z]
                }
                JointKind::Prismatic => [1.0, 0.0, 0.0, 0.0],
            };
            let gamma = if fixed[j] { 1.0 } else { sig(gl[j]) };
            (motion.transform_point(mu), qmul(qr, q), gamma * m[part])
        };
        let wm = w.means[r];
        let wq = w.quats[r];
        let wl = w.log_scales[r];
        loss += wm[0] as f64 * mean.x + wm[1] as f64 * mean.y + wm[2] as f64 * mean.z;
        loss += (0..4).map(|a| wq[a] as f64 * quat[a]).sum::<f64>();
        loss += (0..3).map(|a| wl[a] as f64 * ls[3 * i + a]).sum::<f64>();
        loss += w.opacity_logits[r] as f64 * logits[i];
        loss += w.opacity_scale[r] as f64 * scale;
        for c in 0..sh_out * 3 {
            loss += w.sh[r * sh_out * 3 + c] as f64 * sh[i * sh_coeffs * 3 + c];
        }
    }
    loss
}

fn random_weights(r: &mut impl Rng, n: usize, sh_out: usize) -> Gradients {
    let mut w = Gradients::zeros(n, sh_out);
    let mut u = || r.random_range(-1.0f32..1.0);
    w.means.iter_mut().flatten().for_each(|x| *x = u());
    w.quats.iter_mut().flatten().for_each(|x| *x = u());
    w.log_scales.iter_mut().flatten().for_each(|x| *x = u());
    w.opacity_logits.iter_mut().for_each(|x| *x = u());
    w.opacity_scale.iter_mut().for_each(|x| *x = u());
    w.sh.iter_mut().for_each(|x| *x = u());
    w
}

fn analytic(grads: &ModelGrads, name: &str) -> Vec<f64> {
    let f = |v: &[f32]| v.iter().map(|&x| x as f64).collect::<Vec<_>>();
    match name {
        "means" => f(grads.means.as_flattened()),
        "quats" => f(grads.quats.as_flattened()),
        "log_scales" => f(grads.log_scales.as_flattened()),
        "opacity_logits" => f(&grads.opacity_logits),
        "sh" => f(&grads.sh),
        "part_logits" => f(&grads.part_logits),
        "screw_dir" => grads.screw_dir.as_flattened().to_vec(),
        "screw_point" => grads.screw_point.as_flattened().to_vec(),
        "gamma_logits" => f(&grads.gamma_logits),
        "angles_raw" => f(&grads.angles_raw),
        _ => unreachable!(),
    }
}

fn check_backward_against_reference(sh_degree: u32, seed: u64, angle_map: AngleMap) {
    let mut r = rng(seed);
    let screws = four_screws();
    let n_parts = screws.len() + 1;
    let mut g = gaussians(&mut r, 14, 4, n_parts, 0.4);
    // Gaussian 3's copy on screw 1 and every copy of Gaussian 5 fall below
    // the alpha cut; both must stay out of the loss and the gradients.
    g.part_logits[3 * n_parts + 2] = -9.0;
    g.opacity_logits[5] = -7.0;
    let mut angles = angles_for(&screws, &[0.7, 0.12, 0.3, -0.2]);
    angles.set_map(angle_map);
    let config = 1;
    let opts = ReplicateOptions {
        sh_degree,
        ..ReplicateOptions::default()
    };
    let (out, map, cache) = replicate(&g, &screws, &angles, config, &opts);
    out.validate().unwrap();
    assert!(!cache.is_active(2) && cache.is_active(0) && cache.is_active(3));
    // 13 visible Gaussians x (base + 3 active screws) minus one copy.
    assert_eq!(out.len(), 13 * 4 - 1);
    assert!(!map.source.contains(&5));
    assert!(
        !map.source
            .iter()
            .zip(&map.part)
            .any(|(&s, &p)| s == 3 && p == 2)
    );
    // Every kept copy is well clear of the cut, so small perturbations keep
    // the same set.
    let op = out.opacity_scale.as_ref().unwrap();
    for (k, &s) in op.iter().enumerate() {
        let a = 1.0 / (1.0 + (-out.opacity_logits[k]).exp()) * s;
        assert!(a > 2.0 * opts.min_alpha, "replica {k} alpha {a}");
    }

    let sh_out = out.sh_coeffs;
    let weights = random_weights(&mut r, out.len(), sh_out);
    let grads = backward(&g, &screws, &angles, config, &map, &cache, &weights);

    let layout = Layout {
        kinds: screws.kinds(),
        map: angle_map,
        fixed: screws.items.iter().map(|s| s.fixed_confidence).collect(),
        n_parts,
        sh_coeffs: g.sh_coeffs,
        sh_out,
    };
    let mut flat = flatten(&g, &screws, &angles, config);
    let loss = |f: &Flat| reference_loss(f, &layout, &map, &weights);
    let h = 1e-5;
    for &(name, start, len) in &flat.groups.clone() {
        let a = analytic(&grads, name);
        assert_eq!(a.len(), len, "{name}");
        let fd: Vec<f64> = (start..start + len)
            .map(|k| {
                let x0 = flat.x[k];
                flat.x[k] = x0 + h;
                let lp = loss(&flat);
                flat.x[k] = x0 - h;
                let lm = loss(&flat);
                flat.x[k] = x0;
                (lp - lm) / (2.0 * h)
            })
            .collect();
        let scale = fd.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        for k in 0..len {
            let err = (a[k] - fd[k]).abs();
            assert!(
                err <= 2e-4 * scale + 1e-3 * fd[k].abs() + 1e-9,
                "degree {sh_degree}, {name}[{k}]: analytic {} vs finite difference {} (group max {scale})",
                a[k],
                fd[k]
            );
        }
        assert!(scale > 1e-3, "{name} has no gradient");
    }
    // Specific zeros: the inactive screw, the fixed confidence, the dropped
    // Gaussian and, at degree 0, the SH bands that are not rendered.
    assert_eq!(grads.screw_dir[2], [0.0; 3]);
    assert_eq!(grads.screw_point[2], [0.0; 3]);
    assert_eq!(grads.angles_raw[2], 0.0);
    assert_eq!(grads.gamma_logits[2], 0.0);
    assert_eq!(grads.gamma_logits[3], 0.0);
    assert_eq!(grads.means[5], [0.0; 3]);
    // Prismatic screws do not use their point.
    assert_eq!(grads.screw_point[1], [0.0; 3]);
    assert_eq!(grads.screw_point[3], [0.0; 3]);
    // Only the direction of `dir` matters, so its gradient is tangent.
    for j in [0, 1, 3] {
        let x = DVec3::from_array(screws.items[j].dir);
        let d = DVec3::from_array(grads.screw_dir[j]);
        assert!(d.dot(x).abs() <= 1e-9 * d.length(), "screw {j}");
    }
    if sh_degree == 0 {
        assert!(
            grads
                .sh
                .chunks(12)
                .all(|c| c[3..].iter().all(|&x| x == 0.0))
        );
    }
}

#[test]
fn backward_matches_f64_finite_differences() {
    check_backward_against_reference(1, 11, AngleMap::Linear);
}

#[test]
fn backward_matches_f64_finite_differences_official_angle_map() {
    check_backward_against_reference(1, 13, AngleMap::Sigmoid);
}

#[test]
fn backward_matches_f64_finite_differences_degree_0() {
    check_backward_against_reference(0, 12, AngleMap::Linear);
}

// ---------------------------------------------------------------------------
// Properties of the replicated Gaussians.

fn all_copies() -> ReplicateOptions {
    ReplicateOptions {
        min_alpha: 0.0,
        ..ReplicateOptions::default()
    }
}

#[test]
fn opacity_multipliers_sum_as_in_the_paper() {
    let mut r = rng(2);
    let mut screws = four_screws();
    screws.items[2].gamma_logit = 1.0; // make every screw active
    let g = gaussians(&mut r, 30, 1, 5, 0.4);
    let angles = angles_for(&screws, &[0.2, 0.1, -0.4, 0.05]);
    let (out, map, _) = replicate(&g, &screws, &angles, 1, &all_copies());
    assert_eq!(out.len(), 30 * 5);
    let scale = out.opacity_scale.as_ref().unwrap();
    for i in 0..30 {
        let m = g.part_probs(i);
        let expected = m[0] + (0..4).map(|j| screws.gamma(j) * m[j + 1]).sum::<f32>();
        let got: f32 = (0..out.len())
            .filter(|&k| map.source[k] == i as u32)
            .map(|k| scale[k])
            .sum();
        assert!((got - expected).abs() < 1e-6);
    }
    // With every confidence at 1 the copies share exactly the opacity.
    let fixed = Screws {
        items: screws
            .items
            .iter()
            .map(|s| ScrewPrimitive::fixed(s.screw()))
            .collect(),
    };
    let (out, map, _) = replicate(&g, &fixed, &angles, 1, &all_copies());
    let scale = out.opacity_scale.as_ref().unwrap();
    for i in 0..30 {
        let got: f32 = (0..out.len())
            .filter(|&k| map.source[k] == i as u32)
            .map(|k| scale[k])
            .sum();
        assert!((got - 1.0).abs() < 1e-6);
    }
}

#[test]
fn gaussian_on_a_revolute_axis_stays_put() {
    let q = DVec3::new(0.1, -0.2, 0.05);
    let axis = DVec3::new(0.2, 0.7, -0.4).normalize();
    let screws = Screws {
        items: vec![ScrewPrimitive::new(Screw::revolute(axis, q), 0.9)],
    };
    let on_axis = q + axis * 0.3;
    let mut g = PartGaussians::empty(1, 2);
    let p = on_axis.as_vec3().to_array();
    g.push(
        p,
        [1.0, 0.0, 0.0, 0.0],
        [-3.0; 3],
        1.0,
        &[0.0; 3],
        &[0.0, 0.0],
    );
    g.push(
        [0.3, 0.3, 0.3],
        [1.0, 0.0, 0.0, 0.0],
        [-3.0; 3],
        1.0,
        &[0.0; 3],
        &[0.0, 0.0],
    );
    for theta in [-1.2, 0.4, 1.5] {
        let mut angles = JointAngles::for_screws(1, &screws);
        angles.set_angle(0, 0, theta);
        let (out, map, _) = replicate(&g, &screws, &angles, 0, &ReplicateOptions::default());
        assert_eq!(map.part, vec![0, 1, 0, 1]);
        let moved = DVec3::from_array(out.means[1].map(|x| x as f64));
        assert!(moved.distance(on_axis) < 1e-6, "theta {theta}: {moved}");
        // The off-axis Gaussian keeps its distance to the axis and turns by theta.
        let off = DVec3::new(0.3, 0.3, 0.3);
        let m = DVec3::from_array(out.means[3].map(|x| x as f64));
        let radial = |p: DVec3| {
            let d = p - q;
            d - axis * d.dot(axis)
        };
        let (a, b) = (radial(off), radial(m));
        assert!((a.length() - b.length()).abs() < 1e-6);
        let ang = a.cross(b).dot(axis).atan2(a.dot(b));
        assert!((ang - angles.angle(0, 0)).abs() < 1e-5);
        // The copy's orientation is the axis rotation.
        let qr = out.quats[3];
        let expected = glam::DQuat::from_axis_angle(axis, angles.angle(0, 0));
        let got = glam::DQuat::from_xyzw(qr[1] as f64, qr[2] as f64, qr[3] as f64, qr[0] as f64);
        assert!(got.dot(expected).abs() > 1.0 - 1e-6);
        let f = out.sh_frame.as_ref().unwrap();
        assert_eq!(f[0], [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
        let rm = glam::DMat3::from_quat(expected);
        for (row, chunk) in f[3].chunks(3).enumerate() {
            for (c, &v) in chunk.iter().enumerate() {
                assert!((v as f64 - rm.row(row)[c]).abs() < 1e-6);
            }
        }
    }
}

#[test]
fn prismatic_copies_translate_by_theta_v() {
    let dir = DVec3::new(0.3, -0.4, 0.2).normalize();
    let screws = Screws {
        items: vec![ScrewPrimitive::new(Screw::prismatic(dir), 0.9)],
    };
    let mut r = rng(5);
    let g = gaussians(&mut r, 20, 4, 2, 0.4);
    let mut angles = JointAngles::for_screws(1, &screws);
    angles.set_angle(0, 0, -0.17);
    let theta = angles.angle(0, 0);
    let (out, map, _) = replicate(&g, &screws, &angles, 0, &all_copies());
    assert!(out.sh_frame.is_none(), "no rotation, no SH frames");
    for k in 0..out.len() {
        let i = map.source[k] as usize;
        let shift = if map.part[k] == 1 {
            dir * theta
        } else {
            DVec3::ZERO
        };
        let expected = DVec3::from_array(g.means[i].map(|x| x as f64)) + shift;
        let got = DVec3::from_array(out.means[k].map(|x| x as f64));
        assert!(got.distance(expected) < 1e-6);
        assert_eq!(out.quats[k], g.quats[i]);
        assert_eq!(out.log_scales[k], g.log_scales[i]);
    }
}

#[test]
fn faint_copies_are_dropped() {
    let screws = Screws {
        items: vec![ScrewPrimitive::new(Screw::prismatic(DVec3::X), 0.9)],
    };
    let mut g = PartGaussians::empty(1, 2);
    // opacity 0.5: the base copy (m = 0.99995) stays, the moved one
    // (0.9 * 4.5e-5) goes.
    g.push(
        [0.0; 3],
        [1.0, 0.0, 0.0, 0.0],
        [-3.0; 3],
        0.0,
        &[0.0; 3],
        &[5.0, -5.0],
    );
    // opacity sigmoid(-6) = 0.0025 < 1/255: nothing is left.
    g.push(
        [0.1; 3],
        [1.0, 0.0, 0.0, 0.0],
        [-3.0; 3],
        -6.0,
        &[0.0; 3],
        &[0.0, 0.0],
    );
    // Uniform parts, opacity 0.5: both copies stay.
    g.push(
        [0.2; 3],
        [1.0, 0.0, 0.0, 0.0],
        [-3.0; 3],
        0.0,
        &[0.0; 3],
        &[0.0, 0.0],
    );
    let angles = JointAngles::for_screws(1, &screws);
    let (out, map, cache) = replicate(&g, &screws, &angles, 0, &ReplicateOptions::default());
    assert_eq!(map.source, vec![0, 2, 2]);
    assert_eq!(map.part, vec![0, 0, 1]);
    assert_eq!(cache.offsets(), &[0, 1, 1, 3]);
    assert_eq!(out.labels.as_ref().unwrap().ids, map.part);
    assert_eq!(out.labels.as_ref().unwrap().count, 2);
    // With no cut every copy is made.
    let (out, _, _) = replicate(&g, &screws, &angles, 0, &all_copies());
    assert_eq!(out.len(), 6);
}

#[test]
fn unconfident_screws_are_not_replicated() {
    let mut screws = four_screws();
    let mut r = rng(8);
    let g = gaussians(&mut r, 40, 1, 5, 0.4);
    let angles = angles_for(&screws, &[0.2, 0.1, 0.3, 0.1]);
    for gamma in [0.05f32, 0.1] {
        let l = (gamma / (1.0 - gamma)).ln();
        screws.items[0].gamma_logit = l;
        let (out, map, cache) = replicate(&g, &screws, &angles, 1, &all_copies());
        // gamma(0) may round just above 0.1; the rule is gamma > active_gamma.
        let active = screws.gamma(0) > 0.1;
        assert_eq!(cache.is_active(0), active);
        assert_eq!(map.part.contains(&1), active);
        assert!(!map.part.contains(&3), "screw 2 has confidence 0.05");
        assert_eq!(out.labels.as_ref().unwrap().count, 5);
    }
}

fn bits(g: &Gaussians) -> Vec<u32> {
    let mut v: Vec<u32> = g.means.as_flattened().iter().map(|x| x.to_bits()).collect();
    v.extend(g.quats.as_flattened().iter().map(|x| x.to_bits()));
    v.extend(g.log_scales.as_flattened().iter().map(|x| x.to_bits()));
    v.extend(g.opacity_logits.iter().map(|x| x.to_bits()));
    v.extend(g.sh.iter().map(|x| x.to_bits()));
    v.extend(
        g.opacity_scale
            .as_ref()
            .unwrap()
            .iter()
            .map(|x| x.to_bits()),
    );
    v.extend(
        g.sh_frame
            .as_ref()
            .unwrap()
            .as_flattened()
            .iter()
            .map(|x| x.to_bits()),
    );
    v
}

fn grad_bits(g: &ModelGrads) -> Vec<u64> {
    let mut v: Vec<u64> = g
        .means
        .as_flattened()
        .iter()
        .map(|x| x.to_bits() as u64)
        .collect();
    v.extend(g.quats.as_flattened().iter().map(|x| x.to_bits() as u64));
    v.extend(
        g.log_scales
            .as_flattened()
            .iter()
            .map(|x| x.to_bits() as u64),
    );
    v.extend(g.opacity_logits.iter().map(|x| x.to_bits() as u64));
    v.extend(g.sh.iter().map(|x| x.to_bits() as u64));
    v.extend(g.part_logits.iter().map(|x| x.to_bits() as u64));
    v.extend(g.screw_dir.as_flattened().iter().map(|x| x.to_bits()));
    v.extend(g.screw_point.as_flattened().iter().map(|x| x.to_bits()));
    v.extend(g.gamma_logits.iter().map(|x| x.to_bits() as u64));
    v.extend(g.angles_raw.iter().map(|x| x.to_bits() as u64));
    v
}

#[test]
fn deterministic_whatever_the_thread_count() {
    let mut r = rng(9);
    let screws = four_screws();
    // Several chunks, with part logits spread enough that some copies drop.
    let mut g = gaussians(&mut r, 5000, 9, 5, 0.5);
    for l in &mut g.part_logits {
        *l *= 4.0;
    }
    let angles = angles_for(&screws, &[0.4, -0.1, 0.2, 0.1]);
    let opts = ReplicateOptions {
        sh_degree: 2,
        ..ReplicateOptions::default()
    };
    let run = || {
        let (out, map, cache) = replicate(&g, &screws, &angles, 1, &opts);
        let w = random_weights(&mut rng(10), out.len(), out.sh_coeffs);
        let grads = backward(&g, &screws, &angles, 1, &map, &cache, &w);
        (bits(&out), map, grad_bits(&grads), out.len())
    };
    let a = run();
    let b = run();
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let c = one.install(run);
    let three = rayon::ThreadPoolBuilder::new()
        .num_threads(3)
        .build()
        .unwrap();
    let d = three.install(run);
    assert!(a.3 < 5000 * 4 && a.3 > 5000 * 2, "{} replicas", a.3);
    for other in [&b, &c, &d] {
        assert!(a.0 == other.0 && a.1 == other.1 && a.2 == other.2);
    }
}

#[test]
fn parsimony_matches_finite_differences() {
    let screws = four_screws();
    let beta = 0.002;
    let (loss, grad) = parsimony(&screws, beta);
    // Mean over the three learnable screws.
    let expected: f64 = [0usize, 1, 2]
        .iter()
        .map(|&j| (screws.gamma(j) as f64 + 1e-10).sqrt())
        .sum::<f64>()
        * beta as f64
        / 3.0;
    assert!((loss as f64 - expected).abs() < 1e-9);
    assert_eq!(grad[3], 0.0);
    for (j, &d) in grad.iter().enumerate().take(3) {
        let h = 1e-2f32;
        let mut p = screws.clone();
        let mut m = screws.clone();
        p.items[j].gamma_logit += h;
        m.items[j].gamma_logit -= h;
        let fd = (parsimony(&p, beta).0 as f64 - parsimony(&m, beta).0 as f64) / (2.0 * h as f64);
        assert!(
            (fd - d as f64).abs() < 1e-3 * d.abs() as f64 + 1e-9,
            "{fd} vs {d}"
        );
    }
    let spawn = Screws {
        items: vec![ScrewPrimitive::fixed(Screw::prismatic(DVec3::Y))],
    };
    assert_eq!(parsimony(&spawn, beta), (0.0, vec![0.0]));
}
