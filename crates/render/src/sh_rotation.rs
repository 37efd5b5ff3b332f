//! Rotating SH coefficients with their Gaussian: the coefficients that draw
//! in the world frame what others draw in a rotated frame, for splats
//! exported without their part's rotation baked into the view direction.

/// The renderer's real SH basis (the 3DGS convention) in f64, bands 1 to
/// 3; index `k - 1` for coefficient `k`.
pub fn basis_f64(d: [f64; 3]) -> [f64; 15] {
    const C1: f64 = 0.488_602_511_902_919_9;
    const C2: [f64; 5] = [
        1.092_548_430_592_079_3,
        -1.092_548_430_592_079_3,
        0.315_391_565_252_520_05,
        -1.092_548_430_592_079_3,
        0.546_274_215_296_039_6,
    ];
    const C3: [f64; 7] = [
        -0.590_043_589_926_643_5,
        2.890_611_442_640_554,
        -0.457_045_799_464_465_8,
        0.373_176_332_590_115_4,
        -0.457_045_799_464_465_8,
        1.445_305_721_320_277,
        -0.590_043_589_926_643_5,
    ];
    let [x, y, z] = d;
    let (xx, yy, zz) = (x * x, y * y, z * z);
    [
        -C1 * y,
        C1 * z,
        -C1 * x,
        C2[0] * x * y,
        C2[1] * y * z,
        C2[2] * (2.0 * zz - xx - yy),
        C2[3] * x * z,
        C2[4] * (xx - yy),
        C3[0] * y * (3.0 * xx - yy),
        C3[1] * x * y * z,
        C3[2] * y * (4.0 * zz - xx - yy),
        C3[3] * z * (2.0 * zz - 3.0 * xx - 3.0 * yy),
        C3[4] * x * (4.0 * zz - xx - yy),
        C3[5] * z * (xx - yy),
        C3[6] * x * (xx - 3.0 * yy),
    ]
}

/// Per band `l = 1..3`, the matrix `X_l` (row-major, `(2l+1)^2`) with
/// `sum_k (X c)_k b_k(d) = sum_k c_k b_k(R^T d)` for every direction `d`:
/// the coefficients that draw in the world frame what `c` draws in the
/// frame `R` (local to world), where the renderer evaluates `R^T d`.
#[derive(Debug, Clone)]
pub struct ShRotation {
    bands: [Vec<f64>; 3],
}

impl ShRotation {
    /// Bands are closed under rotation, so a least-squares fit over enough
    /// well-spread directions is exact (up to rounding) and needs no
    /// Wigner matrices.
    pub fn for_frame(f: &[f32; 9]) -> Self {
        const N: usize = 32;
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        let dirs: Vec<[f64; 3]> = (0..N)
            .map(|i| {
                let z = 1.0 - 2.0 * (i as f64 + 0.5) / N as f64;
                let r = (1.0 - z * z).sqrt();
                let a = golden * i as f64;
                [r * a.cos(), r * a.sin(), z]
            })
            .collect();
        let r: [f64; 9] = f.map(f64::from);
        // `(R^T d)_i = sum_j R[j][i] d_j`.
        let rt = |d: [f64; 3]| [0, 1, 2].map(|i| r[i] * d[0] + r[3 + i] * d[1] + r[6 + i] * d[2]);
        let b: Vec<[f64; 15]> = dirs.iter().map(|&d| basis_f64(d)).collect();
        let bt: Vec<[f64; 15]> = dirs.iter().map(|&d| basis_f64(rt(d))).collect();
        let band = |o: usize, m: usize| -> Vec<f64> {
            // Normal equations (B^T B) X = B^T Bt on this band's columns.
            let mut a = vec![0.0; m * m];
            let mut rhs = vec![0.0; m * m];
            for n in 0..N {
                for p in 0..m {
                    for q in 0..m {
                        a[p * m + q] += b[n][o + p] * b[n][o + q];
                        rhs[p * m + q] += b[n][o + p] * bt[n][o + q];
                    }
                }
            }
            solve(&mut a, &mut rhs, m);
            rhs
        };
        Self {
            bands: [band(0, 3), band(3, 5), band(8, 7)],
        }
    }

    /// Rotates the coefficients of one Gaussian (`[coeff][channel]`,
    /// `coeffs` per channel) in place.
    pub fn apply(&self, sh: &mut [f32], coeffs: usize) {
        for (bi, (o, m)) in [(1usize, 3usize), (4, 5), (9, 7)].into_iter().enumerate() {
            if o + m > coeffs {
                break;
            }
            let x = &self.bands[bi];
            for c in 0..3 {
                let src: Vec<f64> = (0..m).map(|q| sh[(o + q) * 3 + c] as f64).collect();
                for p in 0..m {
                    let v: f64 = (0..m).map(|q| x[p * m + q] * src[q]).sum();
                    sh[(o + p) * 3 + c] = v as f32;
                }
            }
        }
    }
}

/// Solves `A X = B` for `m x m` matrices in place (`B` becomes `X`), by
/// Gauss-Jordan elimination with partial pivoting; `A` is a well
/// conditioned Gram matrix here.
fn solve(a: &mut [f64], b: &mut [f64], m: usize) {
    for col in 0..m {
        let piv = (col..m)
            .max_by(|&i, &j| a[i * m + col].abs().total_cmp(&a[j * m + col].abs()))
            .unwrap_or(col);
        if piv != col {
            for k in 0..m {
                a.swap(piv * m + k, col * m + k);
                b.swap(piv * m + k, col * m + k);
            }
        }
        let d = a[col * m + col];
        for k in 0..m {
            a[col * m + k] /= d;
            b[col * m + k] /= d;
        }
        for row in 0..m {
            if row == col {
                continue;
            }
            let f = a[row * m + col];
            if f == 0.0 {
                continue;
            }
            for k in 0..m {
                a[row * m + k] -= f * a[col * m + k];
                b[row * m + k] -= f * b[col * m + k];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn eval_sh(sh: &[f32], coeffs: usize, c: usize, d: [f64; 3]) -> f64 {
        let b = basis_f64(d);
        let mut v = crate::sh::C0 as f64 * sh[c] as f64;
        for k in 1..coeffs {
            v += b[k - 1] * sh[k * 3 + c] as f64;
        }
        v
    }

    #[test]
    fn sh_rotation_draws_the_rotated_colour() {
        let q = glam::DQuat::from_axis_angle(glam::DVec3::new(0.3, -0.8, 0.5).normalize(), 1.1);
        let m = glam::DMat3::from_quat(q);
        // Row-major local-to-world frame.
        let f: [f32; 9] = m.transpose().to_cols_array().map(|x| x as f32);
        let rot = ShRotation::for_frame(&f);
        let sh: Vec<f32> = (0..48)
            .map(|i| ((i * 37 % 17) as f32 - 8.0) * 0.05)
            .collect();
        let mut out = sh.clone();
        rot.apply(&mut out, 16);
        for i in 0..20 {
            let a = i as f64 * 0.7;
            let d = glam::DVec3::new(a.cos(), a.sin(), (i as f64 * 0.3).sin()).normalize();
            let local = m.transpose() * d;
            for c in 0..3 {
                let want = eval_sh(&sh, 16, c, local.to_array());
                let got = eval_sh(&out, 16, c, d.to_array());
                assert!((want - got).abs() < 1e-5, "{want} vs {got}");
            }
        }
    }
}
