//! The 3DGS photometric loss `(1 - lambda) L1 + lambda (1 - SSIM)` with its
//! analytic image gradient, and PSNR.
//!
//! SSIM follows 3DGS's `ssim()`: per channel, an 11x11 Gaussian window with
//! sigma 1.5 applied as a zero-padded "same" convolution, `C1 = 0.01^2`,
//! `C2 = 0.03^2`, and the mean of the SSIM map over channels and pixels.
//! L1 is the mean absolute difference. Images are `[y][x][channel]` RGB.
//!
//! Gradient: with `s = f(E[x], E[x^2], E[xy])` per pixel, dSSIM/dx is
//! `K(ds/dmu) + 2 x K(ds/dE[x^2]) + y K(ds/dE[xy])` divided by the value
//! count, where `K` is the same (symmetric, zero-padded) filter, so the
//! whole loss costs eight separable filterings per channel.

use crate::error::RenderError;
use rayon::prelude::*;
use std::ops::{Add, Div, Mul, Sub};
use std::sync::Mutex;

/// SSIM constant `(0.01 * L)^2` for a dynamic range `L = 1`.
pub const SSIM_C1: f64 = 0.01 * 0.01;
/// SSIM constant `(0.03 * L)^2` for a dynamic range `L = 1`.
pub const SSIM_C2: f64 = 0.03 * 0.03;
/// Side of the SSIM window.
pub const SSIM_WINDOW: usize = 11;
/// Standard deviation of the SSIM window in pixels.
pub const SSIM_SIGMA: f64 = 1.5;
/// The weight of D-SSIM in 3DGS's loss.
pub const DEFAULT_LAMBDA: f32 = 0.2;

/// Scalar type the loss is written for (f32 in training, f64 in checks).
pub trait Real:
    Copy
    + 'static
    + Send
    + Sync
    + PartialOrd
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + std::iter::Sum
{
    /// Converts from f64 (constants).
    fn of(v: f64) -> Self;
    /// Converts to f64.
    fn to_f64(self) -> f64;
    /// Whether the value is finite.
    fn finite(self) -> bool;
    /// The planes kept between calls of this precision (see [`take`]).
    fn pool() -> &'static Mutex<Vec<Vec<Self>>>;
}

impl Real for f32 {
    fn pool() -> &'static Mutex<Vec<Vec<Self>>> {
        static POOL: Mutex<Vec<Vec<f32>>> = Mutex::new(Vec::new());
        &POOL
    }
    fn of(v: f64) -> Self {
        v as f32
    }
    fn to_f64(self) -> f64 {
        self as f64
    }
    fn finite(self) -> bool {
        self.is_finite()
    }
}

impl Real for f64 {
    fn pool() -> &'static Mutex<Vec<Vec<Self>>> {
        static POOL: Mutex<Vec<Vec<f64>>> = Mutex::new(Vec::new());
        &POOL
    }
    fn of(v: f64) -> Self {
        v
    }
    fn to_f64(self) -> f64 {
        self
    }
    fn finite(self) -> bool {
        self.is_finite()
    }
}

/// Most planes [`take`] keeps for reuse.
const POOL_MAX: usize = 64;

/// A plane of `len` values from the pool, or a new one. Its contents are
/// stale: every caller writes all `len` values before reading any. The loss
/// runs every step on images of one size, and a fresh plane of that size
/// would be faulted in and zeroed by the kernel again each time (a third
/// of the loss at 640x480).
fn take<T: Real>(len: usize) -> Vec<T> {
    let mut v = T::pool()
        .lock()
        .ok()
        .and_then(|mut p| p.pop())
        .unwrap_or_default();
    v.resize(len, T::of(0.0));
    v
}

/// Gives planes back to the pool.
fn give<T: Real>(planes: impl IntoIterator<Item = Vec<T>>) {
    if let Ok(mut p) = T::pool().lock() {
        for v in planes {
            if p.len() >= POOL_MAX {
                break;
            }
            p.push(v);
        }
    }
}

/// A pooled plane filled from `values` (exactly `len` of them).
fn take_from<T: Real>(len: usize, values: impl Iterator<Item = T>) -> Vec<T> {
    let mut v = take(len);
    let mut written = 0;
    for (d, x) in v.iter_mut().zip(values) {
        *d = x;
        written += 1;
    }
    // A short source would leave stale values behind.
    assert_eq!(written, len, "a pooled plane was not filled");
    v
}

/// The normalised 11-tap window of 3DGS.
fn window<T: Real>() -> [T; SSIM_WINDOW] {
    let half = (SSIM_WINDOW / 2) as f64;
    let raw: [f64; SSIM_WINDOW] = std::array::from_fn(|i| {
        (-((i as f64 - half).powi(2)) / (2.0 * SSIM_SIGMA * SSIM_SIGMA)).exp()
    });
    let sum: f64 = raw.iter().sum();
    raw.map(|v| T::of(v / sum))
}

/// Zero-padded separable "same" filtering of a `w x h` plane.
///
/// Each output value is summed in a register over the 11 taps, in tap
/// order, and stored once: per 8 lanes one store instead of eleven. The
/// input is padded with zeros (columns, then rows of the horizontal pass),
/// so every output has all 11 taps; a padded tap adds an exact zero, so the
/// sums are those of skipping it.
#[inline(always)]
fn filter<T: Real>(
    src: &[T],
    w: usize,
    h: usize,
    out: &mut [T],
    tmp: &mut Vec<T>,
    pad: &mut Vec<T>,
) {
    let k = window::<T>();
    let r = SSIM_WINDOW / 2;
    let zero = T::of(0.0);
    // Horizontal pass into rows r..r + h of tmp; r zero rows above and below.
    tmp.resize(w * (h + 2 * r), zero);
    tmp[..r * w].fill(zero);
    tmp[(r + h) * w..].fill(zero);
    pad.clear();
    pad.resize(w + 2 * r, zero);
    for (row, s) in tmp[r * w..(r + h) * w]
        .chunks_exact_mut(w)
        .zip(src.chunks_exact(w))
    {
        pad[r..r + w].copy_from_slice(s);
        taps_row(row, pad, 1, &k);
    }
    // Vertical pass: tap j of output row y is row y + j of tmp.
    for (y, row) in out.chunks_exact_mut(w).enumerate() {
        taps_row(row, &tmp[y * w..(y + 2 * r + 1) * w], w, &k);
    }
}

/// `out[x] = sum_j k[j] src[x + j * stride]` with the sum in tap order.
/// A separate function so that the slices' no-alias guarantee survives
/// inlining and the loop over `x` vectorises.
#[inline(always)]
fn taps_row<T: Real>(out: &mut [T], src: &[T], stride: usize, k: &[T; SSIM_WINDOW]) {
    let n = out.len();
    assert!(src.len() >= n + (SSIM_WINDOW - 1) * stride);
    let taps: [&[T]; SSIM_WINDOW] = std::array::from_fn(|j| &src[j * stride..j * stride + n]);
    for (x, o) in out.iter_mut().enumerate() {
        let mut acc = T::of(0.0);
        for j in 0..SSIM_WINDOW {
            acc = acc + k[j] * taps[j][x];
        }
        *o = acc;
    }
}

fn check<T: Real>(render: &[T], target: &[T], w: usize, h: usize) -> Result<(), RenderError> {
    check_one("render", render, w, h)?;
    check_one("target", target, w, h)
}

fn check_one<T: Real>(
    name: &'static str,
    img: &[T],
    w: usize,
    h: usize,
) -> Result<(), RenderError> {
    let n = w * h * 3;
    if n == 0 {
        // The filters work in rows of `w`: an empty image has none.
        return Err(RenderError::ImageSize {
            name,
            expected: 3,
            got: img.len(),
        });
    }
    if img.len() != n {
        return Err(RenderError::ImageSize {
            name,
            expected: n,
            got: img.len(),
        });
    }
    if let Some(i) = img.iter().position(|v| !v.finite()) {
        return Err(RenderError::NonFinite {
            tensor: name,
            index: i / 3,
        });
    }
    Ok(())
}

fn planes<T: Real>(img: &[T], w: usize, h: usize) -> [Vec<T>; 3] {
    std::array::from_fn(|c| take_from(w * h, (0..w * h).map(|i| img[i * 3 + c])))
}

/// Whether the AVX2 builds of the loops below can run.
fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    false
}

#[inline(always)]
fn filtered_impl<T: Real>(src: &[T], w: usize, h: usize) -> Vec<T> {
    let mut out = take(w * h);
    let (mut tmp, mut pad) = (take(w * (h + SSIM_WINDOW - 1)), Vec::new());
    filter(src, w, h, &mut out, &mut tmp, &mut pad);
    give([tmp]);
    out
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn filtered_avx2<T: Real>(src: &[T], w: usize, h: usize) -> Vec<T> {
    filtered_impl(src, w, h)
}

/// Filters one plane (a job of the parallel stages), with AVX2 where the
/// CPU has it.
fn filtered<T: Real>(src: &[T], w: usize, h: usize) -> Vec<T> {
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        // SAFETY: the required CPU features were detected.
        return unsafe { filtered_avx2(src, w, h) };
    }
    filtered_impl(src, w, h)
}

/// The filtered pointwise product of two planes.
fn filtered_product<T: Real>(a: &[T], b: &[T], w: usize, h: usize) -> Vec<T> {
    let prod = take_from(w * h, a.iter().zip(b).map(|(&p, &q)| p * q));
    let out = filtered(&prod, w, h);
    give([prod]);
    out
}

/// Sum of the SSIM map over all channels and pixels and, with `with_grad`,
/// d(sum)/d(render) as three planes. The 15 forward and 9 backward
/// filterings run as independent parallel jobs; row sums are added in a
/// fixed order, so the result does not depend on the thread count.
fn ssim_sum<T: Real>(
    xs: &[Vec<T>; 3],
    ys: &[Vec<T>; 3],
    w: usize,
    h: usize,
    with_grad: bool,
) -> (T, Option<[Vec<T>; 3]>) {
    let n = w * h;
    // Per channel: E[x], E[y], E[x^2], E[y^2], E[xy].
    let maps: Vec<Vec<T>> = (0..15)
        .into_par_iter()
        .map(|job| {
            let (c, kind) = (job / 5, job % 5);
            let (x, y) = (&xs[c], &ys[c]);
            match kind {
                0 => filtered(x, w, h),
                1 => filtered(y, w, h),
                2 => filtered_product(x, x, w, h),
                3 => filtered_product(y, y, w, h),
                _ => filtered_product(x, y, w, h),
            }
        })
        .collect();
    let refs: Vec<&[T]> = maps.iter().map(Vec::as_slice).collect();
    if !with_grad {
        let total = ssim_total(&refs, w, h);
        drop(refs);
        give(maps);
        return (total, None);
    }
    let two = T::of(2.0);
    let zero = T::of(0.0);
    // Gradient coefficients per channel and pixel: ds/dE[x], ds/dE[x^2],
    // ds/dE[xy].
    let mut coeffs: Vec<[Vec<T>; 3]> = (0..3).map(|_| [take(n), take(n), take(n)]).collect();
    // Row sums in channel-major row order, added in that fixed order.
    let row_sums: Vec<T> = coeffs
        .par_iter_mut()
        .enumerate()
        .flat_map(|(c, [gm, g1, g2])| {
            let refs = &refs;
            gm.par_chunks_mut(w)
                .zip(g1.par_chunks_mut(w))
                .zip(g2.par_chunks_mut(w))
                .enumerate()
                .map(move |(y, ((gm, g1), g2))| ssim_row(refs, c, y * w, w, Some((gm, g1, g2))))
        })
        .collect();
    let total = row_sums.into_iter().fold(zero, |a, v| a + v);
    drop(refs);
    give(maps);
    let k: Vec<Vec<T>> = (0..9)
        .into_par_iter()
        .map(|job| {
            let (c, kind) = (job / 3, job % 3);
            filtered(&coeffs[c][kind], w, h)
        })
        .collect();
    give(coeffs.into_iter().flatten());
    let grads: Vec<Vec<T>> = (0..3)
        .into_par_iter()
        .map(|c| {
            let (k_mu, k_11, k_12) = (&k[c * 3], &k[c * 3 + 1], &k[c * 3 + 2]);
            take_from(
                n,
                (0..n).map(|i| k_mu[i] + two * xs[c][i] * k_11[i] + ys[c][i] * k_12[i]),
            )
        })
        .collect();
    give(k);
    let grads: [Vec<T>; 3] = grads.try_into().unwrap_or_else(|_| unreachable!());
    (total, Some(grads))
}

/// Sum of the SSIM map over all channels and pixels from the 15 filtered
/// moment maps (per channel E[x], E[y], E[x^2], E[y^2], E[xy]); row sums
/// are added in a fixed order.
fn ssim_total<T: Real>(maps: &[&[T]], w: usize, h: usize) -> T {
    let row_sums: Vec<T> = (0..3 * h)
        .into_par_iter()
        .map(|r| ssim_row(maps, r / h, (r % h) * w, w, None))
        .collect();
    row_sums.into_iter().fold(T::of(0.0), |a, v| a + v)
}

/// Gradient coefficient rows written by [`ssim_row`].
type CoeffRows<'a, T> = (&'a mut [T], &'a mut [T], &'a mut [T]);

/// SSIM map of one row of channel `c` starting at pixel `start`; returns its
/// sum and, with `grad`, writes the row's gradient coefficients.
#[inline(always)]
fn ssim_row_impl<T: Real>(
    maps: &[&[T]],
    c: usize,
    start: usize,
    w: usize,
    grad: Option<CoeffRows<'_, T>>,
) -> T {
    {
        let m = &maps[c * 5..c * 5 + 5];
        let (c1, c2) = (T::of(SSIM_C1), T::of(SSIM_C2));
        let two = T::of(2.0);
        let zero = T::of(0.0);
        // A function, not a closure, so that it is inlined into the AVX2
        // build and the row loops vectorise.
        #[inline(always)]
        fn terms_at<T: Real>(m: &[&[T]], i: usize, c1: T, c2: T) -> (T, T, T, T, T, T) {
            let two = T::of(2.0);
            let (u1, u2) = (m[0][i], m[1][i]);
            let s1 = m[2][i] - u1 * u1;
            let s2 = m[3][i] - u2 * u2;
            let s12 = m[4][i] - u1 * u2;
            let a1 = two * u1 * u2 + c1;
            let a2 = two * s12 + c2;
            let b1 = u1 * u1 + u2 * u2 + c1;
            let b2 = s1 + s2 + c2;
            (u1, u2, a1, a2, b1, b2)
        }
        let terms = |i: usize| terms_at(m, i, c1, c2);
        let mut sum = zero;
        match grad {
            None => {
                for j in 0..w {
                    let (_, _, a1, a2, b1, b2) = terms(start + j);
                    sum = sum + (a1 * a2) / (b1 * b2);
                }
            }
            Some((gm, g1, g2)) => {
                for j in 0..w {
                    let (u1, u2, a1, a2, b1, b2) = terms(start + j);
                    let inv = T::of(1.0) / (b1 * b2);
                    let s = a1 * a2 * inv;
                    sum = sum + s;
                    // s = f(E[x], var x, cov xy); the variances chain back to
                    // the raw moments E[x^2] and E[xy].
                    let d_s1 = zero - s / b2;
                    let d_s12 = two * a1 * inv;
                    let d_mu = two * u2 * a2 * inv - s * two * u1 / b1;
                    gm[j] = d_mu - two * u1 * d_s1 - u2 * d_s12;
                    g1[j] = d_s1;
                    g2[j] = d_s12;
                }
            }
        }
        sum
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn ssim_row_avx2<T: Real>(
    maps: &[&[T]],
    c: usize,
    start: usize,
    w: usize,
    grad: Option<CoeffRows<'_, T>>,
) -> T {
    ssim_row_impl(maps, c, start, w, grad)
}

/// SSIM map of one row (see [`ssim_row_impl`]), with AVX2 where available.
fn ssim_row<T: Real>(
    maps: &[&[T]],
    c: usize,
    start: usize,
    w: usize,
    grad: Option<CoeffRows<'_, T>>,
) -> T {
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        // SAFETY: the required CPU features were detected.
        return unsafe { ssim_row_avx2(maps, c, start, w, grad) };
    }
    ssim_row_impl(maps, c, start, w, grad)
}

fn loss_generic<T: Real>(
    render: &[T],
    target: &[T],
    w: usize,
    h: usize,
    lambda: T,
    with_grad: bool,
) -> Result<(T, Vec<T>), RenderError> {
    check(render, target, w, h)?;
    let n = w * h;
    let count = T::of((3 * n) as f64);
    let xs = planes(render, w, h);
    let ys = planes(target, w, h);
    let (ssim_total, ssim_grad) = ssim_sum(&xs, &ys, w, h, with_grad);
    give(xs);
    give(ys);
    let l1_sum: T = render
        .iter()
        .zip(target)
        .map(|(&a, &b)| if a > b { a - b } else { b - a })
        .sum();
    let one = T::of(1.0);
    let loss = (one - lambda) * l1_sum / count + lambda * (one - ssim_total / count);
    let mut grad = Vec::new();
    if let Some(sg) = ssim_grad {
        grad = vec![T::of(0.0); 3 * n];
        let l1w = (one - lambda) / count;
        let sw = lambda / count;
        let zero = T::of(0.0);
        for i in 0..n {
            for c in 0..3 {
                let (a, b) = (render[i * 3 + c], target[i * 3 + c]);
                // d|a-b|/da is 0 at a == b, as in PyTorch.
                let sign = if a > b {
                    one
                } else if a < b {
                    zero - one
                } else {
                    zero
                };
                grad[i * 3 + c] = l1w * sign - sw * sg[c][i];
            }
        }
        give(sg);
    }
    Ok((loss, grad))
}

/// Loss `(1 - lambda) L1 + lambda (1 - SSIM)` of `render` against `target`
/// (both `w x h` RGB, `[y][x][channel]`) and its gradient with respect to
/// `render`, in the same layout.
pub fn loss_and_grad(
    render: &[f32],
    target: &[f32],
    w: usize,
    h: usize,
    lambda: f32,
) -> Result<(f32, Vec<f32>), RenderError> {
    loss_generic(render, target, w, h, lambda, true)
}

/// [`loss_and_grad`] in any [`Real`] precision, optionally without the
/// gradient (used by the finite-difference checks in f64).
pub fn loss_and_grad_generic<T: Real>(
    render: &[T],
    target: &[T],
    w: usize,
    h: usize,
    lambda: T,
    with_grad: bool,
) -> Result<(T, Vec<T>), RenderError> {
    loss_generic(render, target, w, h, lambda, with_grad)
}

/// Mean SSIM (3DGS's definition) of two `w x h` RGB images.
pub fn ssim(a: &[f32], b: &[f32], w: usize, h: usize) -> Result<f32, RenderError> {
    check(a, b, w, h)?;
    let (xs, ys) = (planes(a, w, h), planes(b, w, h));
    let total = ssim_sum(&xs, &ys, w, h, false).0.to_f64();
    give(xs);
    give(ys);
    Ok((total / (3 * w * h) as f64) as f32)
}

/// A target image prepared for many [`ssim_to`] measurements against it:
/// its filtered moments are computed once instead of at every call.
#[derive(Debug, Clone)]
pub struct SsimTarget {
    w: usize,
    h: usize,
    planes: [Vec<f32>; 3],
    /// Per channel, E[y] then E[y^2].
    moments: Vec<[Vec<f32>; 2]>,
}

impl SsimTarget {
    /// Prepares `target`, a `w x h` RGB image.
    pub fn new(target: &[f32], w: usize, h: usize) -> Result<Self, RenderError> {
        check_one("target", target, w, h)?;
        let planes = planes(target, w, h);
        let moments = planes
            .par_iter()
            .map(|y| {
                let sq: Vec<f32> = y.iter().map(|&q| q * q).collect();
                [filtered(y, w, h), filtered(&sq, w, h)]
            })
            .collect();
        Ok(Self {
            w,
            h,
            planes,
            moments,
        })
    }
}

/// [`ssim`] of `a` against a prepared target: the same value, bit for bit.
pub fn ssim_to(a: &[f32], target: &SsimTarget) -> Result<f32, RenderError> {
    let (w, h) = (target.w, target.h);
    check_one("render", a, w, h)?;
    let xs = planes(a, w, h);
    let own: Vec<Vec<f32>> = (0..9)
        .into_par_iter()
        .map(|job| {
            let (c, kind) = (job / 3, job % 3);
            let (x, y) = (&xs[c], &target.planes[c]);
            match kind {
                0 => filtered(x, w, h),
                1 => filtered_product(x, x, w, h),
                _ => filtered_product(x, y, w, h),
            }
        })
        .collect();
    // In the order of `ssim_sum`'s maps: E[x], E[y], E[x^2], E[y^2], E[xy].
    let maps: Vec<&[f32]> = target
        .moments
        .iter()
        .zip(own.chunks(3))
        .flat_map(|(m, o)| [&o[0][..], &m[0][..], &o[1][..], &m[1][..], &o[2][..]])
        .collect();
    let total = ssim_total(&maps, w, h).to_f64();
    drop(maps);
    give(own);
    give(xs);
    Ok((total / (3 * w * h) as f64) as f32)
}

/// PSNR given to an image that equals its target (dB): the MSE is floored
/// at [`PSNR_MSE_FLOOR`], which keeps means over views finite.
pub const PSNR_CAP_DB: f64 = 120.0;

/// The smallest MSE [`psnr`] uses.
pub const PSNR_MSE_FLOOR: f64 = 1e-12;

/// Peak signal-to-noise ratio in dB for values in `[0, 1]`:
/// `10 log10(1 / MSE)`, with the MSE (the differences taken in f64)
/// floored so that identical images give [`PSNR_CAP_DB`]. The one PSNR of
/// training logs, reports and metrics.
pub fn psnr(a: &[f32], b: &[f32]) -> Result<f64, RenderError> {
    if a.len() != b.len() || a.is_empty() {
        return Err(RenderError::ImageSize {
            name: "psnr input",
            expected: a.len(),
            got: b.len(),
        });
    }
    let mse = a
        .iter()
        .zip(b)
        .map(|(&x, &y)| {
            let d = x as f64 - y as f64;
            d * d
        })
        .sum::<f64>()
        / a.len() as f64;
    if !mse.is_finite() {
        return Err(RenderError::NonFinite {
            tensor: "psnr input",
            index: 0,
        });
    }
    Ok(-10.0 * mse.max(PSNR_MSE_FLOOR).log10())
}
