//! Per-Gaussian EWA projection (forward) and its hand-derived vector-Jacobian
//! product (backward), in f32.

use crate::config::{CamF32, RasterConfig};
use crate::fastmath::{Unfused, fast_exp};
use crate::gaussians::{Gaussians, sh_coeffs_for_degree};
use crate::sh;

type M3 = [[f32; 3]; 3];

/// `[e(0), e(1), e(2)]` written out: `array::map` closures are not always
/// inlined, which would take them out of the AVX2-compiled callers.
macro_rules! arr3 {
    (|$k:ident| $e:expr) => {
        [
            {
                let $k = 0;
                $e
            },
            {
                let $k = 1;
                $e
            },
            {
                let $k = 2;
                $e
            },
        ]
    };
}

/// A projected Gaussian as the tile kernels read it (one cache line).
#[derive(Debug, Clone, Copy, Default)]
#[repr(C, align(64))]
pub(crate) struct Splat {
    /// Projected centre in pixels.
    pub mx: f32,
    pub my: f32,
    /// Conic (inverse 2D covariance) `[[ca, cb], [cb, cc]]`.
    pub ca: f32,
    pub cb: f32,
    pub cc: f32,
    /// Opacity `sigmoid(logit) * scale`.
    pub op: f32,
    pub col: [f32; 3],
    /// Camera-space depth.
    pub z: f32,
    /// `1 / ca` and the conic's determinant, for the row spans.
    pub inv_ca: f32,
    pub det: f32,
    /// Pixel bounding box `[bx0, bx1) x [by0, by1)`, clipped to the image.
    pub bx0: i16,
    pub bx1: i16,
    pub by0: i16,
    pub by1: i16,
    /// `2 ln(op / alpha_min)`: alpha reaches `alpha_min` where the Mahalanobis
    /// distance squared equals this (infinite without a cut-off); lets the
    /// tile kernels visit only each row's span of the ellipse.
    pub cut: f32,
}

/// Why a Gaussian produced no splat.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Cull {
    /// Outside the depth range, off screen, transparent or degenerate.
    Invisible,
    /// A scale above `max_scale`.
    HugeScale,
}

#[inline(always)]
pub(crate) fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + fast_exp::<Unfused>(-x))
}

#[inline(always)]
fn mat_mul(a: &M3, b: &M3) -> M3 {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    c
}

#[inline(always)]
fn transpose(a: &M3) -> M3 {
    let mut t = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            t[i][j] = a[j][i];
        }
    }
    t
}

#[inline(always)]
fn mat_vec(a: &M3, v: [f32; 3]) -> [f32; 3] {
    arr3!(|i| a[i][0] * v[0] + a[i][1] * v[1] + a[i][2] * v[2])
}

#[inline(always)]
fn mat_t_vec(a: &M3, v: [f32; 3]) -> [f32; 3] {
    arr3!(|j| a[0][j] * v[0] + a[1][j] * v[1] + a[2][j] * v[2])
}

/// Unit quaternion `(w, x, y, z)`, its inverse norm, and its rotation matrix.
#[inline(always)]
fn quat_rot(q: [f32; 4]) -> ([f32; 4], f32, M3) {
    let inv = 1.0 / (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let [w, x, y, z] = [q[0] * inv, q[1] * inv, q[2] * inv, q[3] * inv];
    let r = [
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
    ];
    ([w, x, y, z], inv, r)
}

/// Everything the forward and backward passes share about one Gaussian.
struct Geometry {
    pc: [f32; 3],
    s: [f32; 3],
    qn: [f32; 4],
    qinv: f32,
    rq: M3,
    m: M3,
    sigma_c: M3,
    j: [[f32; 3]; 2],
    x_clamped: bool,
    y_clamped: bool,
    /// 2D covariance with `eps2d`, `(a, b, c)`.
    cov: [f32; 3],
    det: f32,
}

#[inline(always)]
fn geometry(g: &Gaussians, i: usize, cam: &CamF32, cfg: &RasterConfig) -> Result<Geometry, Cull> {
    let pc = {
        let v = mat_vec(&cam.r, g.means[i]);
        [v[0] + cam.t[0], v[1] + cam.t[1], v[2] + cam.t[2]]
    };
    // Written so that NaN also culls.
    if !(pc[2] >= cfg.near && pc[2] <= cfg.far) {
        return Err(Cull::Invisible);
    }
    let ls = g.log_scales[i];
    let s = arr3!(|k| fast_exp::<Unfused>(ls[k]));
    if s.iter().any(|&v| !(v <= cfg.max_scale)) {
        return Err(Cull::HugeScale);
    }
    let (qn, qinv, rq) = quat_rot(g.quats[i]);
    let m = arr3!(|r| [rq[r][0] * s[0], rq[r][1] * s[1], rq[r][2] * s[2]]);
    // World covariance M M^T, then camera covariance W S W^T with W M = (W M).
    let wm = mat_mul(&cam.r, &m);
    let mut sigma_c = [[0.0f32; 3]; 3];
    for a in 0..3 {
        for b in a..3 {
            let v = wm[a][0] * wm[b][0] + wm[a][1] * wm[b][1] + wm[a][2] * wm[b][2];
            sigma_c[a][b] = v;
            sigma_c[b][a] = v;
        }
    }
    let [x, y, z] = pc;
    let rz = 1.0 / z;
    let xr = x * rz;
    let yr = y * rz;
    let x_clamped = !(xr <= cam.lim_x_pos && xr >= -cam.lim_x_neg);
    let y_clamped = !(yr <= cam.lim_y_pos && yr >= -cam.lim_y_neg);
    let tx = z * xr.clamp(-cam.lim_x_neg, cam.lim_x_pos);
    let ty = z * yr.clamp(-cam.lim_y_neg, cam.lim_y_pos);
    let j = [
        [cam.fx * rz, 0.0, -cam.fx * tx * rz * rz],
        [0.0, cam.fy * rz, -cam.fy * ty * rz * rz],
    ];
    // J Sigma_c J^T.
    let js = [mat_t_vec(&sigma_c, j[0]), mat_t_vec(&sigma_c, j[1])];
    let dot = |a: [f32; 3], b: [f32; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let a = dot(js[0], j[0]) + cfg.eps2d;
    let b = dot(js[0], j[1]);
    let c = dot(js[1], j[1]) + cfg.eps2d;
    let det = a * c - b * b;
    if !(det > 0.0) || !a.is_finite() || !c.is_finite() {
        return Err(Cull::Invisible);
    }
    Ok(Geometry {
        pc,
        s,
        qn,
        qinv,
        rq,
        m,
        sigma_c,
        j,
        x_clamped,
        y_clamped,
        cov: [a, b, c],
        det,
    })
}

/// Unit view direction in the Gaussian's SH frame and the length it had.
#[inline(always)]
fn view_dir(g: &Gaussians, i: usize, cam: &CamF32) -> ([f32; 3], f32) {
    let p = g.means[i];
    let mut u = [
        p[0] - cam.centre[0],
        p[1] - cam.centre[1],
        p[2] - cam.centre[2],
    ];
    if let Some(f) = &g.sh_frame {
        let f = &f[i];
        let r = [[f[0], f[1], f[2]], [f[3], f[4], f[5]], [f[6], f[7], f[8]]];
        u = mat_t_vec(&r, u);
    }
    let len = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
    let inv = 1.0 / len;
    ([u[0] * inv, u[1] * inv, u[2] * inv], len)
}

/// SH colour before the clamp at zero (bias 0.5 included).
#[inline(always)]
fn sh_colour(g: &Gaussians, i: usize, d: [f32; 3], b: &mut [f32; 16]) -> [f32; 3] {
    let n = sh_coeffs_for_degree(g.sh_degree);
    sh::basis(n, d, b);
    let base = i * g.sh_coeffs * 3;
    let coeffs = &g.sh[base..base + n * 3];
    let mut col = [0.5f32; 3];
    for (k, c) in coeffs.chunks_exact(3).enumerate() {
        col[0] += b[k] * c[0];
        col[1] += b[k] * c[1];
        col[2] += b[k] * c[2];
    }
    col
}

#[inline(always)]
fn opacity(g: &Gaussians, i: usize) -> (f32, f32) {
    let sig = sigmoid(g.opacity_logits[i]);
    let scale = g.opacity_scale.as_ref().map_or(1.0, |s| s[i]);
    (sig, scale)
}

/// Projects Gaussian `i`; also returns its radius in pixels (the larger of
/// the two half-extents of the bounding box).
#[inline(always)]
pub(crate) fn project(
    g: &Gaussians,
    i: usize,
    cam: &CamF32,
    cfg: &RasterConfig,
) -> Result<(Splat, u32), Cull> {
    let geo = geometry(g, i, cam, cfg)?;
    let (sig, scale) = opacity(g, i);
    let op = sig * scale;
    if !(op >= cfg.alpha_min && op > 0.0) {
        return Err(Cull::Invisible);
    }
    let extend = if cfg.alpha_min > 0.0 {
        cfg.max_extent_sigma
            .min((2.0 * (op / cfg.alpha_min).ln()).max(0.0).sqrt())
    } else {
        cfg.max_extent_sigma
    };
    let [a, b, c] = geo.cov;
    let rx = (extend * a.sqrt()).ceil();
    let ry = (extend * c.sqrt()).ceil();
    if rx <= 0.0 && ry <= 0.0 {
        return Err(Cull::Invisible);
    }
    let [x, y, z] = geo.pc;
    let mx = cam.fx * x / z + cam.cx;
    let my = cam.fy * y / z + cam.cy;
    let (w, h) = (cam.width as f32, cam.height as f32);
    if !(mx + rx > 0.0 && mx - rx < w && my + ry > 0.0 && my - ry < h) {
        return Err(Cull::Invisible);
    }
    let bx0 = (mx - rx).floor().max(0.0) as i16;
    let bx1 = (mx + rx).ceil().min(w) as i16;
    let by0 = (my - ry).floor().max(0.0) as i16;
    let by1 = (my + ry).ceil().min(h) as i16;
    if bx0 >= bx1 || by0 >= by1 {
        return Err(Cull::Invisible);
    }
    let (d, _) = view_dir(g, i, cam);
    let mut basis = [0.0f32; 16];
    let raw = sh_colour(g, i, d, &mut basis);
    let col = arr3!(|k| raw[k].max(0.0));
    let inv_det = 1.0 / geo.det;
    let (ca, cb, cc) = (c * inv_det, -b * inv_det, a * inv_det);
    Ok((
        Splat {
            mx,
            my,
            ca,
            cb,
            cc,
            inv_ca: 1.0 / ca,
            det: ca * cc - cb * cb,
            op,
            col,
            z,
            bx0,
            bx1,
            by0,
            by1,
            cut: if cfg.alpha_min > 0.0 {
                2.0 * (op / cfg.alpha_min).ln()
            } else {
                f32::INFINITY
            },
        },
        rx.max(ry) as u32,
    ))
}

/// Screen-space gradients of one Gaussian, summed over all pixels:
/// centre (2), conic `(a, b, c)` with `b` the off-diagonal counted once,
/// colour (3), opacity, and depth as blended into the depth image.
pub(crate) const G2D: usize = 10;

/// Per-Gaussian gradients written by [`backward`].
pub(crate) struct GaussGrad<'a> {
    pub mean: &'a mut [f32; 3],
    pub quat: &'a mut [f32; 4],
    pub log_scale: &'a mut [f32; 3],
    pub logit: &'a mut f32,
    pub opacity_scale: &'a mut f32,
    pub sh: &'a mut [f32],
    pub mean2d: &'a mut [f32; 2],
    pub grad2d_norm: &'a mut f32,
}

impl GaussGrad<'_> {
    /// Zero gradients, for a Gaussian that was not rendered.
    pub fn clear(self) {
        *self.mean = [0.0; 3];
        *self.quat = [0.0; 4];
        *self.log_scale = [0.0; 3];
        *self.logit = 0.0;
        *self.opacity_scale = 0.0;
        self.sh.fill(0.0);
        *self.mean2d = [0.0; 2];
        *self.grad2d_norm = 0.0;
    }
}

/// Chains screen-space gradients `v` of a visible Gaussian back to its
/// parameters.
#[inline(always)]
pub(crate) fn backward(
    g: &Gaussians,
    i: usize,
    cam: &CamF32,
    cfg: &RasterConfig,
    v: &[f32; G2D],
    out: GaussGrad<'_>,
) {
    let Ok(geo) = geometry(g, i, cam, cfg) else {
        // Only if the parameters changed since the forward pass.
        out.clear();
        return;
    };
    let [v_mx, v_my, v_ca, v_cb, v_cc, v_r, v_g, v_b, v_op, v_depth] = *v;

    // Conic = inverse(cov): dL/dcov = -P G P with G the symmetric gradient.
    let inv_det = 1.0 / geo.det;
    let [a, b, c] = geo.cov;
    let p = [[c * inv_det, -b * inv_det], [-b * inv_det, a * inv_det]];
    let gm = [[v_ca, 0.5 * v_cb], [0.5 * v_cb, v_cc]];
    let pg = [
        [
            p[0][0] * gm[0][0] + p[0][1] * gm[1][0],
            p[0][0] * gm[0][1] + p[0][1] * gm[1][1],
        ],
        [
            p[1][0] * gm[0][0] + p[1][1] * gm[1][0],
            p[1][0] * gm[0][1] + p[1][1] * gm[1][1],
        ],
    ];
    let vc00 = -(pg[0][0] * p[0][0] + pg[0][1] * p[1][0]);
    let vc01 = -(pg[0][0] * p[0][1] + pg[0][1] * p[1][1]);
    let vc11 = -(pg[1][0] * p[0][1] + pg[1][1] * p[1][1]);
    let vcov = [[vc00, vc01], [vc01, vc11]];

    // cov = J Sigma_c J^T: dSigma_c = J^T V J, dJ = 2 V J Sigma_c.
    let j = &geo.j;
    let mut v_sigma_c = [[0.0f32; 3]; 3];
    for r in 0..3 {
        for s in 0..3 {
            let mut acc = 0.0;
            for k in 0..2 {
                for l in 0..2 {
                    acc += j[k][r] * vcov[k][l] * j[l][s];
                }
            }
            v_sigma_c[r][s] = acc;
        }
    }
    let mut v_j = [[0.0f32; 3]; 2];
    for k in 0..2 {
        let vj = [
            vcov[k][0] * j[0][0] + vcov[k][1] * j[1][0],
            vcov[k][0] * j[0][1] + vcov[k][1] * j[1][1],
            vcov[k][0] * j[0][2] + vcov[k][1] * j[1][2],
        ];
        let t = mat_t_vec(&geo.sigma_c, vj);
        v_j[k] = [2.0 * t[0], 2.0 * t[1], 2.0 * t[2]];
    }

    // Camera-space centre: through the projected centre, J and the depth.
    let [x, y, z] = geo.pc;
    let rz = 1.0 / z;
    let rz2 = rz * rz;
    let rz3 = rz2 * rz;
    let (fx, fy) = (cam.fx, cam.fy);
    let mut v_pc = [
        fx * rz * v_mx,
        fy * rz * v_my,
        -(fx * x * v_mx + fy * y * v_my) * rz2 + v_depth,
    ];
    v_pc[2] += -fx * rz2 * v_j[0][0] - fy * rz2 * v_j[1][1];
    if geo.x_clamped {
        let tx = z * (x * rz).clamp(-cam.lim_x_neg, cam.lim_x_pos);
        v_pc[2] += fx * tx * rz3 * v_j[0][2];
    } else {
        v_pc[0] += -fx * rz2 * v_j[0][2];
        v_pc[2] += 2.0 * fx * x * rz3 * v_j[0][2];
    }
    if geo.y_clamped {
        let ty = z * (y * rz).clamp(-cam.lim_y_neg, cam.lim_y_pos);
        v_pc[2] += fy * ty * rz3 * v_j[1][2];
    } else {
        v_pc[1] += -fy * rz2 * v_j[1][2];
        v_pc[2] += 2.0 * fy * y * rz3 * v_j[1][2];
    }
    let mut v_mean = mat_t_vec(&cam.r, v_pc);

    // Sigma_c = W Sigma W^T -> dSigma = W^T dSigma_c W; Sigma = M M^T.
    let w = &cam.r;
    let v_sigma = mat_mul(&mat_mul(&transpose(w), &v_sigma_c), w);
    let vm = mat_mul(&v_sigma, &geo.m);
    let v_m = arr3!(|r| arr3!(|c| 2.0 * vm[r][c]));
    let mut v_rq = [[0.0f32; 3]; 3];
    let mut v_s = [0.0f32; 3];
    for r in 0..3 {
        for k in 0..3 {
            v_rq[r][k] = v_m[r][k] * geo.s[k];
            v_s[k] += geo.rq[r][k] * v_m[r][k];
        }
    }
    *out.log_scale = arr3!(|k| v_s[k] * geo.s[k]);

    // Rotation from the unit quaternion, then through the normalisation.
    let [qw, qx, qy, qz] = geo.qn;
    let gr = &v_rq;
    let v_qn = [
        2.0 * (qx * (gr[2][1] - gr[1][2])
            + qy * (gr[0][2] - gr[2][0])
            + qz * (gr[1][0] - gr[0][1])),
        2.0 * (qy * (gr[0][1] + gr[1][0])
            + qz * (gr[0][2] + gr[2][0])
            + qw * (gr[2][1] - gr[1][2])
            - 2.0 * qx * (gr[1][1] + gr[2][2])),
        2.0 * (qx * (gr[0][1] + gr[1][0])
            + qz * (gr[1][2] + gr[2][1])
            + qw * (gr[0][2] - gr[2][0])
            - 2.0 * qy * (gr[0][0] + gr[2][2])),
        2.0 * (qx * (gr[0][2] + gr[2][0])
            + qy * (gr[1][2] + gr[2][1])
            + qw * (gr[1][0] - gr[0][1])
            - 2.0 * qz * (gr[0][0] + gr[1][1])),
    ];
    let dq = v_qn[0] * qw + v_qn[1] * qx + v_qn[2] * qy + v_qn[3] * qz;
    *out.quat = [
        (v_qn[0] - dq * qw) * geo.qinv,
        (v_qn[1] - dq * qx) * geo.qinv,
        (v_qn[2] - dq * qy) * geo.qinv,
        (v_qn[3] - dq * qz) * geo.qinv,
    ];

    // Opacity.
    let (sig, scale) = opacity(g, i);
    *out.logit = v_op * scale * sig * (1.0 - sig);
    *out.opacity_scale = v_op * sig;

    // Colour: SH coefficients and, through the view direction, the centre.
    let (d, len) = view_dir(g, i, cam);
    let mut basis = [0.0f32; 16];
    let raw = sh_colour(g, i, d, &mut basis);
    let v_col = [v_r, v_g, v_b];
    let v_col = arr3!(|k| if raw[k] >= 0.0 { v_col[k] } else { 0.0 });
    let n = sh_coeffs_for_degree(g.sh_degree);
    let base = i * g.sh_coeffs * 3;
    let coeffs = &g.sh[base..base + n * 3];
    let mut wk = [0.0f32; 16];
    for k in 0..n {
        out.sh[k * 3] = basis[k] * v_col[0];
        out.sh[k * 3 + 1] = basis[k] * v_col[1];
        out.sh[k * 3 + 2] = basis[k] * v_col[2];
        wk[k] =
            coeffs[k * 3] * v_col[0] + coeffs[k * 3 + 1] * v_col[1] + coeffs[k * 3 + 2] * v_col[2];
    }
    out.sh[n * 3..].fill(0.0);
    if n > 1 {
        let vd = sh::basis_grad_dot(n, d, &wk);
        let dd = vd[0] * d[0] + vd[1] * d[1] + vd[2] * d[2];
        let inv = 1.0 / len;
        let mut vu = arr3!(|k| (vd[k] - dd * d[k]) * inv);
        if let Some(f) = &g.sh_frame {
            let f = &f[i];
            let r = [[f[0], f[1], f[2]], [f[3], f[4], f[5]], [f[6], f[7], f[8]]];
            vu = mat_vec(&r, vu);
        }
        for k in 0..3 {
            v_mean[k] += vu[k];
        }
    }
    *out.mean = v_mean;
    *out.mean2d = [v_mx, v_my];
    let nx = v_mx * 0.5 * cam.width as f32;
    let ny = v_my * 0.5 * cam.height as f32;
    *out.grad2d_norm = (nx * nx + ny * ny).sqrt();
}

/// Runs `f` compiled with AVX2 and FMA where the CPU has them. The scalar
/// per-Gaussian code gains from it too: without SSE4.1, `floor` and `ceil`
/// are library calls, and small fixed-size loops vectorise wider.
#[inline(always)]
pub(crate) fn with_avx2<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx2,fma")]
        fn run<R>(f: impl FnOnce() -> R) -> R {
            f()
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the required CPU features were detected just above.
            return unsafe { run(f) };
        }
    }
    f()
}
