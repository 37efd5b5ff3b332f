//! The CPU rasterizer against an independent implementation of 3D Gaussian
//! splatting: `tests/fixtures/torch_raster/make_fixture.py` renders three
//! small scenes in float64 with gsplat's pure-PyTorch projection and SH
//! functions and a brute-force torch blend written from the 3DGS formulas,
//! and stores, per scene, the inputs, the projection of every Gaussian, the
//! RGB, alpha and depth images, and autograd's gradients of a fixed scalar
//! `L = sum(Wrgb rgb) + sum(Wa alpha) + sum(Wd depth)`.
//!
//! Checked here, for every scene:
//! - the images (absolute difference; depth relative to its value, or to 1
//!   where it is smaller);
//! - the screen radius of every Gaussian (exactly) and which are culled;
//! - the projection, which the crate does not expose: each visible Gaussian
//!   is rendered alone on black and the quadratic `ln alpha(x, y)` is fitted
//!   over its unclamped pixels, giving the 2D centre, the conic and the
//!   opacity; its colour is `rgb / alpha` and its depth the depth image;
//! - the gradients with respect to every parameter the backward pass returns
//!   (means, quaternions, log-scales, opacity logits and multipliers, SH
//!   coefficients) and the screen-space gradient `mean2d`, per element
//!   against a tolerance relative to the element and to the tensor's largest
//!   value.
//!
//! The fixture follows our documented conventions where they differ from
//! gsplat's (alpha clamp 0.99, the opacity-aware extent); the script's
//! docstring lists them and refuses scenes where f32 rounding could flip a
//! discrete decision, so differences here are rounding only.

use screwsplat_math::{Camera, Intrinsics, Rigid};
use screwsplat_render::{CpuBackend, Gaussians, ImageGrads, RasterBackend, RasterConfig};
use std::collections::HashMap;
use std::path::PathBuf;

/// Largest absolute difference allowed in RGB and alpha.
const IMAGE_TOL: f64 = 1e-5;
/// Largest difference allowed in expected depth, relative to the depth.
const DEPTH_TOL: f64 = 1e-5;
/// Gradient tolerance: `|ours - ref| <= GRAD_RTOL |ref| + GRAD_ATOL max|ref|`.
const GRAD_RTOL: f64 = 1e-4;
const GRAD_ATOL: f64 = 2e-5;
/// Projection recovered from single-Gaussian renders: centre in pixels,
/// conic relative to its larger diagonal entry, opacity relative, colour
/// absolute (depth uses `DEPTH_TOL`).
const MEAN2D_TOL: f64 = 1e-4;
const CONIC_RTOL: f64 = 1e-5;
const OPACITY_RTOL: f64 = 1e-5;
const COLOUR_TOL: f64 = 1e-5;

/// One fixture file: named arrays of float64.
struct Fixture {
    name: String,
    arrays: HashMap<String, Vec<f64>>,
}

impl Fixture {
    fn load(name: &str) -> Self {
        let path: PathBuf = [
            env!("CARGO_MANIFEST_DIR"),
            "tests",
            "fixtures",
            "torch_raster",
            &format!("{name}.txt"),
        ]
        .iter()
        .collect();
        let text = std::fs::read_to_string(&path)
            .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
        let mut tokens = text
            .lines()
            .filter(|l| !l.trim_start().starts_with('#'))
            .flat_map(str::split_whitespace);
        let mut arrays = HashMap::new();
        while let Some(key) = tokens.next() {
            let count: usize = tokens
                .next()
                .and_then(|c| c.parse().ok())
                .unwrap_or_else(|| panic!("{name}: no count after {key}"));
            let values: Vec<f64> = (0..count)
                .map(|_| {
                    tokens
                        .next()
                        .and_then(|v| v.parse().ok())
                        .unwrap_or_else(|| panic!("{name}: {key} is short or malformed"))
                })
                .collect();
            assert!(
                arrays.insert(key.to_string(), values).is_none(),
                "{name}: {key} twice"
            );
        }
        Self {
            name: name.to_string(),
            arrays,
        }
    }

    fn get(&self, key: &str) -> &[f64] {
        self.arrays
            .get(key)
            .unwrap_or_else(|| panic!("{}: no {key} in the fixture", self.name))
    }

    fn f32s<const N: usize>(&self, key: &str) -> Vec<[f32; N]> {
        self.get(key)
            .chunks_exact(N)
            .map(|c| std::array::from_fn(|k| c[k] as f32))
            .collect()
    }

    fn camera(&self) -> Camera {
        let size = self.get("size");
        let k = self.get("intrinsics");
        let m = self.get("world_to_camera");
        let rows: [[f64; 4]; 4] = std::array::from_fn(|r| std::array::from_fn(|c| m[r * 4 + c]));
        Camera::new(
            Intrinsics {
                fx: k[0],
                fy: k[1],
                cx: k[2],
                cy: k[3],
                width: size[0] as u32,
                height: size[1] as u32,
            },
            Rigid::from_rows(rows).expect("fixture pose is a rigid transform"),
        )
    }

    /// Our default settings with the scene's background, after checking
    /// that the fixture was made with the same constants.
    fn config(&self) -> RasterConfig {
        let d = RasterConfig::default();
        let ours = [
            d.eps2d,
            d.near,
            d.far,
            d.alpha_min,
            d.alpha_max,
            d.transmittance_min,
            d.max_extent_sigma,
        ];
        for (name, (&a, &b)) in [
            "eps2d",
            "near",
            "far",
            "alpha_min",
            "alpha_max",
            "transmittance_min",
            "max_extent_sigma",
        ]
        .iter()
        .zip(ours.iter().zip(self.get("config")))
        {
            assert_eq!(
                a, b as f32,
                "{}: the fixture's {name} is not our default",
                self.name
            );
        }
        let bg = self.get("background");
        RasterConfig {
            background: [bg[0] as f32, bg[1] as f32, bg[2] as f32],
            ..d
        }
    }

    fn gaussians(&self) -> Gaussians {
        let layout = self.get("sh_layout");
        Gaussians {
            means: self.f32s("means"),
            quats: self.f32s("quats"),
            log_scales: self.f32s("log_scales"),
            opacity_logits: self
                .get("opacity_logits")
                .iter()
                .map(|&v| v as f32)
                .collect(),
            sh: self.get("sh").iter().map(|&v| v as f32).collect(),
            sh_coeffs: layout[0] as usize,
            sh_degree: layout[1] as u32,
            opacity_scale: self
                .arrays
                .get("opacity_scale")
                .map(|s| s.iter().map(|&v| v as f32).collect()),
            ..Gaussians::default()
        }
    }
}

/// The loss weights of the fixture script: splitmix64 of
/// `(seed * 4 + image) << 32 | index`, top 23 bits mapped to `[-1, 1)`.
fn weights(seed: u64, image: u64, n: usize) -> Vec<f32> {
    let splitmix = |x: u64| {
        let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    };
    let stream = (seed * 4 + image) << 32;
    (0..n as u64)
        .map(|i| (((splitmix(stream | i) >> 41) as f64 - 4194304.0) / 4194304.0) as f32)
        .collect()
}

/// Largest absolute difference.
fn max_diff(ours: &[f32], theirs: &[f64]) -> f64 {
    assert_eq!(ours.len(), theirs.len());
    ours.iter()
        .zip(theirs)
        .map(|(&a, &b)| (a as f64 - b).abs())
        .fold(0.0, f64::max)
}

/// Checks one gradient tensor element by element; returns the largest
/// difference relative to the tensor's largest reference value, and the
/// largest fraction of the tolerance used.
fn check_grad(scene: &str, name: &str, ours: &[f32], theirs: &[f64]) -> (f64, f64) {
    assert_eq!(ours.len(), theirs.len(), "{scene}: {name} length");
    let scale = theirs.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    assert!(scale > 0.0, "{scene}: reference {name} is identically zero");
    let (mut worst, mut used) = (0.0f64, 0.0f64);
    for (k, (&a, &b)) in ours.iter().zip(theirs).enumerate() {
        let err = (a as f64 - b).abs();
        let tol = GRAD_RTOL * b.abs() + GRAD_ATOL * scale;
        assert!(
            err <= tol,
            "{scene}: {name}[{k}] is {a:e}, reference {b:e} (largest {scale:e})"
        );
        worst = worst.max(err / scale);
        used = used.max(err / tol);
    }
    (worst, used)
}

/// Least-squares fit of `ln alpha = A u^2 + B u v + C v^2 + D u + E v + F`
/// (u, v relative to `origin`); `None` when the system is singular.
fn fit_quadratic(samples: &[(f64, f64, f64)], origin: (f64, f64)) -> Option<[f64; 6]> {
    let mut m = [[0.0f64; 7]; 6];
    for &(x, y, l) in samples {
        let (u, v) = (x - origin.0, y - origin.1);
        let f = [u * u, u * v, v * v, u, v, 1.0];
        for r in 0..6 {
            for c in 0..6 {
                m[r][c] += f[r] * f[c];
            }
            m[r][6] += f[r] * l;
        }
    }
    // Gaussian elimination with partial pivoting.
    for col in 0..6 {
        let piv = (col..6).max_by(|&a, &b| m[a][col].abs().total_cmp(&m[b][col].abs()))?;
        if m[piv][col].abs() < 1e-12 * m[col][col].abs().max(1.0) {
            return None;
        }
        m.swap(col, piv);
        let pivot = m[col];
        for (r, row) in m.iter_mut().enumerate() {
            if r != col {
                let f = row[col] / pivot[col];
                for (dst, src) in row[col..].iter_mut().zip(&pivot[col..]) {
                    *dst -= f * src;
                }
            }
        }
    }
    Some(std::array::from_fn(|k| m[k][6] / m[k][k]))
}

/// What the fit of one lone Gaussian recovers.
struct Recovered {
    mean2d: [f64; 2],
    conic: [f64; 3],
    opacity: f64,
    colour: [f64; 3],
    depth: f64,
}

/// Renders Gaussian `i` alone on black and recovers its projection, or
/// `None` if too few of its pixels are usable for the fit.
fn recover(g: &Gaussians, i: usize, cam: &Camera, cfg: &RasterConfig) -> Option<Recovered> {
    let mut one = Gaussians::empty(g.sh_degree);
    one.sh_coeffs = g.sh_coeffs;
    let s = g.sh_coeffs * 3;
    one.push(
        g.means[i],
        g.quats[i],
        g.log_scales[i],
        g.opacity_logits[i],
        &g.sh[i * s..(i + 1) * s],
    );
    one.opacity_scale = g.opacity_scale.as_ref().map(|o| vec![o[i]]);
    let cfg = RasterConfig {
        background: [0.0; 3],
        ..*cfg
    };
    let img = CpuBackend.forward(&one, cam, &cfg).unwrap().images;
    let w = img.width as usize;
    let mut samples = Vec::new();
    let (mut best, mut best_alpha) = (0, 0.0f32);
    for (p, &a) in img.alpha.iter().enumerate() {
        if a > best_alpha {
            (best, best_alpha) = (p, a);
        }
        // Away from the 1/255 cut and the 0.99 clamp.
        if a > 1.5 * cfg.alpha_min && a < 0.98 {
            let (x, y) = ((p % w) as f64 + 0.5, (p / w) as f64 + 0.5);
            samples.push((x, y, (a as f64).ln()));
        }
    }
    let distinct = |f: fn(&(f64, f64, f64)) -> f64| {
        let mut v: Vec<i64> = samples.iter().map(|s| f(s) as i64).collect();
        v.sort_unstable();
        v.dedup();
        v.len()
    };
    if samples.len() < 12 || distinct(|s| s.0) < 3 || distinct(|s| s.1) < 3 {
        return None;
    }
    let n = samples.len() as f64;
    let origin = (
        samples.iter().map(|s| s.0).sum::<f64>() / n,
        samples.iter().map(|s| s.1).sum::<f64>() / n,
    );
    let [a, b, c, d, e, f] = fit_quadratic(&samples, origin)?;
    // -sigma = -(ca/2) u^2 - cb u v - (cc/2) v^2 + (ca mu + cb mv) u + ...
    let (ca, cb, cc) = (-2.0 * a, -b, -2.0 * c);
    let det = ca * cc - cb * cb;
    let mu = (cc * d - cb * e) / det;
    let mv = (ca * e - cb * d) / det;
    let ln_op = f + 0.5 * ca * mu * mu + cb * mu * mv + 0.5 * cc * mv * mv;
    let rgb = &img.rgb[best * 3..best * 3 + 3];
    Some(Recovered {
        mean2d: [mu + origin.0, mv + origin.1],
        conic: [ca, cb, cc],
        opacity: ln_op.exp(),
        colour: std::array::from_fn(|k| rgb[k] as f64 / best_alpha as f64),
        depth: img.depth[best] as f64,
    })
}

fn check_scene(name: &str) {
    let fx = Fixture::load(name);
    let cam = fx.camera();
    let cfg = fx.config();
    let g = fx.gaussians();
    let n = g.len();
    let (w, h) = (
        cam.intrinsics.width as usize,
        cam.intrinsics.height as usize,
    );

    // Images.
    let fwd = CpuBackend.forward(&g, &cam, &cfg).unwrap();
    let img = &fwd.images;
    let d_rgb = max_diff(&img.rgb, fx.get("rgb"));
    let d_alpha = max_diff(&img.alpha, fx.get("alpha"));
    let d_depth = img
        .depth
        .iter()
        .zip(fx.get("depth"))
        .map(|(&a, &b)| (a as f64 - b).abs() / b.max(1.0))
        .fold(0.0, f64::max);
    assert!(d_rgb <= IMAGE_TOL, "{name}: rgb differs by {d_rgb:e}");
    assert!(d_alpha <= IMAGE_TOL, "{name}: alpha differs by {d_alpha:e}");
    assert!(d_depth <= DEPTH_TOL, "{name}: depth differs by {d_depth:e}");
    assert!(
        fx.get("alpha").iter().any(|&a| a > 0.5),
        "{name}: nearly empty image"
    );

    // Culling and radii.
    let visible = fx.get("visible");
    let radius = fx.get("radius");
    for i in 0..n {
        assert_eq!(
            fwd.radii[i] as f64, radius[i],
            "{name}: radius of Gaussian {i}"
        );
        assert_eq!(
            fwd.radii[i] > 0,
            visible[i] > 0.5,
            "{name}: visibility of {i}"
        );
    }
    let n_visible = visible.iter().filter(|&&v| v > 0.5).count();
    assert_eq!(fwd.stats.visible, n_visible, "{name}: visible count");

    // Projection, through lone renders.
    let (m2d, conics, depths) = (fx.get("means2d"), fx.get("conics"), fx.get("depths"));
    let (opac, cols) = (fx.get("opacities"), fx.get("colours"));
    let (mut d_mean, mut d_conic, mut d_op, mut d_col, mut d_z) =
        (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
    let mut fitted = 0;
    for i in (0..n).filter(|&i| visible[i] > 0.5) {
        let Some(r) = recover(&g, i, &cam, &cfg) else {
            continue;
        };
        fitted += 1;
        for k in 0..2 {
            d_mean = d_mean.max((r.mean2d[k] - m2d[i * 2 + k]).abs());
        }
        let conic = &conics[i * 3..i * 3 + 3];
        let cscale = conic[0].abs().max(conic[2].abs());
        for (a, b) in r.conic.iter().zip(conic) {
            d_conic = d_conic.max((a - b).abs() / cscale);
        }
        d_op = d_op.max((r.opacity - opac[i]).abs() / opac[i]);
        for k in 0..3 {
            d_col = d_col.max((r.colour[k] - cols[i * 3 + k]).abs());
        }
        d_z = d_z.max((r.depth - depths[i]).abs() / depths[i]);
    }
    assert!(
        fitted * 4 >= n_visible * 3,
        "{name}: only {fitted} of {n_visible} projections could be recovered"
    );
    assert!(
        d_mean <= MEAN2D_TOL,
        "{name}: 2D centre differs by {d_mean:e} px"
    );
    assert!(
        d_conic <= CONIC_RTOL,
        "{name}: conic differs by {d_conic:e} (relative)"
    );
    assert!(
        d_op <= OPACITY_RTOL,
        "{name}: opacity differs by {d_op:e} (relative)"
    );
    assert!(d_col <= COLOUR_TOL, "{name}: colour differs by {d_col:e}");
    assert!(
        d_z <= DEPTH_TOL,
        "{name}: depth differs by {d_z:e} (relative)"
    );

    // Gradients.
    let seed = fx.get("seed")[0] as u64;
    let w_rgb = weights(seed, 0, w * h * 3);
    let w_alpha = weights(seed, 1, w * h);
    let w_depth: Vec<f32> = weights(seed, 2, w * h).iter().map(|v| v / 4.0).collect();
    let dot = |a: &[f32], b: &[f32]| {
        a.iter()
            .zip(b)
            .map(|(&x, &y)| x as f64 * y as f64)
            .sum::<f64>()
    };
    let loss = dot(&img.rgb, &w_rgb) + dot(&img.alpha, &w_alpha) + dot(&img.depth, &w_depth);
    let ref_loss = fx.get("loss")[0];
    let d_loss = (loss - ref_loss).abs() / ref_loss.abs().max(1.0);
    assert!(d_loss < 1e-5, "{name}: loss {loss} vs {ref_loss}");
    let grads = CpuBackend
        .backward(
            &g,
            &cam,
            &cfg,
            &fwd,
            &ImageGrads {
                rgb: &w_rgb,
                alpha: Some(&w_alpha),
                depth: Some(&w_depth),
            },
        )
        .unwrap();
    let flat = |v: &[[f32; 3]]| v.iter().flatten().copied().collect::<Vec<f32>>();
    let quats: Vec<f32> = grads.quats.iter().flatten().copied().collect();
    let mean2d: Vec<f32> = grads.mean2d.iter().flatten().copied().collect();
    let report = [
        (
            "means",
            check_grad(name, "means", &flat(&grads.means), fx.get("grad_means")),
        ),
        (
            "quats",
            check_grad(name, "quats", &quats, fx.get("grad_quats")),
        ),
        (
            "log_scales",
            check_grad(
                name,
                "log_scales",
                &flat(&grads.log_scales),
                fx.get("grad_log_scales"),
            ),
        ),
        (
            "opacity_logits",
            check_grad(
                name,
                "opacity_logits",
                &grads.opacity_logits,
                fx.get("grad_opacity_logits"),
            ),
        ),
        (
            "opacity_scale",
            check_grad(
                name,
                "opacity_scale",
                &grads.opacity_scale,
                fx.get("grad_opacity_scale"),
            ),
        ),
        ("sh", check_grad(name, "sh", &grads.sh, fx.get("grad_sh"))),
        (
            "mean2d",
            check_grad(name, "mean2d", &mean2d, fx.get("grad_mean2d")),
        ),
    ];
    println!(
        "{name}: {n} Gaussians, {n_visible} visible, {fitted} projections fitted; \
         rgb {d_rgb:.1e}, alpha {d_alpha:.1e}, depth {d_depth:.1e} (rel), loss {d_loss:.1e} (rel); \
         centre {d_mean:.1e} px, conic {d_conic:.1e}, opacity {d_op:.1e}, colour {d_col:.1e}, \
         depth {d_z:.1e}"
    );
    for (k, (v, used)) in report {
        println!("{name}: grad {k}: {v:.1e} of the largest, {used:.2} of the tolerance");
    }
}

#[test]
fn matches_torch_on_degree_zero_scene() {
    check_scene("dc_small");
}

#[test]
fn matches_torch_on_anisotropic_degree_three_scene() {
    check_scene("sh3_anisotropic");
}

#[test]
fn matches_torch_on_dense_opaque_scene() {
    check_scene("dense_opaque");
}
