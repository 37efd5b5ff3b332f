//! The atomic file write (`screwsplat_files`, re-exported) and PNG encoding.

use crate::error::{Result, RunError};
use std::path::Path;

pub use screwsplat_files::write_atomic;

/// Encodes an image as PNG in memory.
pub(crate) fn encode_png<P, C>(img: &image::ImageBuffer<P, C>, path: &Path) -> Result<Vec<u8>>
where
    P: image::PixelWithColorType,
    [P::Subpixel]: image::EncodableLayout,
    C: std::ops::Deref<Target = [P::Subpixel]>,
{
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png)
        .map_err(|e| RunError::Format {
            path: path.to_path_buf(),
            message: format!("cannot encode PNG: {e}"),
        })?;
    Ok(out.into_inner())
}
