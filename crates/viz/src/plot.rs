//! Line plots of training curves.

use crate::{Canvas, GLYPH_H};
use image::RgbaImage;

/// One named series of `(x, y)` points.
pub struct Series {
    /// Legend name.
    pub name: String,
    /// Points; non-finite ones are skipped.
    pub points: Vec<(f64, f64)>,
    /// Line colour.
    pub color: [u8; 4],
}

/// A distinct colour for series `i`.
pub fn palette(i: usize) -> [u8; 4] {
    const P: [[u8; 4]; 10] = [
        [31, 119, 180, 255],
        [214, 39, 40, 255],
        [44, 160, 44, 255],
        [255, 127, 14, 255],
        [148, 103, 189, 255],
        [140, 86, 75, 255],
        [227, 119, 194, 255],
        [127, 127, 127, 255],
        [188, 189, 34, 255],
        [23, 190, 207, 255],
    ];
    P[i % P.len()]
}

/// Draws the series in one panel with axes, tick labels and a legend.
/// `log_y` plots log10 of positive values.
pub fn line_plot(
    title: &str,
    series: &[Series],
    width: u32,
    height: u32,
    log_y: bool,
) -> RgbaImage {
    let mut c = Canvas::new(width, height, [255, 255, 255, 255]);
    let (l, r, t, b) = (56i64, 10i64, 22i64, 22i64);
    let pw = (width as i64 - l - r).max(10) as f64;
    let ph = (height as i64 - t - b).max(10) as f64;
    let fy = |y: f64| if log_y { y.max(1e-12).log10() } else { y };
    let pts: Vec<(f64, f64)> = series
        .iter()
        .flat_map(|s| s.points.iter().copied())
        .filter(|(x, y)| x.is_finite() && y.is_finite() && (!log_y || *y > 0.0))
        .map(|(x, y)| (x, fy(y)))
        .collect();
    c.text(l, 4, title, 1, [0, 0, 0, 255]);
    if pts.is_empty() {
        c.text(l + 4, t + 4, "no data", 1, [120, 120, 120, 255]);
        return c.image;
    }
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for (x, y) in &pts {
        x0 = x0.min(*x);
        x1 = x1.max(*x);
        y0 = y0.min(*y);
        y1 = y1.max(*y);
    }
    if x1 - x0 < 1e-12 {
        x1 = x0 + 1.0;
    }
    if y1 - y0 < 1e-12 {
        y0 -= 0.5;
        y1 += 0.5;
    }
    let sx = |x: f64| l as f64 + (x - x0) / (x1 - x0) * pw;
    let sy = |y: f64| t as f64 + (1.0 - (y - y0) / (y1 - y0)) * ph;
    let axis = [80, 80, 80, 255];
    c.line(l as f64, t as f64, l as f64, t as f64 + ph, 1, axis);
    c.line(
        l as f64,
        t as f64 + ph,
        l as f64 + pw,
        t as f64 + ph,
        1,
        axis,
    );
    for k in 0..=4 {
        let v = y0 + (y1 - y0) * k as f64 / 4.0;
        let yy = sy(v);
        c.line(
            l as f64 - 3.0,
            yy,
            l as f64 + pw,
            yy,
            1,
            [225, 225, 225, 255],
        );
        let label = if log_y {
            format!("{:.1e}", 10f64.powf(v))
        } else {
            format_tick(v)
        };
        c.text(2, yy as i64 - 3, &label, 1, [60, 60, 60, 255]);
        let xv = x0 + (x1 - x0) * k as f64 / 4.0;
        c.text(
            sx(xv) as i64 - 10,
            t + ph as i64 + 6,
            &format_tick(xv),
            1,
            [60, 60, 60, 255],
        );
    }
    for (i, s) in series.iter().enumerate() {
        let mut prev: Option<(f64, f64)> = None;
        for &(x, y) in &s.points {
            if !(x.is_finite() && y.is_finite()) || (log_y && y <= 0.0) {
                prev = None;
                continue;
            }
            let p = (sx(x), sy(fy(y)));
            if let Some(q) = prev {
                c.line(q.0, q.1, p.0, p.1, 1, s.color);
            }
            prev = Some(p);
        }
        let ly = t + 4 + i as i64 * GLYPH_H as i64;
        c.fill_rect(l + pw as i64 - 90, ly + 2, 8, 3, s.color);
        c.text(l + pw as i64 - 78, ly, &s.name, 1, [0, 0, 0, 255]);
    }
    c.image
}

fn format_tick(v: f64) -> String {
    let a = v.abs();
    if a >= 10000.0 {
        format!("{:.0}k", v / 1000.0)
    } else if a >= 100.0 || a == 0.0 {
        format!("{v:.0}")
    } else if a >= 1.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.3}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plot_draws_series_colour() {
        let s = Series {
            name: "loss".into(),
            points: (0..50)
                .map(|i| (i as f64, 1.0 / (1.0 + i as f64)))
                .collect(),
            color: [214, 39, 40, 255],
        };
        let img = line_plot("loss", &[s], 300, 160, true);
        assert!(img.pixels().filter(|p| p.0 == [214, 39, 40, 255]).count() > 50);
    }

    #[test]
    fn empty_and_non_finite_data_do_not_panic() {
        let s = Series {
            name: "x".into(),
            points: vec![(f64::NAN, 1.0), (1.0, f64::INFINITY)],
            color: [0, 0, 0, 255],
        };
        let _ = line_plot("empty", &[s], 100, 80, false);
        let _ = line_plot("none", &[], 100, 80, true);
    }
}
