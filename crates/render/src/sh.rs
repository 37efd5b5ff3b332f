//! Real spherical harmonics up to degree 3 in the 3DGS convention, with
//! the gradient of every basis function with respect to the (unit) direction.

pub(crate) const C0: f32 = 0.282_094_8;
pub(crate) const C1: f32 = 0.488_602_5;
pub(crate) const C2: [f32; 5] = [
    1.092_548_4,
    -1.092_548_4,
    0.315_391_57,
    -1.092_548_4,
    0.546_274_2,
];
pub(crate) const C3: [f32; 7] = [
    -0.590_043_6,
    2.890_611_4,
    -0.457_045_8,
    0.373_176_33,
    -0.457_045_8,
    1.445_305_7,
    -0.590_043_6,
];

/// Basis values `b[k]` for the first `n` (1, 4, 9 or 16) functions at unit
/// direction `(x, y, z)`; the rest of `b` is left untouched.
#[inline(always)]
pub(crate) fn basis(n: usize, [x, y, z]: [f32; 3], b: &mut [f32; 16]) {
    b[0] = C0;
    if n <= 1 {
        return;
    }
    b[1] = -C1 * y;
    b[2] = C1 * z;
    b[3] = -C1 * x;
    if n <= 4 {
        return;
    }
    let (xx, yy, zz) = (x * x, y * y, z * z);
    b[4] = C2[0] * x * y;
    b[5] = C2[1] * y * z;
    b[6] = C2[2] * (2.0 * zz - xx - yy);
    b[7] = C2[3] * x * z;
    b[8] = C2[4] * (xx - yy);
    if n <= 9 {
        return;
    }
    b[9] = C3[0] * y * (3.0 * xx - yy);
    b[10] = C3[1] * x * y * z;
    b[11] = C3[2] * y * (4.0 * zz - xx - yy);
    b[12] = C3[3] * z * (2.0 * zz - 3.0 * xx - 3.0 * yy);
    b[13] = C3[4] * x * (4.0 * zz - xx - yy);
    b[14] = C3[5] * z * (xx - yy);
    b[15] = C3[6] * x * (xx - 3.0 * yy);
}

/// `sum_k w[k] * grad b_k(d)` for the first `n` basis functions: the
/// gradient of a weighted sum of the basis with respect to the direction
/// (treated as a free 3-vector; normalisation is chained by the caller).
#[inline(always)]
pub(crate) fn basis_grad_dot(n: usize, [x, y, z]: [f32; 3], w: &[f32; 16]) -> [f32; 3] {
    let mut g = [0.0f32; 3];
    if n <= 1 {
        return g;
    }
    g[0] += -C1 * w[3];
    g[1] += -C1 * w[1];
    g[2] += C1 * w[2];
    if n <= 4 {
        return g;
    }
    let (xx, yy, zz) = (x * x, y * y, z * z);
    g[0] += C2[0] * y * w[4] + C2[3] * z * w[7] + 2.0 * C2[4] * x * w[8] - 2.0 * C2[2] * x * w[6];
    g[1] += C2[0] * x * w[4] + C2[1] * z * w[5] - 2.0 * C2[2] * y * w[6] - 2.0 * C2[4] * y * w[8];
    g[2] += C2[1] * y * w[5] + 4.0 * C2[2] * z * w[6] + C2[3] * x * w[7];
    if n <= 9 {
        return g;
    }
    g[0] += C3[0] * 6.0 * x * y * w[9] + C3[1] * y * z * w[10]
        - C3[2] * 2.0 * x * y * w[11]
        - C3[3] * 6.0 * x * z * w[12]
        + C3[4] * (4.0 * zz - 3.0 * xx - yy) * w[13]
        + C3[5] * 2.0 * x * z * w[14]
        + C3[6] * 3.0 * (xx - yy) * w[15];
    g[1] += C3[0] * 3.0 * (xx - yy) * w[9]
        + C3[1] * x * z * w[10]
        + C3[2] * (4.0 * zz - xx - 3.0 * yy) * w[11]
        - C3[3] * 6.0 * y * z * w[12]
        - C3[4] * 2.0 * x * y * w[13]
        - C3[5] * 2.0 * y * z * w[14]
        - C3[6] * 6.0 * x * y * w[15];
    g[2] += C3[1] * x * y * w[10]
        + C3[2] * 8.0 * y * z * w[11]
        + C3[3] * (6.0 * zz - 3.0 * xx - 3.0 * yy) * w[12]
        + C3[4] * 8.0 * x * z * w[13]
        + C3[5] * (xx - yy) * w[14];
    g
}
