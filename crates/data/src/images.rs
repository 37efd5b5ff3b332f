//! Loading and saving the per-frame images every layout shares: colour,
//! masks, 16-bit depth and 8-bit part ids.

use crate::error::DataError;
use image::{DynamicImage, GrayImage, ImageBuffer, ImageDecoder, Luma, RgbaImage};
use std::path::{Path, PathBuf};

/// Millimetres: the unit of 16-bit depth PNGs in every layout we read.
pub const DEPTH_PNG_SCALE: f64 = 0.001;

/// The largest image side any reader accepts: a header claiming more is a
/// damaged or hostile file, refused before a pixel is decoded.
pub const MAX_IMAGE_SIDE: u32 = 16384;

/// Opens an image and reads its header only, returning its decoder and the
/// size the header declares, so that a size check can refuse the file
/// before its pixels are decoded.
fn open(path: &Path, what: &str) -> Result<(impl ImageDecoder, u32, u32), DataError> {
    let reader = image::ImageReader::open(path).map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            DataError::missing(path, what)
        } else {
            DataError::io(path, e)
        }
    })?;
    let decoder = reader
        .with_guessed_format()
        .map_err(|e| DataError::io(path, e))?
        .into_decoder()
        .map_err(|e| DataError::invalid(path, format!("cannot decode {what}: {e}")))?;
    let (w, h) = decoder.dimensions();
    if w > MAX_IMAGE_SIDE || h > MAX_IMAGE_SIDE {
        return Err(DataError::invalid(
            path,
            format!("{what} is {w}x{h}: larger than {MAX_IMAGE_SIDE} pixels on a side"),
        ));
    }
    Ok((decoder, w, h))
}

/// Decodes the pixels behind a header [`open`] read.
fn decode_pixels(
    decoder: impl ImageDecoder,
    path: &Path,
    what: &str,
) -> Result<DynamicImage, DataError> {
    // The file opened, so even an I/O error here means a truncated or
    // corrupt image.
    DynamicImage::from_decoder(decoder)
        .map_err(|e| DataError::invalid(path, format!("cannot decode {what}: {e}")))
}

fn decode(path: &Path, what: &str) -> Result<DynamicImage, DataError> {
    let (decoder, _, _) = open(path, what)?;
    decode_pixels(decoder, path, what)
}

/// The size an image file's header declares, read without decoding it.
pub fn image_size(path: &Path) -> Result<(u32, u32), DataError> {
    open(path, "the frame's image").map(|(_, w, h)| (w, h))
}

/// A colour image as RGBA (opaque where the file has no alpha), refused
/// before decoding when its header's size differs from `expected`;
/// `mismatch` words the error from the size the header declares.
pub fn load_rgba_sized(
    path: &Path,
    expected: (u32, u32),
    mismatch: impl FnOnce(u32, u32) -> String,
) -> Result<RgbaImage, DataError> {
    let what = "the frame's image";
    let (decoder, w, h) = open(path, what)?;
    if (w, h) != expected {
        return Err(DataError::invalid(path, mismatch(w, h)));
    }
    Ok(decode_pixels(decoder, path, what)?.to_rgba8())
}

/// A colour image as RGBA (opaque where the file has no alpha).
pub fn load_rgba(path: &Path) -> Result<RgbaImage, DataError> {
    Ok(decode(path, "the frame's image")?.to_rgba8())
}

/// A mask as 8-bit grey (0 = ignore).
pub fn load_mask(path: &Path) -> Result<GrayImage, DataError> {
    Ok(decode(path, "the frame's mask")?.to_luma8())
}

/// 8-bit part ids; other bit depths or colour would change the ids, so
/// they are refused.
pub fn load_segmentation(path: &Path) -> Result<GrayImage, DataError> {
    match decode(path, "the frame's segmentation")? {
        DynamicImage::ImageLuma8(g) => Ok(g),
        other => Err(DataError::invalid(
            path,
            format!(
                "segmentation must be an 8-bit greyscale PNG of part ids, found {:?}",
                other.color()
            ),
        )),
    }
}

/// Depth from a 16-bit PNG (`value * scale`) or a `.npy` array (also
/// multiplied by `scale`, as nerfstudio does), returned with its size.
pub fn load_depth(path: &Path, scale: f64) -> Result<(Vec<f32>, u32, u32), DataError> {
    if path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("npy"))
    {
        let a = crate::npy::read_npy(path)?;
        let (h, w) = match a.shape.as_slice() {
            [h, w] | [h, w, 1] => (*h, *w),
            _ => {
                return Err(DataError::invalid(
                    path,
                    format!("depth array must be (H, W), found shape {:?}", a.shape),
                ));
            }
        };
        let depth: Vec<f32> = a.data.iter().map(|&v| (v * scale) as f32).collect();
        if let Some(i) = depth.iter().position(|v| !v.is_finite() || *v < 0.0) {
            return Err(DataError::invalid(
                path,
                format!(
                    "depth at pixel ({}, {}) is {} (must be finite and >= 0)",
                    i % w,
                    i / w,
                    depth[i]
                ),
            ));
        }
        return Ok((depth, w as u32, h as u32));
    }
    match decode(path, "the frame's depth")? {
        DynamicImage::ImageLuma16(g) => {
            let (w, h) = g.dimensions();
            let depth = g
                .into_raw()
                .into_iter()
                .map(|v| (v as f64 * scale) as f32)
                .collect();
            Ok((depth, w, h))
        }
        other => Err(DataError::invalid(
            path,
            format!(
                "depth must be a 16-bit greyscale PNG, found {:?}",
                other.color()
            ),
        )),
    }
}

/// Saves an image as PNG, naming the file on failure.
pub fn save_png<P, C>(path: &Path, img: &ImageBuffer<P, C>) -> Result<(), DataError>
where
    P: image::PixelWithColorType,
    [P::Subpixel]: image::EncodableLayout,
    C: std::ops::Deref<Target = [P::Subpixel]>,
{
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| DataError::invalid(path, format!("cannot encode PNG: {e}")))?;
    crate::error::write_file(path, &png)
}

/// Encodes depth (scene units) as 16-bit PNG at `1 / DEPTH_PNG_SCALE` per
/// unit; refuses values that do not fit instead of clipping them.
pub fn save_depth_png(
    path: &Path,
    depth: &[f32],
    width: u32,
    height: u32,
) -> Result<(), DataError> {
    let mut out = Vec::with_capacity(depth.len());
    for (i, &d) in depth.iter().enumerate() {
        let v = (d as f64 / DEPTH_PNG_SCALE).round();
        if !(0.0..=u16::MAX as f64).contains(&v) {
            return Err(DataError::invalid(
                path,
                format!(
                    "depth {d} at pixel ({}, {}) does not fit a 16-bit millimetre PNG (0 to 65.535)",
                    i as u32 % width,
                    i as u32 / width
                ),
            ));
        }
        out.push(v as u16);
    }
    let img: ImageBuffer<Luma<u16>, Vec<u16>> = ImageBuffer::from_raw(width, height, out)
        .ok_or_else(|| {
            DataError::invalid(
                path,
                format!("depth has {} values, not {width}x{height}", depth.len()),
            )
        })?;
    save_png(path, &img)
}

/// Resolves a path from a JSON file: relative to `base`, and when it does
/// not exist as given, with `.png` then `.jpg` appended (Blender's synthetic
/// scenes leave the extension out).
pub fn resolve_with_extension(base: &Path, rel: &str) -> Result<PathBuf, PathBuf> {
    let p = base.join(rel);
    // A name that exists but is no readable file (a folder, a link loop, no
    // permission) is returned when no extension matches, so that opening it
    // reports why instead of "not found".
    let exists = match std::fs::metadata(&p) {
        Ok(m) if m.is_file() => return Ok(p),
        Ok(_) => true,
        Err(e) => e.kind() != std::io::ErrorKind::NotFound,
    };
    for ext in ["png", "jpg", "jpeg"] {
        let mut s = p.clone().into_os_string();
        s.push(".");
        s.push(ext);
        let q = PathBuf::from(s);
        if q.is_file() {
            return Ok(q);
        }
    }
    if exists { Ok(p) } else { Err(p) }
}

/// Compares two natural-order keys: digit runs compare as numbers, so
/// `image_2` sorts before `image_10`.
pub fn natural_cmp(a: &str, b: &str) -> std::cmp::Ordering {
    fn chunks(s: &str) -> Vec<(bool, &str)> {
        let mut out = Vec::new();
        let mut start = 0;
        let bytes = s.as_bytes();
        for i in 1..=bytes.len() {
            if i == bytes.len() || bytes[i].is_ascii_digit() != bytes[start].is_ascii_digit() {
                out.push((bytes[start].is_ascii_digit(), &s[start..i]));
                start = i;
            }
        }
        out
    }
    let (ca, cb) = (chunks(a), chunks(b));
    for (x, y) in ca.iter().zip(&cb) {
        let o = match (x, y) {
            ((true, p), (true, q)) => {
                let (p, q) = (p.trim_start_matches('0'), q.trim_start_matches('0'));
                p.len().cmp(&q.len()).then_with(|| p.cmp(q))
            }
            ((_, p), (_, q)) => p.cmp(q),
        };
        if o.is_ne() {
            return o;
        }
    }
    ca.len().cmp(&cb.len()).then_with(|| a.cmp(b))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn natural_order() {
        let mut v = vec!["image_10", "image_2", "image_002x", "a", "image_1"];
        v.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(v, vec!["a", "image_1", "image_2", "image_002x", "image_10"]);
    }
}
