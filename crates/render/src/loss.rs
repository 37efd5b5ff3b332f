//! The 3DGS photometric loss `(1 - lambda) L1 + lambda (1 - SSIM)` with its
//! analytic image gradient, and PSNR.
//!
//! SSIM follows 3DGS's `ssim()`: per channel, an 11x11 Gaussian window with
//! sigma 1.5 applied as a zero-padded "same" convolution, `C1 = 0.01^2`,
//! `C2 = 0.03^2`, and the mean of the SSIM map over channels and pixels.
//! L1 is the mean absolute difference. Images are `[y][x][channel]` RGB.
//!
//! Gradient: with `s = f(mu_x, E[x^2], E[xy])` per pixel, dSSIM/dx is
//! `K(ds/dmu) + 2 x K(ds/dE[x^2]) + y K(ds/dE[xy])` divided by the value
//! count, where `K` is the same (symmetric, zero-padded) filter, so the
//! whole loss costs eight separable filterings per channel.

use crate::error::RenderError;
use rayon::prelude::*;
use std::ops::{Add, Div, Mul, Sub};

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
}

impl Real for f32 {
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
    tmp.clear();
    tmp.resize(w * h, zero);
    pad.clear();
    pad.resize(w + 2 * r, zero);
    for y in 0..h {
        pad[r..r + w].copy_from_slice(&src[y * w..(y + 1) * w]);
        let row = &mut tmp[y * w..(y + 1) * w];
        for (j, &kj) in k.iter().enumerate() {
            for (o, &p) in row.iter_mut().zip(&pad[j..j + w]) {
                *o = *o + kj * p;
            }
        }
    }
    out.fill(zero);
    for y in 0..h {
        let row = &mut out[y * w..(y + 1) * w];
        for (j, &kj) in k.iter().enumerate() {
            let sy = y as isize + j as isize - r as isize;
            if sy < 0 || sy >= h as isize {
                continue;
            }
            let sy = sy as usize;
            for (o, &p) in row.iter_mut().zip(&tmp[sy * w..(sy + 1) * w]) {
                *o = *o + kj * p;
            }
        }
    }
}

fn check<T: Real>(render: &[T], target: &[T], w: usize, h: usize) -> Result<(), RenderError> {
    let n = w * h * 3;
    for (name, img) in [("render", render), ("target", target)] {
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
    }
    Ok(())
}

fn planes<T: Real>(img: &[T], w: usize, h: usize) -> [Vec<T>; 3] {
    std::array::from_fn(|c| (0..w * h).map(|i| img[i * 3 + c]).collect())
}

/// Mean SSIM and, when `grad` is set, dSSIM/d(render) for one channel.
fn ssim_channel<T: Real>(x: &[T], y: &[T], w: usize, h: usize, grad: Option<&mut [T]>) -> T {
    let n = w * h;
    let (mut tmp, mut pad) = (Vec::new(), Vec::new());
    let mut f = |src: &[T]| {
        let mut o = vec![T::of(0.0); n];
        filter(src, w, h, &mut o, &mut tmp, &mut pad);
        o
    };
    let sq = |a: &[T], b: &[T]| a.iter().zip(b).map(|(&p, &q)| p * q).collect::<Vec<T>>();
    let mu1 = f(x);
    let mu2 = f(y);
    let m11 = f(&sq(x, x));
    let m22 = f(&sq(y, y));
    let m12 = f(&sq(x, y));
    let (c1, c2) = (T::of(SSIM_C1), T::of(SSIM_C2));
    let two = T::of(2.0);
    let mut total = T::of(0.0);
    let want_grad = grad.is_some();
    let (mut g_mu, mut g_11, mut g_12) = if want_grad {
        (
            vec![T::of(0.0); n],
            vec![T::of(0.0); n],
            vec![T::of(0.0); n],
        )
    } else {
        (Vec::new(), Vec::new(), Vec::new())
    };
    for i in 0..n {
        let (u1, u2) = (mu1[i], mu2[i]);
        let s1 = m11[i] - u1 * u1;
        let s2 = m22[i] - u2 * u2;
        let s12 = m12[i] - u1 * u2;
        let a1 = two * u1 * u2 + c1;
        let a2 = two * s12 + c2;
        let b1 = u1 * u1 + u2 * u2 + c1;
        let b2 = s1 + s2 + c2;
        let s = (a1 * a2) / (b1 * b2);
        total = total + s;
        if want_grad {
            let d_s1 = T::of(0.0) - s / b2;
            let d_s12 = two * a1 / (b1 * b2);
            let d_mu_direct = two * u2 * a2 / (b1 * b2) - s * two * u1 / b1;
            g_mu[i] = d_mu_direct - two * u1 * d_s1 - u2 * d_s12;
            g_11[i] = d_s1;
            g_12[i] = d_s12;
        }
    }
    if let Some(out) = grad {
        let k_mu = f(&g_mu);
        let k_11 = f(&g_11);
        let k_12 = f(&g_12);
        for i in 0..n {
            out[i] = k_mu[i] + two * x[i] * k_11[i] + y[i] * k_12[i];
        }
    }
    total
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
    let per_channel: Vec<(T, Vec<T>)> = (0..3)
        .into_par_iter()
        .map(|c| {
            let mut g = if with_grad {
                vec![T::of(0.0); n]
            } else {
                Vec::new()
            };
            let s = ssim_channel(&xs[c], &ys[c], w, h, with_grad.then_some(&mut g[..]));
            (s, g)
        })
        .collect();
    let ssim_sum: T = per_channel.iter().map(|(s, _)| *s).sum();
    let l1_sum: T = render
        .iter()
        .zip(target)
        .map(|(&a, &b)| if a > b { a - b } else { b - a })
        .sum();
    let one = T::of(1.0);
    let loss = (one - lambda) * l1_sum / count + lambda * (one - ssim_sum / count);
    let mut grad = Vec::new();
    if with_grad {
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
                grad[i * 3 + c] = l1w * sign - sw * per_channel[c].1[i];
            }
        }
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
    let total: f64 = (0..3)
        .into_par_iter()
        .map(|c| ssim_channel(&xs[c], &ys[c], w, h, None).to_f64())
        .sum();
    Ok((total / (3 * w * h) as f64) as f32)
}

/// Peak signal-to-noise ratio in dB for values in `[0, 1]`:
/// `10 log10(1 / MSE)`; infinite for identical images.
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
    Ok(-10.0 * mse.log10())
}
