//! A brute-force f64 renderer: every Gaussian at every pixel, sorted by
//! depth, with the same cut-offs as the fast path. It is the oracle of the
//! tests (the fast path must match it within 1e-4) and the function the
//! finite-difference checks differentiate. It is written independently of the
//! fast path (its own SH, projection and blending code) on purpose.

use crate::config::RasterConfig;
use crate::gaussians::Gaussians;
use glam::{DMat3, DQuat, DVec3};
use screwsplat_math::Camera;

/// [`Gaussians`] in double precision (same layout and meaning).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Gaussians64 {
    /// Centres in world coordinates.
    pub means: Vec<[f64; 3]>,
    /// `(w, x, y, z)` quaternions, not necessarily unit.
    pub quats: Vec<[f64; 4]>,
    /// Log standard deviations.
    pub log_scales: Vec<[f64; 3]>,
    /// Opacity logits.
    pub opacity_logits: Vec<f64>,
    /// SH coefficients `[gaussian][coefficient][channel]`.
    pub sh: Vec<f64>,
    /// Stored coefficients per channel.
    pub sh_coeffs: usize,
    /// Active SH degree.
    pub sh_degree: u32,
    /// Optional opacity multipliers.
    pub opacity_scale: Option<Vec<f64>>,
    /// Optional row-major SH frames.
    pub sh_frame: Option<Vec<[f64; 9]>>,
}

impl From<&Gaussians> for Gaussians64 {
    fn from(g: &Gaussians) -> Self {
        Self {
            means: g.means.iter().map(|v| v.map(f64::from)).collect(),
            quats: g.quats.iter().map(|v| v.map(f64::from)).collect(),
            log_scales: g.log_scales.iter().map(|v| v.map(f64::from)).collect(),
            opacity_logits: g.opacity_logits.iter().map(|&v| v as f64).collect(),
            sh: g.sh.iter().map(|&v| v as f64).collect(),
            sh_coeffs: g.sh_coeffs,
            sh_degree: g.sh_degree,
            opacity_scale: g
                .opacity_scale
                .as_ref()
                .map(|s| s.iter().map(|&v| v as f64).collect()),
            sh_frame: g
                .sh_frame
                .as_ref()
                .map(|f| f.iter().map(|v| v.map(f64::from)).collect()),
        }
    }
}

/// Images of the reference renderer, row-major like
/// [`crate::RenderImages`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ReferenceImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `[y][x][channel]`, background included.
    pub rgb: Vec<f64>,
    /// `1 - T_final`, computed as the sum of blending weights.
    pub alpha: Vec<f64>,
    /// Expected depth `sum(w z) / max(alpha, 1e-10)`.
    pub depth: Vec<f64>,
}

struct Proj {
    mean: [f64; 2],
    conic: [f64; 3],
    opacity: f64,
    colour: [f64; 3],
    depth: f64,
    bbox: [i64; 4],
}

/// 3DGS's real SH up to degree 3, written out as in its reference code.
fn sh_eval(deg: u32, c: &[f64], d: DVec3) -> [f64; 3] {
    const C0: f64 = 0.28209479177387814;
    const C1: f64 = 0.4886025119029199;
    const C2: [f64; 5] = [
        1.0925484305920792,
        -1.0925484305920792,
        0.31539156525252005,
        -1.0925484305920792,
        0.5462742152960396,
    ];
    const C3: [f64; 7] = [
        -0.5900435899266435,
        2.890611442640554,
        -0.4570457994644658,
        0.3731763325901154,
        -0.4570457994644658,
        1.445305721320277,
        -0.5900435899266435,
    ];
    let sh = |k: usize, ch: usize| c[k * 3 + ch];
    let (x, y, z) = (d.x, d.y, d.z);
    let mut out = [0.0; 3];
    for (ch, o) in out.iter_mut().enumerate() {
        let mut r = C0 * sh(0, ch);
        if deg > 0 {
            r += -C1 * y * sh(1, ch) + C1 * z * sh(2, ch) - C1 * x * sh(3, ch);
        }
        if deg > 1 {
            let (xx, yy, zz, xy, yz, xz) = (x * x, y * y, z * z, x * y, y * z, x * z);
            r += C2[0] * xy * sh(4, ch)
                + C2[1] * yz * sh(5, ch)
                + C2[2] * (2.0 * zz - xx - yy) * sh(6, ch)
                + C2[3] * xz * sh(7, ch)
                + C2[4] * (xx - yy) * sh(8, ch);
            if deg > 2 {
                r += C3[0] * y * (3.0 * xx - yy) * sh(9, ch)
                    + C3[1] * xy * z * sh(10, ch)
                    + C3[2] * y * (4.0 * zz - xx - yy) * sh(11, ch)
                    + C3[3] * z * (2.0 * zz - 3.0 * xx - 3.0 * yy) * sh(12, ch)
                    + C3[4] * x * (4.0 * zz - xx - yy) * sh(13, ch)
                    + C3[5] * z * (xx - yy) * sh(14, ch)
                    + C3[6] * x * (xx - 3.0 * yy) * sh(15, ch);
            }
        }
        *o = (r + 0.5).max(0.0);
    }
    out
}

fn project(g: &Gaussians64, i: usize, cam: &Camera, cfg: &RasterConfig) -> Option<Proj> {
    let k = &cam.intrinsics;
    let w2c = &cam.world_to_camera;
    let p = DVec3::from_array(g.means[i]);
    let pc = w2c.rotation * p + w2c.translation;
    if !(pc.z >= cfg.near as f64 && pc.z <= cfg.far as f64) {
        return None;
    }
    let s = DVec3::from_array(g.log_scales[i]).exp();
    if s.max_element() > cfg.max_scale as f64 {
        return None;
    }
    let q = g.quats[i];
    let rot = DMat3::from_quat(DQuat::from_xyzw(q[1], q[2], q[3], q[0]).normalize());
    let m = rot * DMat3::from_diagonal(s);
    let sigma_c = w2c.rotation * (m * m.transpose()) * w2c.rotation.transpose();
    let (fx, fy, cx, cy) = (k.fx, k.fy, k.cx, k.cy);
    let (wd, ht) = (k.width as f64, k.height as f64);
    let tan_x = 0.5 * wd / fx;
    let tan_y = 0.5 * ht / fy;
    let lim = |v: f64, neg: f64, pos: f64| v.clamp(-neg, pos);
    let tx = pc.z
        * lim(
            pc.x / pc.z,
            cx / fx + 0.3 * tan_x,
            (wd - cx) / fx + 0.3 * tan_x,
        );
    let ty = pc.z
        * lim(
            pc.y / pc.z,
            cy / fy + 0.3 * tan_y,
            (ht - cy) / fy + 0.3 * tan_y,
        );
    // Rows of the 2x3 Jacobian.
    let j0 = DVec3::new(fx / pc.z, 0.0, -fx * tx / (pc.z * pc.z));
    let j1 = DVec3::new(0.0, fy / pc.z, -fy * ty / (pc.z * pc.z));
    let a = j0.dot(sigma_c * j0) + cfg.eps2d as f64;
    let b = j0.dot(sigma_c * j1);
    let c = j1.dot(sigma_c * j1) + cfg.eps2d as f64;
    let det = a * c - b * b;
    if det <= 0.0 {
        return None;
    }
    let sig = 1.0 / (1.0 + (-g.opacity_logits[i]).exp());
    let opacity = sig * g.opacity_scale.as_ref().map_or(1.0, |v| v[i]);
    let amin = cfg.alpha_min as f64;
    if !(opacity >= amin && opacity > 0.0) {
        return None;
    }
    let cap = cfg.max_extent_sigma as f64;
    let extend = if amin > 0.0 {
        cap.min((2.0 * (opacity / amin).ln()).max(0.0).sqrt())
    } else {
        cap
    };
    let rx = (extend * a.sqrt()).ceil();
    let ry = (extend * c.sqrt()).ceil();
    if rx <= 0.0 && ry <= 0.0 {
        return None;
    }
    let mean = [fx * pc.x / pc.z + cx, fy * pc.y / pc.z + cy];
    if !(mean[0] + rx > 0.0 && mean[0] - rx < wd && mean[1] + ry > 0.0 && mean[1] - ry < ht) {
        return None;
    }
    let mut d = p - cam.center();
    if let Some(f) = &g.sh_frame {
        d = DMat3::from_cols_array(&f[i]) * d; // column-major read = R^T
    }
    let base = i * g.sh_coeffs * 3;
    let colour = sh_eval(
        g.sh_degree,
        &g.sh[base..base + g.sh_coeffs * 3],
        d.normalize(),
    );
    Some(Proj {
        mean,
        conic: [c / det, -b / det, a / det],
        opacity,
        colour,
        depth: pc.z,
        bbox: [
            (mean[0] - rx).floor() as i64,
            (mean[0] + rx).ceil() as i64,
            (mean[1] - ry).floor() as i64,
            (mean[1] + ry).ceil() as i64,
        ],
    })
}

/// Renders by brute force in f64. Inputs are assumed valid (see
/// [`Gaussians::validate`]).
pub fn render_reference(g: &Gaussians64, cam: &Camera, cfg: &RasterConfig) -> ReferenceImage {
    let mut list: Vec<(f64, usize, Proj)> = (0..g.means.len())
        .filter_map(|i| project(g, i, cam, cfg).map(|p| (p.depth, i, p)))
        .collect();
    list.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let (w, h) = (
        cam.intrinsics.width as usize,
        cam.intrinsics.height as usize,
    );
    let bg = cfg.background.map(f64::from);
    let (amin, amax, tmin) = (
        cfg.alpha_min as f64,
        cfg.alpha_max as f64,
        cfg.transmittance_min as f64,
    );
    let mut out = ReferenceImage {
        width: w as u32,
        height: h as u32,
        rgb: vec![0.0; w * h * 3],
        alpha: vec![0.0; w * h],
        depth: vec![0.0; w * h],
    };
    for y in 0..h {
        for x in 0..w {
            let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
            let mut t = 1.0;
            let mut col = [0.0; 3];
            let mut dep = 0.0;
            let mut acc = 0.0;
            for (_, _, p) in &list {
                let (xi, yi) = (x as i64, y as i64);
                if xi < p.bbox[0] || xi >= p.bbox[1] || yi < p.bbox[2] || yi >= p.bbox[3] {
                    continue;
                }
                let dx = p.mean[0] - px;
                let dy = p.mean[1] - py;
                let power =
                    0.5 * (p.conic[0] * dx * dx + p.conic[2] * dy * dy) + p.conic[1] * dx * dy;
                let alpha = amax.min(p.opacity * (-power).exp());
                if power < 0.0 || alpha < amin {
                    continue;
                }
                let next = t * (1.0 - alpha);
                if next <= tmin {
                    break;
                }
                for (c, pc) in col.iter_mut().zip(p.colour) {
                    *c += pc * alpha * t;
                }
                dep += p.depth * alpha * t;
                acc += alpha * t;
                t = next;
            }
            let i = y * w + x;
            for c in 0..3 {
                out.rgb[i * 3 + c] = col[c] + t * bg[c];
            }
            // Summed weights equal 1 - t without its cancellation.
            out.alpha[i] = acc;
            out.depth[i] = dep / acc.max(1e-10);
        }
    }
    out
}
