//! A CPU reference triangle rasterizer, independent of splatting, used to
//! synthesise ground-truth images, depth maps and part masks.
//!
//! [`render`] draws the world-space meshes of an object's rigid parts
//! (`parts[p]` is part `p`) through a [`Camera`] and returns straight-alpha
//! colour, camera-z depth and a part-id image.
//!
//! Conventions:
//! - OpenCV camera axes (x right, y down, z forward); pixel `(i, j)` covers
//!   `[i, i+1) x [j, j+1)`.
//! - Each pixel is sampled on an `S x S` stratified grid at
//!   `(i + (a + 0.5) / S, j + (b + 0.5) / S)`. `S` is always odd (see
//!   [`RenderOptions::supersample`]), so the centre sample is exactly the pixel
//!   centre; depth and part id come from that sample alone, which makes them
//!   agree with projecting surface points through [`Camera::project`].
//! - Shading is flat, two-sided Lambert in sRGB space:
//!   `(ambient + diffuse * max(0, n.l)) * material.diffuse * texture(uv)`,
//!   clamped to `[0, 1]`, with `n` the triangle's geometric normal turned
//!   towards the camera.
//! - Triangles are clipped against the plane `z = near` in camera space;
//!   degenerate or non-finite triangles are skipped.
//! - Coverage uses edge functions with a top-left fill rule, evaluated so that
//!   triangles sharing an edge get bit-identical values of opposite sign:
//!   adjacent triangles neither overlap nor leave cracks.
//! - Output is deterministic and independent of the number of threads.

#![warn(missing_docs)]

mod prepare;
mod raster;

use glam::Vec3;
use image::{GrayImage, ImageBuffer, Luma, Rgba, RgbaImage};
use rayon::prelude::*;
use screwsplat_math::Camera;
use screwsplat_scene::Mesh;

/// Part id written where no surface is visible.
pub const BACKGROUND_PART: u8 = 255;

/// Most parts one render accepts: ids `0..MAX_PARTS` fit in a `u8` next to
/// [`BACKGROUND_PART`].
pub const MAX_PARTS: usize = 255;

/// Largest accepted samples per axis; bounds per-tile scratch memory.
pub const MAX_SUPERSAMPLE: u32 = 15;

/// Largest accepted image, in pixels (8192 x 8192).
pub const MAX_PIXELS: u64 = 1 << 26;

/// Why a render was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RenderError {
    /// The camera's intrinsics or pose are unusable.
    #[error("invalid camera: {0}")]
    InvalidCamera(String),
    /// A field of [`RenderOptions`] is out of range.
    #[error("invalid render options: {0}")]
    InvalidOptions(String),
    /// More parts than part ids.
    #[error("{0} parts given, but at most {MAX_PARTS} fit in the part-id image")]
    TooManyParts(usize),
    /// The image would exceed [`MAX_PIXELS`].
    #[error("image of {width}x{height} pixels exceeds the limit of {MAX_PIXELS} pixels")]
    ImageTooLarge {
        /// Requested width.
        width: u32,
        /// Requested height.
        height: u32,
    },
}

/// How to render.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderOptions {
    /// Samples per pixel along each axis, `1..=MAX_SUPERSAMPLE`. Even values
    /// are rounded up to the next odd one so that a sample sits exactly on
    /// the pixel centre (see [`RenderOptions::samples_per_axis`]).
    pub supersample: u32,
    /// Ambient light factor.
    pub ambient: f32,
    /// Diffuse (Lambert) light factor.
    pub diffuse: f32,
    /// Direction towards the light in camera coordinates (OpenCV axes); need
    /// not be normalised. A zero vector leaves only ambient light.
    pub light_dir_camera: Vec3,
    /// Straight RGBA of uncovered samples, each channel in `[0, 1]`.
    pub background: [f32; 4],
    /// Near clipping plane (camera z), positive.
    pub near: f32,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            supersample: 3,
            ambient: 0.35,
            diffuse: 0.65,
            // A headlight slightly above-left of the camera: y is down, and
            // -z points back from the scene towards the viewer.
            light_dir_camera: Vec3::new(-0.3, -0.5, -1.0).normalize(),
            background: [0.0; 4],
            near: 1e-3,
        }
    }
}

impl RenderOptions {
    /// The samples per axis actually used: `supersample` rounded up to odd.
    pub fn samples_per_axis(&self) -> u32 {
        self.supersample | 1
    }

    fn validate(&self) -> Result<(), RenderError> {
        let bad = |msg: String| Err(RenderError::InvalidOptions(msg));
        if self.supersample == 0 || self.supersample > MAX_SUPERSAMPLE {
            return bad(format!(
                "supersample must be in 1..={MAX_SUPERSAMPLE}, got {}",
                self.supersample
            ));
        }
        if !self.ambient.is_finite() || !self.diffuse.is_finite() {
            return bad(format!(
                "light factors must be finite (ambient = {}, diffuse = {})",
                self.ambient, self.diffuse
            ));
        }
        if !self.light_dir_camera.is_finite() {
            return bad(format!(
                "light direction {} is not finite",
                self.light_dir_camera
            ));
        }
        if self.background.iter().any(|v| !v.is_finite()) {
            return bad(format!("background {:?} is not finite", self.background));
        }
        if !(self.near.is_finite() && self.near > 0.0) {
            return bad(format!(
                "near plane must be positive and finite, got {}",
                self.near
            ));
        }
        Ok(())
    }
}

/// A rendered view. Buffers are row-major, `width * height` long.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderOutput {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Straight (not premultiplied) RGBA; alpha is the covered fraction of
    /// the pixel's samples (composited with the background's alpha).
    pub rgba: Vec<[f32; 4]>,
    /// Camera-z depth of the surface at the pixel centre, `0.0` where none.
    pub depth: Vec<f32>,
    /// Part id at the pixel centre, [`BACKGROUND_PART`] where none.
    pub part: Vec<u8>,
}

impl RenderOutput {
    fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Row-major index of pixel `(x, y)`, or `None` outside the image.
    pub fn index(&self, x: u32, y: u32) -> Option<usize> {
        (x < self.width && y < self.height).then(|| y as usize * self.width as usize + x as usize)
    }

    /// 8-bit straight RGBA image.
    pub fn to_rgba8(&self) -> RgbaImage {
        let to8 = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
        let w = self.width as usize;
        ImageBuffer::from_fn(self.width, self.height, |x, y| {
            let c = self
                .rgba
                .get(y as usize * w + x as usize)
                .copied()
                .unwrap_or_default();
            Rgba(c.map(to8))
        })
    }

    /// Depth in whole millimetres (16-bit PNG convention): rounded, clamped to
    /// `65535`, `0` for background. A surface nearer than half a millimetre
    /// becomes `1` so that `0` keeps meaning "no surface".
    pub fn depth_mm_u16(&self) -> ImageBuffer<Luma<u16>, Vec<u16>> {
        let w = self.width as usize;
        ImageBuffer::from_fn(self.width, self.height, |x, y| {
            let d = self
                .depth
                .get(y as usize * w + x as usize)
                .copied()
                .unwrap_or(0.0);
            let mm = if d > 0.0 {
                (f64::from(d) * 1000.0).round().clamp(1.0, 65535.0) as u16
            } else {
                0
            };
            Luma([mm])
        })
    }

    /// Part ids as an 8-bit grey image ([`BACKGROUND_PART`] for background).
    pub fn part_image(&self) -> GrayImage {
        let w = self.width as usize;
        ImageBuffer::from_fn(self.width, self.height, |x, y| {
            Luma([self
                .part
                .get(y as usize * w + x as usize)
                .copied()
                .unwrap_or(BACKGROUND_PART)])
        })
    }

    /// Number of pixels whose centre shows part `part`.
    pub fn part_pixel_count(&self, part: u8) -> usize {
        self.part
            .iter()
            .take(self.pixel_count())
            .filter(|&&p| p == part)
            .count()
    }
}

/// Renders the rigid parts `parts` (world space; `parts[p]` gets id `p`)
/// through `camera`.
///
/// Fails only on unusable input: invalid intrinsics or pose, out-of-range
/// options, more than [`MAX_PARTS`] parts or an image over [`MAX_PIXELS`].
/// Bad geometry (non-finite, degenerate, behind the camera) is skipped, and
/// out-of-range material indices or malformed textures fall back to a plain
/// grey material rather than failing.
pub fn render(
    parts: &[Mesh],
    camera: &Camera,
    opts: &RenderOptions,
) -> Result<RenderOutput, RenderError> {
    let k = &camera.intrinsics;
    k.validate().map_err(RenderError::InvalidCamera)?;
    let pose = camera.world_to_camera.to_rows();
    if pose.iter().flatten().any(|v| !v.is_finite()) {
        return Err(RenderError::InvalidCamera(
            "world-to-camera pose is not finite".into(),
        ));
    }
    opts.validate()?;
    if parts.len() > MAX_PARTS {
        return Err(RenderError::TooManyParts(parts.len()));
    }
    if u64::from(k.width) * u64::from(k.height) > MAX_PIXELS {
        return Err(RenderError::ImageTooLarge {
            width: k.width,
            height: k.height,
        });
    }

    let ctx = &prepare::Context::new(camera, opts);
    let tris: Vec<prepare::ScreenTri<'_>> = parts
        .par_iter()
        .enumerate()
        .flat_map(|(p, mesh)| {
            // `p < MAX_PARTS` was checked above.
            let part = p as u8;
            mesh.triangles
                .par_iter()
                .flat_map_iter(move |t| ctx.prepare(t, mesh, part).into_iter().flatten())
        })
        .collect();

    let bg = opts.background.map(|v| v.clamp(0.0, 1.0));
    let (rgba, depth, part) =
        raster::rasterize(&tris, k.width, k.height, opts.samples_per_axis(), bg);
    Ok(RenderOutput {
        width: k.width,
        height: k.height,
        rgba,
        depth,
        part,
    })
}
