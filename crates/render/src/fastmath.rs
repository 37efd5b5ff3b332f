//! A branch-free `exp` that the compiler can vectorise.
//!
//! `f32::exp` is a library call, which stops the 8-pixel loops from being
//! vectorised. This version (Cody-Waite range reduction and the degree-5
//! polynomial of Cephes' `expf`) has a relative error below 2e-7 over the
//! range the rasterizer uses, far inside the 1e-4 tolerance against the f64
//! reference.

/// How `a * b + c` is evaluated: fused where the CPU has FMA (the AVX2
/// kernels), as two operations elsewhere (a software `fma` would be slow).
pub(crate) trait MulAdd {
    /// `a * b + c`.
    fn mul_add(a: f32, b: f32, c: f32) -> f32;
}

/// Fused multiply-add; only used inside functions compiled with FMA enabled.
pub(crate) struct Fused;

impl MulAdd for Fused {
    #[inline(always)]
    fn mul_add(a: f32, b: f32, c: f32) -> f32 {
        a.mul_add(b, c)
    }
}

/// Separate multiply and add.
pub(crate) struct Unfused;

impl MulAdd for Unfused {
    #[inline(always)]
    fn mul_add(a: f32, b: f32, c: f32) -> f32 {
        a * b + c
    }
}

/// `exp(x)`, with `x` clamped to `[-60, 88]`: below -60 the result stays at
/// `exp(-60)` (9e-27), so products of it with alphas and transmittances
/// never become subnormal (which is slow), at no visible cost; above 88 it
/// saturates near `f32::MAX` instead of overflowing.
#[inline(always)]
pub(crate) fn fast_exp<F: MulAdd>(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    // 1.5 * 2^23: adding it rounds to an integer without a library call.
    const ROUND: f32 = 12_582_912.0;
    let x = x.clamp(-60.0, 88.0);
    let shifted = x * LOG2E + ROUND;
    let n = shifted - ROUND;
    let r = F::mul_add(-n, LN2_LO, F::mul_add(-n, LN2_HI, x));
    let p = 1.987_569_2e-4;
    let p = F::mul_add(p, r, 1.398_2e-3);
    let p = F::mul_add(p, r, 8.333_452e-3);
    let p = F::mul_add(p, r, 4.166_579_6e-2);
    let p = F::mul_add(p, r, 1.666_666_5e-1);
    let p = F::mul_add(p, r, 0.5);
    let e = F::mul_add(p, r * r, r + 1.0);
    // The integer sits in the low mantissa bits of `shifted`.
    let ni = (shifted.to_bits() as i32).wrapping_sub(ROUND.to_bits() as i32);
    let scale = f32::from_bits(((ni + 127) << 23) as u32);
    e * scale
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_std_exp() {
        let mut worst = 0.0f64;
        let mut x = -60.0f32;
        while x < 80.0 {
            let a = fast_exp::<Unfused>(x) as f64;
            let f = fast_exp::<Fused>(x) as f64;
            let b = (x as f64).exp();
            worst = worst.max(((a - b) / b).abs()).max(((f - b) / b).abs());
            x += 0.0137;
        }
        assert!(worst < 3e-7, "relative error {worst}");
    }
}
