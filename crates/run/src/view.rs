//! Renders of a model at any pose from any camera (colour, opacity, depth
//! and part segmentation), and the files they are written to.
//!
//! # Files
//! [`View::write_files`] writes four files per view, each atomically
//! (temporary file, then rename):
//!
//! - `<stem>.png`: 8-bit RGB, the colour clamped to `[0, 1]` over the
//!   render's background;
//! - `<stem>_depth.png`: 16-bit grey, depth (camera z) in millimetres,
//!   rounded, saturating at 65535 (65.5 m); 0 where there is no surface;
//! - `<stem>_depth.f32`: the same depth in scene units without rounding:
//!   raw little-endian IEEE-754 f32 values, row-major (top row first,
//!   left to right), exactly `width * height` values and no header, 0 where
//!   there is no surface ([`read_depth_f32`] reads it back);
//! - `<stem>_parts.png`: 8-bit RGB, each pixel coloured by its part with
//!   the fixed [`PALETTE`] ([`part_colour`]), background black.
//!
//! "No surface" means accumulated opacity below [`MASK_ALPHA`] (0.5), the
//! same mask the meshing of the evaluation protocol uses; the raw fields of
//! [`View`] keep the unmasked depth.

use crate::error::{Result, RunError};
use crate::files::{encode_png, write_atomic};
use crate::pose::{Selection, config_values, midpoint_values, posed_gaussians};
use image::{GrayImage, ImageBuffer, Luma, Rgb, RgbImage};
use screwsplat_math::Camera;
use screwsplat_model::Model;
use screwsplat_render::{CpuBackend, Gaussians, RasterBackend, RasterConfig};
use std::path::{Path, PathBuf};

/// Pixels with less accumulated opacity than this are background in
/// masks, depth files and segmentations.
pub const MASK_ALPHA: f32 = 0.5;

/// Segmentation label of background pixels.
pub const BACKGROUND_LABEL: u16 = u16::MAX;

/// The background training uses, white.
pub const WHITE: [f32; 3] = [1.0; 3];

/// Part colours: part 0 (the base) grey, then the parts of screws 0, 1, ...
/// in the order of this list, repeating after its end.
pub const PALETTE: [[u8; 3]; 10] = [
    [128, 128, 128],
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [188, 189, 34],
    [23, 190, 207],
];

/// Colour of segmentation label `label` in `_parts.png`: black for
/// [`BACKGROUND_LABEL`], grey for the base, the [`PALETTE`] cycling over
/// its moving-part colours for the rest.
pub fn part_colour(label: u16) -> [u8; 3] {
    match label {
        BACKGROUND_LABEL => [0, 0, 0],
        0 => PALETTE[0],
        l => PALETTE[1 + (l as usize - 1) % (PALETTE.len() - 1)],
    }
}

/// Where to put a model's joints.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pose<'a> {
    /// One value per screw (radians for revolute, scene units for
    /// prismatic screws), any finite number.
    Values(&'a [f64]),
    /// The model's angles in training configuration `k`.
    Config(usize),
    /// Per screw, the midpoint of the angles in two training
    /// configurations.
    Midpoint(usize, usize),
}

impl Pose<'_> {
    /// The joint value of every screw of `model` in this pose.
    pub fn values(&self, model: &Model) -> Result<Vec<f64>> {
        match *self {
            Pose::Values(v) => Ok(v.to_vec()),
            Pose::Config(k) => config_values(model, k),
            Pose::Midpoint(a, b) => midpoint_values(model, a, b),
        }
    }
}

/// One rendered view. Images are row-major, top row first.
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Colour over the background, `[y][x][channel]`, not clamped.
    pub rgb: Vec<f32>,
    /// Accumulated opacity, `[y][x]`.
    pub alpha: Vec<f32>,
    /// Expected camera z (scene units) where anything was hit, else 0,
    /// `[y][x]`, unmasked.
    pub depth: Vec<f32>,
    /// Part with the largest blending weight per pixel (ties: the lowest
    /// part), [`BACKGROUND_LABEL`] where opacity is below [`MASK_ALPHA`],
    /// `[y][x]`. Gaussians without labels count as part 0.
    pub segmentation: Vec<u16>,
}

/// Renders `selection` of `model` at `pose` from `camera` over
/// `background` (use [`WHITE`] to match training).
pub fn render_view(
    model: &Model,
    pose: Pose<'_>,
    selection: Selection,
    camera: &Camera,
    background: [f32; 3],
) -> Result<View> {
    let values = pose.values(model)?;
    let g = posed_gaussians(model, &values, selection)?;
    render_gaussians(&g, camera, background)
}

/// Renders any Gaussians from `camera` over `background`.
pub fn render_gaussians(g: &Gaussians, camera: &Camera, background: [f32; 3]) -> Result<View> {
    let cfg = RasterConfig {
        background,
        ..RasterConfig::default()
    };
    let out = CpuBackend.forward(g, camera, &cfg)?;
    let im = out.images;
    let n = im.width as usize * im.height as usize;
    let segmentation = match (&im.label_weights, &g.labels) {
        (Some(w), Some(l)) if l.count > 0 && w.len() == l.count * n => (0..n)
            .map(|i| {
                if im.alpha[i] < MASK_ALPHA {
                    return BACKGROUND_LABEL;
                }
                let mut best = 0;
                for p in 1..l.count {
                    if w[p * n + i] > w[best * n + i] {
                        best = p;
                    }
                }
                best as u16
            })
            .collect(),
        _ => im
            .alpha
            .iter()
            .map(|&a| if a < MASK_ALPHA { BACKGROUND_LABEL } else { 0 })
            .collect(),
    };
    Ok(View {
        width: im.width,
        height: im.height,
        rgb: im.rgb,
        alpha: im.alpha,
        depth: im.depth,
        segmentation,
    })
}

/// The files [`View::write_files`] wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ViewFiles {
    /// `<stem>.png`.
    pub rgb: PathBuf,
    /// `<stem>_depth.png`.
    pub depth_png: PathBuf,
    /// `<stem>_depth.f32`.
    pub depth_f32: PathBuf,
    /// `<stem>_parts.png`.
    pub parts: PathBuf,
}

impl View {
    /// Checks that every image has one value (three for colour) per pixel.
    pub fn check(&self) -> Result<()> {
        let n = self.width as usize * self.height as usize;
        for (what, len, per) in [
            ("rgb", self.rgb.len(), 3),
            ("alpha", self.alpha.len(), 1),
            ("depth", self.depth.len(), 1),
            ("segmentation", self.segmentation.len(), 1),
        ] {
            if len != n * per {
                return Err(RunError::Options(format!(
                    "view {what} has {len} values, but a {}x{} view needs {}",
                    self.width,
                    self.height,
                    n * per
                )));
            }
        }
        Ok(())
    }

    /// Depth where opacity reaches [`MASK_ALPHA`] and a positive finite
    /// depth was rendered, 0 elsewhere.
    pub fn masked_depth(&self) -> Vec<f32> {
        self.depth
            .iter()
            .zip(&self.alpha)
            .map(|(&d, &a)| {
                if a >= MASK_ALPHA && d.is_finite() && d > 0.0 {
                    d
                } else {
                    0.0
                }
            })
            .collect()
    }

    /// Colour as 8-bit RGB, clamped to `[0, 1]` and rounded.
    pub fn rgb_image(&self) -> Result<RgbImage> {
        self.check()?;
        let px: Vec<u8> = self
            .rgb
            .iter()
            .map(|&v| (v.clamp(0.0, 1.0) * 255.0).round() as u8)
            .collect();
        Ok(RgbImage::from_raw(self.width, self.height, px).expect("checked size"))
    }

    /// Masked depth in millimetres as 16-bit grey (see the module
    /// documentation).
    pub fn depth_mm_image(&self) -> Result<ImageBuffer<Luma<u16>, Vec<u16>>> {
        self.check()?;
        let px: Vec<u16> = self
            .masked_depth()
            .iter()
            .map(|&d| (d as f64 * 1000.0).round().min(u16::MAX as f64) as u16)
            .collect();
        Ok(ImageBuffer::from_raw(self.width, self.height, px).expect("checked size"))
    }

    /// Segmentation coloured with [`part_colour`].
    pub fn segmentation_image(&self) -> Result<RgbImage> {
        self.check()?;
        Ok(RgbImage::from_fn(self.width, self.height, |x, y| {
            Rgb(part_colour(self.segmentation[self.index(x, y)]))
        }))
    }

    /// Segmentation as part ids in the dataset convention: the part id,
    /// 255 for background (ids above 254 are written as 254).
    pub fn part_id_image(&self) -> Result<GrayImage> {
        self.check()?;
        Ok(GrayImage::from_fn(self.width, self.height, |x, y| {
            Luma([match self.segmentation[self.index(x, y)] {
                BACKGROUND_LABEL => 255,
                l => l.min(254) as u8,
            }])
        }))
    }

    fn index(&self, x: u32, y: u32) -> usize {
        y as usize * self.width as usize + x as usize
    }

    /// Writes the colour as an 8-bit RGB PNG.
    pub fn write_rgb_png(&self, path: &Path) -> Result<()> {
        Ok(write_atomic(path, &encode_png(&self.rgb_image()?, path)?)?)
    }

    /// Writes the masked depth as a 16-bit PNG in millimetres.
    pub fn write_depth_png(&self, path: &Path) -> Result<()> {
        Ok(write_atomic(
            path,
            &encode_png(&self.depth_mm_image()?, path)?,
        )?)
    }

    /// Writes the masked depth as raw little-endian f32 (see the module
    /// documentation for the layout).
    pub fn write_depth_f32(&self, path: &Path) -> Result<()> {
        self.check()?;
        let bytes: Vec<u8> = self
            .masked_depth()
            .iter()
            .flat_map(|d| d.to_le_bytes())
            .collect();
        Ok(write_atomic(path, &bytes)?)
    }

    /// Writes the part-coloured segmentation as an RGB PNG.
    pub fn write_segmentation_png(&self, path: &Path) -> Result<()> {
        Ok(write_atomic(
            path,
            &encode_png(&self.segmentation_image()?, path)?,
        )?)
    }

    /// Writes the four files of the module documentation into `dir`
    /// (which must exist) and says where they are.
    pub fn write_files(&self, dir: &Path, stem: &str) -> Result<ViewFiles> {
        if stem.is_empty() || stem.contains(['/', '\\']) {
            return Err(RunError::Options(format!(
                "file stem {stem:?} must be a non-empty name without path separators"
            )));
        }
        let files = ViewFiles {
            rgb: dir.join(format!("{stem}.png")),
            depth_png: dir.join(format!("{stem}_depth.png")),
            depth_f32: dir.join(format!("{stem}_depth.f32")),
            parts: dir.join(format!("{stem}_parts.png")),
        };
        self.write_rgb_png(&files.rgb)?;
        self.write_depth_png(&files.depth_png)?;
        self.write_depth_f32(&files.depth_f32)?;
        self.write_segmentation_png(&files.parts)?;
        Ok(files)
    }
}

/// Reads a depth file written by [`View::write_depth_f32`] for a
/// `width x height` image; errors when its length does not match.
pub fn read_depth_f32(path: &Path, width: u32, height: u32) -> Result<Vec<f32>> {
    let bytes = std::fs::read(path).map_err(|source| RunError::Io {
        path: path.to_path_buf(),
        action: "cannot read",
        source,
    })?;
    let expected = width as usize * height as usize * 4;
    if bytes.len() != expected {
        return Err(RunError::Format {
            path: path.to_path_buf(),
            message: format!(
                "{} bytes, but a {width}x{height} f32 depth map has {expected}",
                bytes.len()
            ),
        });
    }
    Ok(bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect())
}
