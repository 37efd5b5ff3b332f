//! The photometric loss: value against a direct implementation, gradient
//! against finite differences in f64, and PSNR.

mod common;

use common::rng;
use rand::Rng;
use screwsplat_render::loss::{SSIM_C1, SSIM_C2, loss_and_grad_generic};
use screwsplat_render::{RenderError, SsimTarget, loss_and_grad, psnr, ssim, ssim_to};

fn image(seed: u64, w: usize, h: usize) -> Vec<f64> {
    let mut r = rng(seed);
    // Smooth structure plus noise, like a render.
    (0..w * h * 3)
        .map(|i| {
            let (p, c) = (i / 3, i % 3);
            let (x, y) = ((p % w) as f64, (p / w) as f64);
            (0.5 + 0.3 * (0.3 * x + 0.2 * y + c as f64).sin() + r.random_range(-0.15..0.15))
                .clamp(0.0, 1.0)
        })
        .collect()
}

/// SSIM by direct 2D convolution with zero padding, written independently.
fn ssim_direct(a: &[f64], b: &[f64], w: usize, h: usize) -> f64 {
    let g: Vec<f64> = (0..11)
        .map(|i| (-((i as f64 - 5.0).powi(2)) / 4.5).exp())
        .collect();
    let s: f64 = g.iter().sum();
    let g: Vec<f64> = g.iter().map(|v| v / s).collect();
    let mut total = 0.0;
    for c in 0..3 {
        for y in 0..h {
            for x in 0..w {
                let (mut m1, mut m2, mut s11, mut s22, mut s12) = (0.0, 0.0, 0.0, 0.0, 0.0);
                for dy in 0..11 {
                    for dx in 0..11 {
                        let (sx, sy) = (x as isize + dx as isize - 5, y as isize + dy as isize - 5);
                        if sx < 0 || sy < 0 || sx >= w as isize || sy >= h as isize {
                            continue;
                        }
                        let k = g[dx] * g[dy];
                        let i = (sy as usize * w + sx as usize) * 3 + c;
                        m1 += k * a[i];
                        m2 += k * b[i];
                        s11 += k * a[i] * a[i];
                        s22 += k * b[i] * b[i];
                        s12 += k * a[i] * b[i];
                    }
                }
                let (v1, v2, v12) = (s11 - m1 * m1, s22 - m2 * m2, s12 - m1 * m2);
                total += ((2.0 * m1 * m2 + SSIM_C1) * (2.0 * v12 + SSIM_C2))
                    / ((m1 * m1 + m2 * m2 + SSIM_C1) * (v1 + v2 + SSIM_C2));
            }
        }
    }
    total / (3 * w * h) as f64
}

#[test]
fn ssim_matches_direct_convolution() {
    let (w, h) = (23, 17);
    let a = image(1, w, h);
    let b = image(2, w, h);
    let direct = ssim_direct(&a, &b, w, h);
    let af: Vec<f32> = a.iter().map(|&v| v as f32).collect();
    let bf: Vec<f32> = b.iter().map(|&v| v as f32).collect();
    let fast = ssim(&af, &bf, w, h).unwrap() as f64;
    assert!((fast - direct).abs() < 1e-5, "{fast} vs {direct}");
    let (loss, _) = loss_and_grad_generic(&a, &b, w, h, 0.2, false).unwrap();
    let l1 = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).sum::<f64>() / a.len() as f64;
    assert!((loss - (0.8 * l1 + 0.2 * (1.0 - direct))).abs() < 1e-12);
}

#[test]
fn loss_gradient_matches_finite_differences() {
    let (w, h) = (19, 14);
    let a = image(3, w, h);
    let b = image(4, w, h);
    let (_, grad) = loss_and_grad_generic(&a, &b, w, h, 0.2, true).unwrap();
    let step = 1e-7;
    let mut x = a.clone();
    let scale = grad.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for i in 0..x.len() {
        let orig = x[i];
        x[i] = orig + step;
        let lp = loss_and_grad_generic(&x, &b, w, h, 0.2, false).unwrap().0;
        x[i] = orig - step;
        let lm = loss_and_grad_generic(&x, &b, w, h, 0.2, false).unwrap().0;
        x[i] = orig;
        let fd = (lp - lm) / (2.0 * step);
        assert!(
            (fd - grad[i]).abs() <= 1e-5 * scale,
            "value {i}: analytic {} vs finite difference {fd}",
            grad[i]
        );
    }
    // The f32 path agrees with the f64 one.
    let af: Vec<f32> = a.iter().map(|&v| v as f32).collect();
    let bf: Vec<f32> = b.iter().map(|&v| v as f32).collect();
    let (l32, g32) = loss_and_grad(&af, &bf, w, h, 0.2).unwrap();
    let (l64, _) = loss_and_grad_generic(&a, &b, w, h, 0.2, false).unwrap();
    assert!((l32 as f64 - l64).abs() < 1e-6);
    for (p, q) in g32.iter().zip(&grad) {
        assert!((*p as f64 - q).abs() < 1e-4 * scale);
    }
}

#[test]
fn identical_images() {
    let (w, h) = (16, 12);
    let a: Vec<f32> = image(5, w, h).iter().map(|&v| v as f32).collect();
    let (loss, grad) = loss_and_grad(&a, &a, w, h, 0.2).unwrap();
    assert!(loss.abs() < 1e-6);
    assert!(grad.iter().all(|g| g.abs() < 1e-6));
    assert!((ssim(&a, &a, w, h).unwrap() - 1.0).abs() < 1e-6);
    assert_eq!(psnr(&a, &a).unwrap(), screwsplat_render::PSNR_CAP_DB);
}

#[test]
fn psnr_of_known_error() {
    let a = vec![0.5f32; 300];
    let b = vec![0.6f32; 300];
    assert!((psnr(&a, &b).unwrap() - 20.0).abs() < 1e-4);
}

#[test]
fn ssim_to_a_prepared_target_is_ssim_bit_for_bit() {
    let (w, h) = (37, 29);
    let t: Vec<f32> = image(3, w, h).iter().map(|&v| v as f32).collect();
    let target = SsimTarget::new(&t, w, h).unwrap();
    for seed in 4..9 {
        let a: Vec<f32> = image(seed, w, h).iter().map(|&v| v as f32).collect();
        let (plain, prepared) = (ssim(&a, &t, w, h).unwrap(), ssim_to(&a, &target).unwrap());
        assert_eq!(plain.to_bits(), prepared.to_bits(), "seed {seed}");
    }
    assert_eq!(ssim_to(&t, &target).unwrap(), ssim(&t, &t, w, h).unwrap());
    assert!(matches!(
        ssim_to(&t[..30], &target),
        Err(RenderError::ImageSize { name: "render", .. })
    ));
    let mut bad = t.clone();
    bad[5] = f32::INFINITY;
    assert_eq!(
        SsimTarget::new(&bad, w, h).unwrap_err(),
        RenderError::NonFinite {
            tensor: "target",
            index: 1
        }
    );
}

#[test]
fn rejects_bad_images() {
    let a = vec![0.5f32; 3 * 4 * 4];
    let mut b = a.clone();
    assert!(matches!(
        loss_and_grad(&a, &b[..10], 4, 4, 0.2),
        Err(RenderError::ImageSize { .. })
    ));
    // An image without pixels, whatever its claimed width.
    for (w, h) in [(0, 0), (0, 4), (4, 0)] {
        assert!(matches!(
            loss_and_grad(&[], &[], w, h, 0.2),
            Err(RenderError::ImageSize { expected: 3, .. })
        ));
        assert!(ssim(&[], &[], w, h).is_err());
        assert!(SsimTarget::new(&[], w, h).is_err());
    }
    b[7] = f32::NAN;
    assert_eq!(
        loss_and_grad(&a, &b, 4, 4, 0.2).unwrap_err(),
        RenderError::NonFinite {
            tensor: "target",
            index: 2
        }
    );
}
