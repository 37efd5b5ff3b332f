//! Scenes built by hand for the fold and refit tests: plates of small
//! Gaussians, and datasets rendered from a model.

use image::RgbaImage;
use screwsplat_data::{Configuration, Dataset, Format, Frame};
use screwsplat_math::{Camera, Intrinsics};
use screwsplat_model::{Model, PartGaussians, ReplicateOptions, replicate};
use screwsplat_render::{CpuBackend, RasterBackend, RasterConfig};

/// The trainer's rasterizer settings: white background.
pub fn raster() -> RasterConfig {
    RasterConfig {
        background: [1.0; 3],
        ..RasterConfig::default()
    }
}

/// Replication as the trainer does it for a model of SH degree 0.
pub fn ropts() -> ReplicateOptions {
    ReplicateOptions {
        active_gamma: 0.1,
        min_alpha: 1.0 / 255.0,
        sh_degree: 0,
    }
}

/// A pinhole of focal length `f` pixels centred on a `w x h` image.
pub fn intrinsics(f: f64, w: u32, h: u32) -> Intrinsics {
    Intrinsics {
        fx: f,
        fy: f,
        cx: w as f64 / 2.0,
        cy: h as f64 / 2.0,
        width: w,
        height: h,
    }
}

/// How a plate's Gaussians are laid out.
#[derive(Debug, Clone, Copy)]
pub struct Plate {
    /// Spacing of the grid.
    pub step: f32,
    /// Scale of every Gaussian.
    pub scale: f32,
    /// Opacity logit of every Gaussian.
    pub opacity_logit: f32,
}

/// A grid of small Gaussians on a rectangle in the plane `y = y0`,
/// `x in x_range`, `z in z_range`, all belonging to `part`.
pub fn plate(
    g: &mut PartGaussians,
    x_range: (f32, f32),
    y0: f32,
    z_range: (f32, f32),
    colour: [f32; 3],
    style: Plate,
    part: usize,
) {
    let n = g.n_parts;
    let mut x = x_range.0;
    while x <= x_range.1 + 1e-6 {
        let mut z = z_range.0;
        while z <= z_range.1 + 1e-6 {
            let mut logits = vec![-30.0; n];
            logits[part] = 30.0;
            // SH DC from colour: c = 0.5 + C0 * dc.
            let dc = colour.map(|c| (c - 0.5) / 0.282_094_8);
            g.push(
                [x, y0, z],
                [1.0, 0.0, 0.0, 0.0],
                [style.scale.ln(); 3],
                style.opacity_logit,
                &dc,
                &logits,
            );
            z += style.step;
        }
        x += style.step;
    }
}

/// Renders of `model` by `cameras` in every configuration, `values[k]`
/// the truth of configuration `k`; with `noise`, a fixed pattern of pixel
/// noise of up to 8 levels that no Gaussian explains (real images always
/// leave a residual).
pub fn rendered(model: &Model, cameras: &[Camera], values: &[Vec<f64>], noise: bool) -> Dataset {
    let configurations = (0..values.len())
        .map(|k| {
            let (gs, _, _) = replicate(&model.gaussians, &model.screws, &model.angles, k, &ropts());
            let frames = cameras
                .iter()
                .enumerate()
                .map(|(v, cam)| {
                    let (w, h) = (cam.intrinsics.width, cam.intrinsics.height);
                    let rgb = CpuBackend.forward(&gs, cam, &raster()).unwrap().images.rgb;
                    let image = RgbaImage::from_fn(w, h, |x, y| {
                        let i = (y * w + x) as usize * 3;
                        let c = |o: usize| {
                            let h = (i + o + 7919 * v + 104_729 * k) as u64;
                            let n = if noise {
                                ((h.wrapping_mul(2_654_435_761) >> 7) % 17) as f32 - 8.0
                            } else {
                                0.0
                            };
                            (rgb[i + o] * 255.0 + n).round().clamp(0.0, 255.0) as u8
                        };
                        image::Rgba([c(0), c(1), c(2), 255])
                    });
                    Frame {
                        name: format!("image_{v:03}"),
                        camera: *cam,
                        image,
                        mask: None,
                        depth: None,
                        segmentation: None,
                    }
                })
                .collect();
            Configuration {
                name: k.to_string(),
                values: Some(values[k].clone()),
                frames,
            }
        })
        .collect();
    Dataset {
        source: "memory".into(),
        format: Format::Memory,
        configurations,
        eval: Vec::new(),
        ground_truth: None,
        capture: None,
        left_out: Vec::new(),
    }
}
