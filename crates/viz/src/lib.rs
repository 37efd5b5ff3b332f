//! Pictures for people: an RGBA canvas with rectangles, lines and a small
//! built-in 5x7 bitmap font (no font files needed), image tiling for contact
//! sheets, and simple line plots of training curves.

#![warn(missing_docs)]

pub mod plot;

use image::{Rgba, RgbaImage};

/// Glyph rows top to bottom; the low 5 bits of each row, MSB = left column.
const FONT: &[(char, [u8; 7])] = &[
    ('!', [0x04, 0x04, 0x04, 0x04, 0x04, 0x00, 0x04]),
    ('#', [0x0A, 0x0A, 0x1F, 0x0A, 0x1F, 0x0A, 0x0A]),
    ('%', [0x18, 0x19, 0x02, 0x04, 0x08, 0x13, 0x03]),
    ('\'', [0x0C, 0x04, 0x08, 0x00, 0x00, 0x00, 0x00]),
    ('(', [0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02]),
    (')', [0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08]),
    ('*', [0x00, 0x04, 0x15, 0x0E, 0x15, 0x04, 0x00]),
    ('+', [0x00, 0x04, 0x04, 0x1F, 0x04, 0x04, 0x00]),
    (',', [0x00, 0x00, 0x00, 0x00, 0x0C, 0x04, 0x08]),
    ('-', [0x00, 0x00, 0x00, 0x1F, 0x00, 0x00, 0x00]),
    ('.', [0x00, 0x00, 0x00, 0x00, 0x00, 0x0C, 0x0C]),
    ('/', [0x00, 0x01, 0x02, 0x04, 0x08, 0x10, 0x00]),
    ('0', [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E]),
    ('1', [0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E]),
    ('2', [0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F]),
    ('3', [0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E]),
    ('4', [0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02]),
    ('5', [0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E]),
    ('6', [0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E]),
    ('7', [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08]),
    ('8', [0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E]),
    ('9', [0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C]),
    (':', [0x00, 0x0C, 0x0C, 0x00, 0x0C, 0x0C, 0x00]),
    ('<', [0x02, 0x04, 0x08, 0x10, 0x08, 0x04, 0x02]),
    ('=', [0x00, 0x00, 0x1F, 0x00, 0x1F, 0x00, 0x00]),
    ('>', [0x08, 0x04, 0x02, 0x01, 0x02, 0x04, 0x08]),
    ('?', [0x0E, 0x11, 0x01, 0x02, 0x04, 0x00, 0x04]),
    ('A', [0x0E, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11]),
    ('B', [0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E]),
    ('C', [0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E]),
    ('D', [0x1C, 0x12, 0x11, 0x11, 0x11, 0x12, 0x1C]),
    ('E', [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F]),
    ('F', [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10]),
    ('G', [0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F]),
    ('H', [0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11]),
    ('I', [0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E]),
    ('J', [0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C]),
    ('K', [0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11]),
    ('L', [0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F]),
    ('M', [0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11]),
    ('N', [0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11]),
    ('O', [0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E]),
    ('P', [0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10]),
    ('Q', [0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D]),
    ('R', [0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11]),
    ('S', [0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E]),
    ('T', [0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04]),
    ('U', [0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E]),
    ('V', [0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04]),
    ('W', [0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A]),
    ('X', [0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11]),
    ('Y', [0x11, 0x11, 0x11, 0x0A, 0x04, 0x04, 0x04]),
    ('Z', [0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F]),
    ('[', [0x0E, 0x08, 0x08, 0x08, 0x08, 0x08, 0x0E]),
    (']', [0x0E, 0x02, 0x02, 0x02, 0x02, 0x02, 0x0E]),
    ('_', [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x1F]),
    ('|', [0x04, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04]),
    ('~', [0x00, 0x00, 0x08, 0x15, 0x02, 0x00, 0x00]),
    ('°', [0x0C, 0x12, 0x12, 0x0C, 0x00, 0x00, 0x00]),
];

/// Width of one glyph cell in pixels at scale 1 (5 + 1 spacing).
pub const GLYPH_W: u32 = 6;
/// Height of one text line at scale 1 (7 + 2 spacing).
pub const GLYPH_H: u32 = 9;

fn glyph(c: char) -> Option<&'static [u8; 7]> {
    let c = c.to_ascii_uppercase();
    FONT.iter().find(|(k, _)| *k == c).map(|(_, g)| g)
}

/// An RGBA drawing surface.
pub struct Canvas {
    /// The pixels.
    pub image: RgbaImage,
}

impl Canvas {
    /// A canvas filled with `bg`.
    pub fn new(width: u32, height: u32, bg: [u8; 4]) -> Self {
        Self {
            image: RgbaImage::from_pixel(width.max(1), height.max(1), Rgba(bg)),
        }
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.image.width()
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.image.height()
    }

    /// Blends one pixel (source-over), ignoring pixels outside.
    pub fn blend(&mut self, x: i64, y: i64, c: [u8; 4]) {
        if x < 0 || y < 0 || x >= self.width() as i64 || y >= self.height() as i64 {
            return;
        }
        let p = self.image.get_pixel_mut(x as u32, y as u32);
        let a = c[3] as u32;
        for (dst, src) in p.0.iter_mut().zip(c).take(3) {
            *dst = ((src as u32 * a + *dst as u32 * (255 - a) + 127) / 255) as u8;
        }
        p.0[3] = (a + p.0[3] as u32 * (255 - a) / 255).min(255) as u8;
    }

    /// Fills an axis-aligned rectangle.
    pub fn fill_rect(&mut self, x: i64, y: i64, w: u32, h: u32, c: [u8; 4]) {
        for yy in y..y + h as i64 {
            for xx in x..x + w as i64 {
                self.blend(xx, yy, c);
            }
        }
    }

    /// Draws a line of the given width (Bresenham with a square brush).
    pub fn line(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, width: u32, c: [u8; 4]) {
        if !(x0.is_finite() && y0.is_finite() && x1.is_finite() && y1.is_finite()) {
            return;
        }
        let n = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as usize).clamp(1, 100_000);
        let r = width as i64 / 2;
        for i in 0..=n {
            let t = i as f64 / n as f64;
            let x = (x0 + (x1 - x0) * t).round() as i64;
            let y = (y0 + (y1 - y0) * t).round() as i64;
            for dy in -r..=(width as i64 - 1 - r) {
                for dx in -r..=(width as i64 - 1 - r) {
                    self.blend(x + dx, y + dy, c);
                }
            }
        }
    }

    /// Draws text with its top-left corner at `(x, y)`; `scale` multiplies
    /// the glyph size. Unknown characters draw as blanks; `\n` starts a new
    /// line. Returns the width drawn.
    pub fn text(&mut self, x: i64, y: i64, s: &str, scale: u32, c: [u8; 4]) -> u32 {
        let scale = scale.max(1) as i64;
        let (mut cx, mut cy) = (x, y);
        let mut max_w = 0;
        for ch in s.chars() {
            if ch == '\n' {
                cx = x;
                cy += GLYPH_H as i64 * scale;
                continue;
            }
            if let Some(g) = glyph(ch) {
                for (row, bits) in g.iter().enumerate() {
                    for col in 0..5 {
                        if bits & (0x10 >> col) != 0 {
                            for sy in 0..scale {
                                for sx in 0..scale {
                                    self.blend(
                                        cx + col * scale + sx,
                                        cy + row as i64 * scale + sy,
                                        c,
                                    );
                                }
                            }
                        }
                    }
                }
            }
            cx += GLYPH_W as i64 * scale;
            max_w = max_w.max(cx - x);
        }
        max_w as u32
    }

    /// Copies `img` with its top-left at `(x, y)`, alpha-blended.
    pub fn blit(&mut self, img: &RgbaImage, x: i64, y: i64) {
        for (ix, iy, p) in img.enumerate_pixels() {
            self.blend(x + ix as i64, y + iy as i64, p.0);
        }
    }
}

/// Width in pixels of `s` drawn at `scale` (longest line).
pub fn text_width(s: &str, scale: u32) -> u32 {
    s.lines()
        .map(|l| l.chars().count() as u32)
        .max()
        .unwrap_or(0)
        * GLYPH_W
        * scale.max(1)
}

/// A labelled grid of images: one row per entry of `rows`, each with a label
/// drawn on its left and its images side by side. All images are drawn at
/// their own size; cells are as large as the largest image.
pub fn contact_sheet(title: &str, rows: &[(String, Vec<RgbaImage>)]) -> RgbaImage {
    let cell_w = rows
        .iter()
        .flat_map(|(_, v)| v.iter().map(|i| i.width()))
        .max()
        .unwrap_or(1);
    let cell_h = rows
        .iter()
        .flat_map(|(_, v)| v.iter().map(|i| i.height()))
        .max()
        .unwrap_or(1);
    let cols = rows.iter().map(|(_, v)| v.len()).max().unwrap_or(0) as u32;
    let label_w = rows
        .iter()
        .map(|(l, _)| text_width(l, 1))
        .max()
        .unwrap_or(0)
        + 12;
    let pad = 4;
    let title_h = GLYPH_H * 2 + 8;
    let w = label_w + cols * (cell_w + pad) + pad;
    let h = title_h + rows.len() as u32 * (cell_h + pad) + pad;
    let mut c = Canvas::new(w, h, [255, 255, 255, 255]);
    c.text(6, 6, title, 2, [20, 20, 20, 255]);
    for (r, (label, imgs)) in rows.iter().enumerate() {
        let y = (title_h + r as u32 * (cell_h + pad)) as i64;
        c.text(6, y + cell_h as i64 / 2 - 4, label, 1, [40, 40, 40, 255]);
        for (k, img) in imgs.iter().enumerate() {
            let x = (label_w + k as u32 * (cell_w + pad)) as i64;
            // A light checkerboard behind so transparent backgrounds read as such.
            for yy in 0..cell_h {
                for xx in 0..cell_w {
                    let g = if ((xx / 8) + (yy / 8)) % 2 == 0 {
                        235
                    } else {
                        250
                    };
                    c.blend(x + xx as i64, y + yy as i64, [g, g, g, 255]);
                }
            }
            c.blit(img, x, y);
        }
    }
    c.image
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_digit_and_letter_has_a_glyph() {
        for c in "0123456789abcdefghijklmnopqrstuvwxyz.-:".chars() {
            assert!(glyph(c).is_some(), "missing glyph {c}");
        }
    }

    #[test]
    fn text_marks_pixels_and_measures_width() {
        let mut c = Canvas::new(40, 12, [0, 0, 0, 255]);
        let w = c.text(1, 1, "17", 1, [255, 255, 255, 255]);
        assert_eq!(w, 12);
        assert_eq!(text_width("17", 1), 12);
        let lit = c.image.pixels().filter(|p| p.0[0] == 255).count();
        // '1' has 10 lit pixels, '7' has 11.
        assert_eq!(lit, 21);
    }

    #[test]
    fn contact_sheet_has_room_for_all_cells() {
        let img = RgbaImage::from_pixel(10, 8, image::Rgba([255, 0, 0, 255]));
        let sheet = contact_sheet(
            "t",
            &[
                ("a".into(), vec![img.clone(), img.clone()]),
                ("b".into(), vec![img]),
            ],
        );
        assert!(sheet.width() >= 20 && sheet.height() >= 16);
        assert!(sheet.pixels().any(|p| p.0 == [255, 0, 0, 255]));
    }
}
