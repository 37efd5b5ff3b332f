//! One PNG that shows what a run recovered, readable without anything
//! else at hand.
//!
//! # Layout
//! From the top, with an 8-pixel margin:
//!
//! 1. a title (scale 2) and a line of model facts;
//! 2. column headings, then one row per view: its label (first
//!    [`LABEL_CHARS`] characters), the input image from the dataset
//!    (a grey cell saying so when no dataset is given), the render, the
//!    part segmentation in the evaluation's part colours, and the render
//!    with each recovered axis drawn through its origin (revolute red,
//!    prismatic blue, labelled with the joint's number);
//! 3. a legend of the axis and part colours;
//! 4. a table of the joints: type, unit axis, origin, limits (degrees for
//!    revolute, scene units for prismatic joints) and confidence;
//! 5. the training curves: the run's `curves.png` as it is (scaled down
//!    only when wider than [`MAX_CURVES_WIDTH`]), or, without one, loss and
//!    PSNR drawn from `train_log.jsonl`, or a line saying neither exists.
//!
//! With a dataset, the views are frames of its training configuration
//! `config` spread evenly over its frames, rendered from their own cameras
//! at the cell size; without one they are cameras of the paper's rig.

use crate::anim::joint_limits;
use crate::error::{ExportError, Result};
use glam::DVec3;
use image::RgbaImage;
use image::imageops::FilterType;
use screwsplat_data::Dataset;
use screwsplat_math::JointKind;
use screwsplat_math::{Camera, paper_rig};
use screwsplat_model::Model;
use screwsplat_run::view::WHITE;
use screwsplat_run::view::part_colour;
use screwsplat_run::{JointReport, Pose, Selection, render_view, write_atomic};
use screwsplat_viz::plot::{Series, line_plot, palette};
use screwsplat_viz::{Canvas, GLYPH_H, GLYPH_W, text_width};
use std::path::Path;

/// Margin around the sheet, in pixels.
pub const MARGIN: u32 = 8;
/// Gap between cells.
pub const PAD: u32 = 4;
/// Characters of a view label shown.
pub const LABEL_CHARS: usize = 14;
/// Widest training-curves image drawn at its own size.
pub const MAX_CURVES_WIDTH: u32 = 2048;
/// Colour of revolute axes.
pub const REVOLUTE_COLOUR: [u8; 4] = [220, 30, 30, 255];
/// Colour of prismatic axes.
pub const PRISMATIC_COLOUR: [u8; 4] = [30, 80, 230, 255];

/// Columns of the view rows.
const COLUMNS: [&str; 4] = ["input", "render", "parts", "axes"];
/// Rig cameras used without a dataset, in order: varied azimuths and
/// elevations (rings of 12 from 10 to 60 degrees).
const RIG_VIEWS: [usize; 8] = [13, 19, 28, 34, 4, 46, 22, 40];
/// Height of the title strip (scale-2 text).
const TITLE_H: u32 = 2 * GLYPH_H + 8;
/// Height of a one-line strip of scale-1 text.
const LINE_H: u32 = GLYPH_H + 4;

/// What the sheet shows.
#[derive(Debug, Clone, PartialEq)]
pub struct SummaryOptions {
    /// Title at the top.
    pub title: String,
    /// Views (rows), 1 to 8.
    pub views: usize,
    /// Training configuration shown.
    pub config: usize,
    /// Width of each image cell; the height follows the cameras' aspect.
    pub cell_width: u32,
}

impl Default for SummaryOptions {
    /// "ScrewSplat run summary", 3 views of configuration 0, 240-pixel
    /// cells.
    fn default() -> Self {
        Self {
            title: "ScrewSplat run summary".into(),
            views: 3,
            config: 0,
            cell_width: 240,
        }
    }
}

/// One row: a label, a camera at cell size, and the input image if any.
struct ViewSpec {
    label: String,
    camera: Camera,
    input: Option<RgbaImage>,
}

fn views(
    model: &Model,
    dataset: Option<&Dataset>,
    opts: &SummaryOptions,
) -> Result<(Vec<ViewSpec>, u32, u32)> {
    let cw = opts.cell_width;
    let Some(ds) = dataset else {
        let ch = (cw as f64 * 0.75).round().max(1.0) as u32;
        let rig = paper_rig(cw, ch);
        let v = RIG_VIEWS[..opts.views]
            .iter()
            .map(|&i| ViewSpec {
                label: format!("rig camera {i}"),
                camera: rig[i],
                input: None,
            })
            .collect();
        return Ok((v, cw, ch));
    };
    if ds.configurations.len() != model.n_configs() {
        return Err(ExportError::Options(format!(
            "the dataset has {} training configurations but the model was fitted to {}: it \
             belongs to another dataset",
            ds.configurations.len(),
            model.n_configs()
        )));
    }
    let config = ds.configurations.get(opts.config).ok_or_else(|| {
        ExportError::Options(format!(
            "configuration {} does not exist: the dataset has {}",
            opts.config,
            ds.configurations.len()
        ))
    })?;
    if config.frames.is_empty() {
        return Err(ExportError::Options(format!(
            "configuration {} of the dataset has no frames",
            config.name
        )));
    }
    let k = &config.frames[0].camera.intrinsics;
    let ch = (cw as f64 * k.height as f64 / k.width as f64)
        .round()
        .clamp(1.0, 4096.0) as u32;
    let n = config.frames.len();
    let picks: Vec<usize> = (0..opts.views.min(n))
        .map(|v| v * n / opts.views.min(n))
        .collect();
    let v = picks
        .into_iter()
        .map(|i| {
            let f = &config.frames[i];
            ViewSpec {
                label: f.name.clone(),
                camera: f.camera.scaled_to(cw, ch),
                input: Some(image::imageops::resize(
                    &f.image,
                    cw,
                    ch,
                    FilterType::Triangle,
                )),
            }
        })
        .collect();
    Ok((v, cw, ch))
}

/// Half the length of the drawn axis segments: 0.6 of the diagonal of the
/// visible Gaussians' box, so an axis crosses the whole object.
fn axis_half_length(model: &Model) -> f64 {
    let g = &model.gaussians;
    let pts: Vec<[f32; 3]> = (0..g.len())
        .filter(|&i| g.opacity(i) >= 0.005)
        .map(|i| g.means[i])
        .collect();
    match screwsplat_geometry::bounds_of(&pts) {
        Some((lo, hi)) => (0.6 * (hi - lo).length()).max(0.05),
        None => 0.2,
    }
}

/// Draws every joint's axis over `canvas` (a render from `camera`), with
/// its number at the positive end.
fn draw_axes(canvas: &mut Canvas, camera: &Camera, joints: &[JointReport], half: f64) {
    for (i, j) in joints.iter().enumerate() {
        let (a, o) = (DVec3::from_array(j.axis), DVec3::from_array(j.origin));
        if !(a.is_finite() && o.is_finite()) || a.length() < 1e-12 {
            continue;
        }
        let a = a.normalize();
        let c = match j.kind {
            JointKind::Revolute => REVOLUTE_COLOUR,
            JointKind::Prismatic => PRISMATIC_COLOUR,
        };
        // Sampled so that a segment crossing behind the camera is drawn
        // only where it is in front.
        const STEPS: usize = 64;
        let mut prev = None;
        for s in 0..=STEPS {
            let t = -half + 2.0 * half * s as f64 / STEPS as f64;
            let p = camera.project(o + a * t).map(|(uv, _)| uv);
            if let (Some(p0), Some(p1)) = (prev, p) {
                let (p0, p1): (glam::DVec2, glam::DVec2) = (p0, p1);
                canvas.line(p0.x, p0.y, p1.x, p1.y, 2, c);
            }
            prev = p;
        }
        if let Some((uv, _)) = camera.project(o) {
            canvas.fill_rect(uv.x as i64 - 2, uv.y as i64 - 2, 5, 5, c);
        }
        if let Some((uv, _)) = camera.project(o + a * half) {
            canvas.text(uv.x as i64 + 3, uv.y as i64 - 3, &i.to_string(), 1, c);
        }
    }
}

/// Formats a vector with a sign and `dp` decimals per entry.
fn vec3(v: [f64; 3], dp: usize) -> String {
    format!("[{:+.dp$} {:+.dp$} {:+.dp$}]", v[0], v[1], v[2])
}

/// The lines of the joint table.
fn table(joints: &[JointReport]) -> Result<Vec<(String, [u8; 4])>> {
    let ink = [30, 30, 30, 255];
    let mut out = vec![(
        format!("recovered joints: {}", joints.len()),
        [0, 0, 0, 255],
    )];
    if joints.is_empty() {
        out.push(("none: the model is one rigid body".into(), ink));
        return Ok(out);
    }
    out.push((
        format!(
            "{:<3}{:<11}{:<24}{:<27}{:<24}{}",
            "#", "type", "axis", "origin", "limits", "conf"
        ),
        [90, 90, 90, 255],
    ));
    for (i, j) in joints.iter().enumerate() {
        let (lo, hi) = joint_limits(i, j)?;
        let (limits, colour) = match j.kind {
            JointKind::Revolute => (
                format!("{:.1} .. {:.1} deg", lo.to_degrees(), hi.to_degrees()),
                REVOLUTE_COLOUR,
            ),
            JointKind::Prismatic => (format!("{lo:.4} .. {hi:.4}"), PRISMATIC_COLOUR),
        };
        out.push((
            format!(
                "{:<3}{:<11}{:<24}{:<27}{:<24}{:.3}",
                i,
                j.kind.as_str(),
                vec3(j.axis, 3),
                vec3(j.origin, 4),
                limits,
                j.confidence
            ),
            colour,
        ));
    }
    Ok(out)
}

/// The training curves of a run folder, or a line saying why there are
/// none.
fn curves(run_dir: Option<&Path>) -> std::result::Result<RgbaImage, String> {
    let Some(dir) = run_dir else {
        return Err("training curves: no run folder given".into());
    };
    let paths = screwsplat_run::RunPaths::new(dir);
    let png = paths.curves;
    if png.is_file() {
        let img = image::open(&png)
            .map_err(|e| format!("training curves: curves.png cannot be read ({e})"))?
            .to_rgba8();
        if img.width() > MAX_CURVES_WIDTH {
            let h = (img.height() as f64 * MAX_CURVES_WIDTH as f64 / img.width() as f64)
                .round()
                .max(1.0) as u32;
            return Ok(image::imageops::resize(
                &img,
                MAX_CURVES_WIDTH,
                h,
                FilterType::Triangle,
            ));
        }
        return Ok(img);
    }
    let text = std::fs::read_to_string(&paths.log)
        .map_err(|_| "training curves: no curves.png or train_log.jsonl in the run folder")?;
    let (mut loss, mut psnr) = (Vec::new(), Vec::new());
    // Lines are read leniently (a killed run leaves half a line), and
    // only the fields plotted are needed.
    for line in text.lines() {
        let Ok(v) = serde_json::from_str::<serde_json::Value>(line) else {
            continue;
        };
        let Some(step) = v.get("step").and_then(|s| s.as_f64()) else {
            continue;
        };
        let num = |k: &str| v.get(k).and_then(|x| x.as_f64()).unwrap_or(f64::NAN);
        loss.push((step, num("loss")));
        psnr.push((step, num("psnr")));
    }
    if loss.is_empty() {
        return Err("training curves: train_log.jsonl holds no records".into());
    }
    let a = line_plot(
        "loss",
        &[Series {
            name: "loss".into(),
            points: loss,
            color: palette(0),
        }],
        450,
        220,
        true,
    );
    let b = line_plot(
        "PSNR (dB)",
        &[Series {
            name: "psnr".into(),
            points: psnr,
            color: palette(2),
        }],
        450,
        220,
        false,
    );
    let mut c = Canvas::new(900, 220, [255, 255, 255, 255]);
    c.blit(&a, 0, 0);
    c.blit(&b, 450, 0);
    Ok(c.image)
}

fn to_rgba(img: image::RgbImage) -> RgbaImage {
    image::DynamicImage::ImageRgb8(img).to_rgba8()
}

/// The sheet of the module documentation for `model` and its recovered
/// `joints`; `dataset` gives the input images (and the cameras),
/// `run_dir` the training curves.
pub fn summary_sheet(
    model: &Model,
    joints: &[JointReport],
    dataset: Option<&Dataset>,
    run_dir: Option<&Path>,
    opts: &SummaryOptions,
) -> Result<RgbaImage> {
    if !(1..=RIG_VIEWS.len()).contains(&opts.views) {
        return Err(ExportError::Options(format!(
            "{} views; 1 to {} are allowed",
            opts.views,
            RIG_VIEWS.len()
        )));
    }
    if !(16..=2048).contains(&opts.cell_width) {
        return Err(ExportError::Options(format!(
            "cell width {} is outside 16 .. 2048",
            opts.cell_width
        )));
    }
    let table = table(joints)?;
    let (specs, cw, ch) = views(model, dataset, opts)?;
    let pose = Pose::Config(opts.config);
    let half = axis_half_length(model);
    let mut rows = Vec::with_capacity(specs.len());
    for s in &specs {
        let view = render_view(model, pose, Selection::Whole, &s.camera, WHITE)?;
        let render = to_rgba(view.rgb_image()?);
        let parts = to_rgba(view.segmentation_image()?);
        let mut axes = Canvas {
            image: render.clone(),
        };
        draw_axes(&mut axes, &s.camera, joints, half);
        rows.push([render, parts, axes.image]);
    }
    let curves = curves(run_dir);

    let label_w = LABEL_CHARS as u32 * GLYPH_W + 8;
    let grid_w = label_w + COLUMNS.len() as u32 * (cw + PAD);
    let table_w = table
        .iter()
        .map(|(l, _)| text_width(l, 1))
        .max()
        .unwrap_or(0);
    let facts = format!(
        "{} gaussians, {} screws, {} joints recovered, configuration {} of {}",
        model.gaussians.len(),
        model.screws.len(),
        joints.len(),
        opts.config,
        model.n_configs()
    );
    let (curves_w, curves_h) = match &curves {
        Ok(img) => img.dimensions(),
        Err(line) => (text_width(line, 1), LINE_H),
    };
    let content_w = grid_w
        .max(table_w)
        .max(curves_w)
        .max(text_width(&opts.title, 2))
        .max(text_width(&facts, 1));
    let width = 2 * MARGIN + content_w;
    let height = MARGIN
        + TITLE_H
        + LINE_H
        + LINE_H
        + specs.len() as u32 * (ch + PAD)
        + LINE_H
        + PAD
        + table.len() as u32 * GLYPH_H
        + PAD
        + curves_h
        + MARGIN;
    let mut c = Canvas::new(width, height, [255, 255, 255, 255]);
    let ink = [20, 20, 20, 255];
    let x0 = MARGIN as i64;
    let mut y = MARGIN as i64;
    c.text(x0, y, &opts.title, 2, ink);
    y += TITLE_H as i64;
    c.text(x0, y, &facts, 1, [70, 70, 70, 255]);
    y += LINE_H as i64;
    for (k, name) in COLUMNS.iter().enumerate() {
        let x = x0 + (label_w + k as u32 * (cw + PAD)) as i64;
        c.text(x, y, name, 1, ink);
    }
    y += LINE_H as i64;
    for (s, imgs) in specs.iter().zip(&rows) {
        let label: String = s.label.chars().take(LABEL_CHARS).collect();
        c.text(x0, y + ch as i64 / 2 - 4, &label, 1, ink);
        let cell_x = |k: usize| x0 + (label_w + k as u32 * (cw + PAD)) as i64;
        match &s.input {
            Some(img) => c.blit(img, cell_x(0), y),
            None => {
                c.fill_rect(cell_x(0), y, cw, ch, [225, 225, 225, 255]);
                c.text(cell_x(0) + 4, y + 4, "no dataset", 1, [110, 110, 110, 255]);
            }
        }
        for (k, img) in imgs.iter().enumerate() {
            c.blit(img, cell_x(k + 1), y);
        }
        // A thin frame in the gap around each cell, so white renders do
        // not melt into the white page.
        for k in 0..COLUMNS.len() {
            let (x, w, h) = (cell_x(k) as f64 - 1.0, cw as f64 + 1.0, ch as f64 + 1.0);
            let yy = y as f64 - 1.0;
            let frame = [200, 200, 200, 255];
            c.line(x, yy, x + w, yy, 1, frame);
            c.line(x, yy + h, x + w, yy + h, 1, frame);
            c.line(x, yy, x, yy + h, 1, frame);
            c.line(x + w, yy, x + w, yy + h, 1, frame);
        }
        y += (ch + PAD) as i64;
    }
    // Legend: axis colours, then part colours.
    let mut x = x0;
    for (name, colour) in [
        ("revolute axis", REVOLUTE_COLOUR),
        ("prismatic axis", PRISMATIC_COLOUR),
    ] {
        c.fill_rect(x, y + 2, 10, 4, colour);
        x += 14 + c.text(x + 14, y, name, 1, ink) as i64 + 12;
    }
    for p in 0..model.gaussians.n_parts.min(10) {
        let [r, g, b] = part_colour(p as u16);
        c.fill_rect(x, y, 7, 7, [r, g, b, 255]);
        let name = if p == 0 {
            "base".to_string()
        } else {
            format!("part {p}")
        };
        x += 10 + c.text(x + 10, y, &name, 1, ink) as i64 + 10;
    }
    y += (LINE_H + PAD) as i64;
    for (line, colour) in &table {
        c.text(x0, y, line, 1, *colour);
        y += GLYPH_H as i64;
    }
    y += PAD as i64;
    match &curves {
        Ok(img) => c.blit(img, x0, y),
        Err(line) => {
            c.text(x0, y, line, 1, [110, 110, 110, 255]);
        }
    }
    Ok(c.image)
}

/// Writes [`summary_sheet`] to `path` as a PNG, atomically; returns its
/// size.
pub fn write_summary(
    path: &Path,
    model: &Model,
    joints: &[JointReport],
    dataset: Option<&Dataset>,
    run_dir: Option<&Path>,
    opts: &SummaryOptions,
) -> Result<(u32, u32)> {
    let img = summary_sheet(model, joints, dataset, run_dir, opts)?;
    let mut bytes = std::io::Cursor::new(Vec::new());
    img.write_to(&mut bytes, image::ImageFormat::Png)
        .map_err(|e| ExportError::Encode {
            what: "the summary PNG",
            message: e.to_string(),
        })?;
    write_atomic(path, bytes.get_ref())?;
    Ok(img.dimensions())
}

/// Whether a pixel is the sheet's white background.
#[cfg(test)]
fn is_background(p: &image::Rgba<u8>) -> bool {
    p.0 == [255, 255, 255, 255]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::{test_camera, test_model};
    use image::Rgba;
    use screwsplat_data::{Configuration, Format, Frame};

    fn count(img: &RgbaImage, colour: [u8; 4]) -> usize {
        img.pixels().filter(|p| p.0 == colour).count()
    }

    #[test]
    fn the_sheet_has_its_size_and_content() {
        let model = test_model();
        let joints = screwsplat_run::joints(&model, screwsplat_model::ACTIVE_CONFIDENCE);
        let dir = tempfile::tempdir().unwrap();
        let curves = RgbaImage::from_pixel(300, 120, Rgba([10, 200, 10, 255]));
        curves.save(dir.path().join("curves.png")).unwrap();
        let opts = SummaryOptions {
            cell_width: 160,
            ..SummaryOptions::default()
        };
        let out = dir.path().join("summary.png");
        let (w, h) = write_summary(&out, &model, &joints, None, Some(dir.path()), &opts).unwrap();
        let img = image::open(&out).unwrap().to_rgba8();
        assert_eq!(img.dimensions(), (w, h));
        // Label column, four 160-wide cells; rows 120 high (the rig's 4:3).
        let grid_w = LABEL_CHARS as u32 * GLYPH_W + 8 + 4 * (160 + PAD);
        assert_eq!(w, 2 * MARGIN + grid_w);
        let table_lines = 2 + joints.len() as u32;
        assert_eq!(
            h,
            MARGIN
                + TITLE_H
                + 2 * LINE_H
                + 3 * (120 + PAD)
                + LINE_H
                + PAD
                + table_lines * GLYPH_H
                + PAD
                + 120
                + MARGIN
        );
        let ink = img.pixels().filter(|p| !is_background(p)).count();
        assert!(ink > (w * h) as usize / 10, "{ink} non-background pixels");
        assert_eq!(count(&img, [10, 200, 10, 255]), 300 * 120, "curves image");
        // Both axes are drawn (and their table rows and legend).
        assert!(count(&img, REVOLUTE_COLOUR) > 200);
        assert!(count(&img, PRISMATIC_COLOUR) > 200);
    }

    #[test]
    fn dataset_images_fill_the_input_column() {
        let model = test_model();
        let cam = test_camera();
        let frames: Vec<Frame> = (0..4)
            .map(|i| Frame {
                name: format!("frame_{i}"),
                camera: cam,
                image: RgbaImage::from_pixel(64, 48, Rgba([250, 0, 250, 255])),
                mask: None,
                depth: None,
                segmentation: None,
            })
            .collect();
        let ds = Dataset {
            source: "memory".into(),
            format: Format::Memory,
            configurations: (0..2)
                .map(|k| Configuration {
                    name: k.to_string(),
                    values: None,
                    frames: frames.clone(),
                })
                .collect(),
            eval: Vec::new(),
            ground_truth: None,
            capture: None,
            left_out: Vec::new(),
        };
        let opts = SummaryOptions {
            cell_width: 64,
            views: 2,
            config: 1,
            ..SummaryOptions::default()
        };
        let img = summary_sheet(&model, &[], Some(&ds), None, &opts).unwrap();
        assert_eq!(count(&img, [250, 0, 250, 255]), 2 * 64 * 48);
        // The wrong dataset is refused.
        let mut other = ds.clone();
        other.configurations.pop();
        let e = summary_sheet(&model, &[], Some(&other), None, &opts)
            .unwrap_err()
            .to_string();
        assert!(e.contains("belongs to another dataset"), "{e}");
        let e = summary_sheet(
            &model,
            &[],
            None,
            None,
            &SummaryOptions { views: 0, ..opts },
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("0 views"), "{e}");
    }
}
