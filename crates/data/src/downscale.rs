//! Smaller copies of a dataset's images: photographs are far larger than a
//! fit needs, and the paper trains at 640x480 or below.

use crate::dataset::{Dataset, Frame};
use image::{GrayImage, Luma, Rgba, RgbaImage};
use screwsplat_math::{Camera, Intrinsics};

/// Largest factor [`Dataset::downscaled`] takes.
pub const MAX_DOWNSCALE: u32 = 32;

impl Frame {
    /// This frame with its width and height divided by `factor` (rounded
    /// down; the last pixels of a side that `factor` does not divide are
    /// dropped): each new pixel averages a `factor x factor` block, colour
    /// weighted by coverage so that composites over white keep their
    /// colour; masks are averaged; depth averages the block's surface
    /// pixels where they are at least half of it; each segmentation pixel
    /// takes the block's most common label. The camera's intrinsics scale
    /// with the image. `factor` 1 is a copy.
    pub fn downscaled(&self, factor: u32) -> Frame {
        let (w, h) = self.image.dimensions();
        let f = factor.max(1);
        let (nw, nh) = ((w / f).max(1), (h / f).max(1));
        let block = |x: u32, y: u32| {
            (y * f..((y + 1) * f).min(h))
                .flat_map(move |yy| (x * f..((x + 1) * f).min(w)).map(move |xx| (xx, yy)))
        };
        let image = RgbaImage::from_fn(nw, nh, |x, y| {
            let (mut rgb, mut a, mut n) = ([0f64; 3], 0f64, 0f64);
            for (xx, yy) in block(x, y) {
                let p = self.image.get_pixel(xx, yy).0;
                let pa = p[3] as f64;
                for c in 0..3 {
                    rgb[c] += p[c] as f64 * pa;
                }
                a += pa;
                n += 1.0;
            }
            let colour = |c: usize| {
                if a > 0.0 {
                    (rgb[c] / a).round() as u8
                } else {
                    0
                }
            };
            Rgba([colour(0), colour(1), colour(2), (a / n).round() as u8])
        });
        let mask = self.mask.as_ref().map(|m| {
            GrayImage::from_fn(nw, nh, |x, y| {
                let (s, n) = block(x, y).fold((0u32, 0u32), |(s, n), (xx, yy)| {
                    (s + m.get_pixel(xx, yy).0[0] as u32, n + 1)
                });
                Luma([((s as f64) / n as f64).round() as u8])
            })
        });
        let depth = self.depth.as_ref().map(|d| {
            let mut out = Vec::with_capacity(nw as usize * nh as usize);
            for y in 0..nh {
                for x in 0..nw {
                    let (mut s, mut hit, mut n) = (0f64, 0u32, 0u32);
                    for (xx, yy) in block(x, y) {
                        let v = d[(yy * w + xx) as usize];
                        if v > 0.0 && v.is_finite() {
                            s += v as f64;
                            hit += 1;
                        }
                        n += 1;
                    }
                    out.push(if 2 * hit >= n && hit > 0 {
                        (s / hit as f64) as f32
                    } else {
                        0.0
                    });
                }
            }
            out
        });
        let segmentation = self.segmentation.as_ref().map(|s| {
            GrayImage::from_fn(nw, nh, |x, y| {
                let mut counts = [0u32; 256];
                for (xx, yy) in block(x, y) {
                    counts[s.get_pixel(xx, yy).0[0] as usize] += 1;
                }
                let best = (0..256)
                    .max_by_key(|&l| (counts[l], std::cmp::Reverse(l)))
                    .unwrap_or(0);
                Luma([best as u8])
            })
        });
        let k = self.camera.intrinsics;
        // The kept pixels span [0, nw f) x [0, nh f) of the old ones, and
        // pixel edges stay where they were: every term divides by f.
        let f64f = f as f64;
        let camera = Camera::new(
            Intrinsics {
                fx: k.fx / f64f,
                fy: k.fy / f64f,
                cx: k.cx / f64f,
                cy: k.cy / f64f,
                width: nw,
                height: nh,
            },
            self.camera.world_to_camera,
        );
        Frame {
            name: self.name.clone(),
            camera,
            image,
            mask,
            depth,
            segmentation,
        }
    }
}

impl Dataset {
    /// The dataset with every frame (training and evaluation)
    /// [`Frame::downscaled`] by `factor`, from 1 to [`MAX_DOWNSCALE`].
    pub fn downscaled(&self, factor: u32) -> Result<Dataset, String> {
        if !(1..=MAX_DOWNSCALE).contains(&factor) {
            return Err(format!(
                "downscale factor {factor} must be from 1 to {MAX_DOWNSCALE}"
            ));
        }
        let mut out = self.clone();
        if factor == 1 {
            return Ok(out);
        }
        for c in out.configurations.iter_mut().chain(out.eval.iter_mut()) {
            for fr in c.frames.iter_mut() {
                let (w, h) = fr.image.dimensions();
                if w < factor || h < factor {
                    return Err(format!(
                        "frame {} of configuration {} is {w}x{h}, smaller than the downscale factor {factor}",
                        fr.name, c.name
                    ));
                }
                *fr = fr.downscaled(factor);
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use screwsplat_math::Rigid;

    fn frame(w: u32, h: u32) -> Frame {
        let k = Intrinsics {
            fx: 50.0,
            fy: 51.0,
            cx: w as f64 / 2.0,
            cy: h as f64 / 2.0 - 0.3,
            width: w,
            height: h,
        };
        Frame {
            name: "f".into(),
            camera: Camera::new(k, Rigid::default()),
            image: RgbaImage::from_fn(w, h, |x, y| {
                Rgba([
                    (x * 20) as u8,
                    (y * 30) as u8,
                    200,
                    if x % 2 == 0 { 255 } else { 0 },
                ])
            }),
            mask: Some(GrayImage::from_fn(w, h, |x, _| {
                Luma([if x < 2 { 255 } else { 0 }])
            })),
            depth: Some(
                (0..w * h)
                    .map(|i| if i % 4 == 0 { 0.0 } else { 1.0 + i as f32 })
                    .collect(),
            ),
            segmentation: Some(GrayImage::from_fn(w, h, |x, y| {
                Luma([if (x + y) % 3 == 0 { 7 } else { 2 }])
            })),
        }
    }

    #[test]
    fn a_pixel_ray_through_the_new_intrinsics_is_the_ray_through_its_block() {
        let fr = frame(9, 7);
        let d = fr.downscaled(2);
        assert_eq!(d.image.dimensions(), (4, 3));
        let (k, k2) = (fr.camera.intrinsics, d.camera.intrinsics);
        assert_eq!((k2.width, k2.height), (4, 3));
        // The centre of new pixel (i, j) is the centre of old block (2i..2i+2).
        for (i, j) in [(0.5, 0.5), (3.5, 2.5), (1.0, 2.0)] {
            let (old_x, old_y) = (2.0 * i, 2.0 * j);
            assert!(((i - k2.cx) / k2.fx - (old_x - k.cx) / k.fx).abs() < 1e-12);
            assert!(((j - k2.cy) / k2.fy - (old_y - k.cy) / k.fy).abs() < 1e-12);
        }
    }

    #[test]
    fn blocks_average_colour_by_coverage_and_keep_labels_and_surface_depth() {
        let fr = frame(4, 2);
        let d = fr.downscaled(2);
        // Block (0,0): pixels x 0,1 and y 0,1; only x = 0 is opaque.
        let p = d.image.get_pixel(0, 0).0;
        assert_eq!(p, [0, 15, 200, 128]);
        assert_eq!(d.mask.as_ref().unwrap().get_pixel(0, 0).0[0], 255);
        assert_eq!(d.mask.as_ref().unwrap().get_pixel(1, 0).0[0], 0);
        // Depth block 0 holds indices 0 (no surface), 1, 4 (no surface), 5.
        assert_eq!(d.depth.as_ref().unwrap()[0], (2.0 + 6.0) / 2.0);
        // Labels of block 0: (0,0) 7, (1,0) 2, (0,1) 2, (1,1) 2.
        assert_eq!(d.segmentation.as_ref().unwrap().get_pixel(0, 0).0[0], 2);
        // Composited over white, a block is the mean of its composites.
        let big = fr.rgb_over_white();
        let small = d.rgb_over_white();
        let mean: f32 = [0usize, 1, 4, 5]
            .iter()
            .map(|&i| big[3 * i + 1])
            .sum::<f32>()
            / 4.0;
        assert!((small[1] - mean).abs() < 2.0 / 255.0, "{} {mean}", small[1]);
    }

    #[test]
    fn factor_one_is_a_copy_and_bad_factors_are_refused() {
        let ds = Dataset {
            source: "x".into(),
            format: crate::Format::Memory,
            configurations: vec![crate::Configuration {
                name: "0".into(),
                values: None,
                frames: vec![frame(4, 4)],
            }],
            eval: vec![],
            ground_truth: None,
            capture: None,
            left_out: Vec::new(),
        };
        let same = ds.downscaled(1).unwrap();
        assert_eq!(
            same.configurations[0].frames[0].image,
            ds.configurations[0].frames[0].image
        );
        assert!(ds.downscaled(0).unwrap_err().contains("from 1 to 32"));
        assert!(ds.downscaled(33).is_err());
        assert!(
            ds.downscaled(5)
                .unwrap_err()
                .contains("smaller than the downscale factor 5")
        );
        assert_eq!(
            ds.downscaled(4).unwrap().configurations[0].frames[0]
                .image
                .dimensions(),
            (1, 1)
        );
    }
}
