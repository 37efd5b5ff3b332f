//! Training images as the renderer's targets.

/// The image of a frame composited over white, `[y][x][c]` in `[0, 1]`:
/// every fit renders on a white background.
pub(crate) fn target_rgb(img: &image::RgbaImage) -> Vec<f32> {
    let mut out = Vec::with_capacity((img.width() * img.height() * 3) as usize);
    for p in img.pixels() {
        let a = p.0[3] as f32 / 255.0;
        for c in 0..3 {
            out.push(p.0[c] as f32 / 255.0 * a + (1.0 - a));
        }
    }
    out
}
