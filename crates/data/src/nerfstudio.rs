//! One configuration as a nerfstudio / Blender `transforms.json`.
//!
//! Reading accepts nerfstudio's keys (`fl_x fl_y cx cy w h`, per-frame
//! overrides, `mask_path`, `depth_file_path` with `depth_unit_scale_factor`)
//! and Blender's synthetic scenes (`camera_angle_x`, `file_path` without an
//! extension), plus our `segmentation_path` (8-bit part ids). Writing emits
//! plain pinhole `OPENCV` with zero distortion, so that every configuration
//! opens as a static scene in other 3DGS tools.

use crate::error::{DataError, read_json};
use crate::images::{self, DEPTH_PNG_SCALE};
use crate::{Configuration, Frame};
use rayon::prelude::*;
use screwsplat_math::{Camera, Intrinsics};
use serde::{Deserialize, Serialize};
use std::collections::HashSet;
use std::path::{Path, PathBuf};

/// nerfstudio's default depth unit: millimetres to metres.
const DEFAULT_DEPTH_SCALE: f64 = 0.001;

/// Camera models that are plain pinholes once distortion is zero.
const PINHOLE_MODELS: [&str; 3] = ["OPENCV", "PINHOLE", "SIMPLE_PINHOLE"];

#[derive(Deserialize)]
struct TransformsFile {
    camera_model: Option<String>,
    #[serde(flatten)]
    intrinsics: IntrinsicKeys,
    camera_angle_x: Option<f64>,
    depth_unit_scale_factor: Option<f64>,
    frames: Vec<FrameEntry>,
}

/// Intrinsic keys that may appear at the top level and in each frame.
#[derive(Deserialize, Default, Clone, Copy)]
struct IntrinsicKeys {
    fl_x: Option<f64>,
    fl_y: Option<f64>,
    cx: Option<f64>,
    cy: Option<f64>,
    w: Option<f64>,
    h: Option<f64>,
    k1: Option<f64>,
    k2: Option<f64>,
    k3: Option<f64>,
    k4: Option<f64>,
    p1: Option<f64>,
    p2: Option<f64>,
}

#[derive(Deserialize)]
struct FrameEntry {
    file_path: String,
    transform_matrix: [[f64; 4]; 4],
    #[serde(flatten)]
    intrinsics: IntrinsicKeys,
    mask_path: Option<String>,
    depth_file_path: Option<String>,
    segmentation_path: Option<String>,
}

impl IntrinsicKeys {
    /// Non-zero distortion would silently misplace every pixel: refuse it.
    fn check_distortion(&self) -> Result<(), String> {
        for (name, v) in [
            ("k1", self.k1),
            ("k2", self.k2),
            ("k3", self.k3),
            ("k4", self.k4),
            ("p1", self.p1),
            ("p2", self.p2),
        ] {
            if let Some(v) = v
                && v != 0.0
            {
                return Err(format!(
                    "distortion {name} = {v} is not supported (undistort the images first)"
                ));
            }
        }
        Ok(())
    }
}

/// Reads one configuration from a `transforms.json`; its name is the name
/// of the folder holding the file.
pub fn read_transforms(path: &Path) -> Result<Configuration, DataError> {
    let file: TransformsFile = read_json(path, "expected a nerfstudio transforms.json")?;
    let base = path.parent().unwrap_or(Path::new("."));
    let invalid = |m: String| DataError::invalid(path, m);
    if let Some(model) = &file.camera_model
        && !PINHOLE_MODELS.contains(&model.as_str())
    {
        return Err(invalid(format!(
            "camera_model {model:?} is not supported (expected one of {PINHOLE_MODELS:?})"
        )));
    }
    file.intrinsics.check_distortion().map_err(invalid)?;
    if file.frames.is_empty() {
        return Err(invalid(
            "the configuration has no frames (\"frames\" is empty)".into(),
        ));
    }
    let depth_scale = file.depth_unit_scale_factor.unwrap_or(DEFAULT_DEPTH_SCALE);
    if !(depth_scale.is_finite() && depth_scale > 0.0) {
        return Err(invalid(format!(
            "depth_unit_scale_factor {depth_scale} must be positive"
        )));
    }
    let results: Vec<Result<Frame, DataError>> = file
        .frames
        .par_iter()
        .enumerate()
        .map(|(i, f)| read_frame(path, base, &file, i, f, depth_scale))
        .collect();
    let mut frames = results.into_iter().collect::<Result<Vec<_>, _>>()?;
    // Two frames may share a file stem ("train/r_0", "test/r_0"); frame
    // names must be unique, so those fall back to the whole relative path.
    let mut seen = HashSet::new();
    for (frame, entry) in frames.iter_mut().zip(&file.frames) {
        if !seen.insert(frame.name.clone()) {
            frame.name = entry
                .file_path
                .trim_start_matches("./")
                .trim_end_matches(".png")
                .trim_end_matches(".jpg")
                .replace(['/', '\\'], "_");
            seen.insert(frame.name.clone());
        }
    }
    let name = base
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| ".".into());
    Ok(Configuration {
        name,
        values: None,
        frames,
    })
}

fn read_frame(
    json: &Path,
    base: &Path,
    file: &TransformsFile,
    i: usize,
    f: &FrameEntry,
    depth_scale: f64,
) -> Result<Frame, DataError> {
    let at = |m: String| DataError::invalid(json, format!("frame {i} ({}): {m}", f.file_path));
    f.intrinsics.check_distortion().map_err(at)?;
    let image_path = images::resolve_with_extension(base, &f.file_path).map_err(|tried| {
        DataError::missing(
            tried,
            &format!(
                "frame {i}'s file_path in {}; also tried .png and .jpg",
                json.display()
            ),
        )
    })?;
    let top = &file.intrinsics;
    let own = &f.intrinsics;
    let size = |key: &str, v: Option<f64>| -> Result<Option<u32>, DataError> {
        match v {
            None => Ok(None),
            Some(v) if v.fract() == 0.0 && v >= 1.0 && v <= u32::MAX as f64 => Ok(Some(v as u32)),
            Some(v) => Err(at(format!("{key} = {v} is not a positive whole number"))),
        }
    };
    let (given_w, given_h) = (size("w", own.w.or(top.w))?, size("h", own.h.or(top.h))?);
    let mismatch = |iw: u32, ih: u32, w: u32, h: u32| {
        format!(
            "image is {iw}x{ih} but {} gives w = {w}, h = {h} for frame {i}",
            json.display()
        )
    };
    // With the size given, the header is checked before any pixel is decoded.
    let image = match (given_w, given_h) {
        (Some(w), Some(h)) => {
            images::load_rgba_sized(&image_path, (w, h), |iw, ih| mismatch(iw, ih, w, h))?
        }
        _ => images::load_rgba(&image_path)?,
    };
    let (iw, ih) = image.dimensions();
    let (w, h) = (given_w.unwrap_or(iw), given_h.unwrap_or(ih));
    if (w, h) != (iw, ih) {
        return Err(DataError::invalid(&image_path, mismatch(iw, ih, w, h)));
    }
    let fx = match own.fl_x.or(top.fl_x) {
        Some(fx) => fx,
        None => match file.camera_angle_x {
            Some(a) => 0.5 * w as f64 / (0.5 * a).tan(),
            None => {
                return Err(at(
                    "no focal length (neither fl_x nor camera_angle_x)".into()
                ));
            }
        },
    };
    let intrinsics = Intrinsics {
        fx,
        fy: own.fl_y.or(top.fl_y).unwrap_or(fx),
        cx: own.cx.or(top.cx).unwrap_or(0.5 * w as f64),
        cy: own.cy.or(top.cy).unwrap_or(0.5 * h as f64),
        width: w,
        height: h,
    };
    intrinsics.validate().map_err(at)?;
    let camera = Camera::from_opengl_c2w(intrinsics, f.transform_matrix)
        .map_err(|e| at(format!("transform_matrix is not a rigid transform: {e}")))?;

    let aux = |rel: &Option<String>, key: &str| -> Result<Option<PathBuf>, DataError> {
        let Some(rel) = rel else { return Ok(None) };
        images::resolve_with_extension(base, rel)
            .map(Some)
            .map_err(|tried| {
                DataError::missing(tried, &format!("frame {i}'s {key} in {}", json.display()))
            })
    };
    let wrong_size = |p: &Path, what: &str, sw: u32, sh: u32| {
        DataError::invalid(
            p,
            format!("{what} is {sw}x{sh} but frame {i}'s image is {iw}x{ih}"),
        )
    };
    let mask = match aux(&f.mask_path, "mask_path")? {
        None => None,
        Some(p) => {
            let m = images::load_mask(&p)?;
            if m.dimensions() != (iw, ih) {
                return Err(wrong_size(&p, "mask", m.width(), m.height()));
            }
            Some(m)
        }
    };
    let depth = match aux(&f.depth_file_path, "depth_file_path")? {
        None => None,
        Some(p) => {
            let (d, dw, dh) = images::load_depth(&p, depth_scale)?;
            if (dw, dh) != (iw, ih) {
                return Err(wrong_size(&p, "depth", dw, dh));
            }
            Some(d)
        }
    };
    let segmentation = match aux(&f.segmentation_path, "segmentation_path")? {
        None => None,
        Some(p) => {
            let s = images::load_segmentation(&p)?;
            if s.dimensions() != (iw, ih) {
                return Err(wrong_size(&p, "segmentation", s.width(), s.height()));
            }
            Some(s)
        }
    };
    Ok(Frame {
        name: stem(&image_path),
        camera,
        image,
        mask,
        depth,
        segmentation,
    })
}

pub(crate) fn stem(p: &Path) -> String {
    p.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

#[derive(Serialize)]
struct OutFile {
    camera_model: &'static str,
    fl_x: f64,
    fl_y: f64,
    cx: f64,
    cy: f64,
    w: u32,
    h: u32,
    k1: f64,
    k2: f64,
    p1: f64,
    p2: f64,
    depth_unit_scale_factor: f64,
    frames: Vec<OutFrame>,
}

#[derive(Serialize)]
struct OutFrame {
    file_path: String,
    transform_matrix: [[f64; 4]; 4],
    #[serde(skip_serializing_if = "Option::is_none")]
    fl_x: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    fl_y: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    cx: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    cy: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    w: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    h: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    mask_path: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    depth_file_path: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    segmentation_path: Option<String>,
}

/// File names of a frame's images: `image_000` gives `images/image_000.png`,
/// `depths/depth_000.png`, `segmentation/seg_000.png`, `masks/mask_000.png`;
/// other names are used as they are in each folder.
struct FrameFiles {
    image: String,
    depth: String,
    segmentation: String,
    mask: String,
}

fn frame_files(name: &str) -> FrameFiles {
    match name.strip_prefix("image_") {
        Some(id) => FrameFiles {
            image: format!("images/image_{id}.png"),
            depth: format!("depths/depth_{id}.png"),
            segmentation: format!("segmentation/seg_{id}.png"),
            mask: format!("masks/mask_{id}.png"),
        },
        None => FrameFiles {
            image: format!("images/{name}.png"),
            depth: format!("depths/{name}.png"),
            segmentation: format!("segmentation/{name}.png"),
            mask: format!("masks/{name}.png"),
        },
    }
}

/// A frame or folder name that is safe as one path component.
pub(crate) fn check_component(name: &str) -> Result<(), String> {
    let ok = !name.is_empty()
        && name != "."
        && name != ".."
        && !name.starts_with('.')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.' | '+'));
    if ok {
        Ok(())
    } else {
        Err(format!(
            "name {name:?} cannot be a file name (use letters, digits, '_', '-', '.', '+', not starting with '.')"
        ))
    }
}

/// Writes `config` into `dir` (created if needed): `transforms.json`, RGBA
/// PNG images, 16-bit millimetre depth PNGs, 8-bit segmentation and mask
/// PNGs where the frames have them. Images are encoded in parallel.
pub fn write_transforms(config: &Configuration, dir: &Path) -> Result<(), DataError> {
    let json_path = dir.join("transforms.json");
    let invalid = |m: String| DataError::invalid(&json_path, m);
    let first = config
        .frames
        .first()
        .ok_or_else(|| invalid(format!("configuration {:?} has no frames", config.name)))?;
    let mut names = HashSet::new();
    for f in &config.frames {
        check_component(&f.name).map_err(|m| invalid(format!("frame {:?}: {m}", f.name)))?;
        if !names.insert(f.name.as_str()) {
            return Err(invalid(format!("two frames are named {:?}", f.name)));
        }
    }
    let mkdir = |sub: &str| {
        let p = dir.join(sub);
        std::fs::create_dir_all(&p).map_err(|e| DataError::io(&p, e))
    };
    mkdir("images")?;
    if config.frames.iter().any(|f| f.depth.is_some()) {
        mkdir("depths")?;
    }
    if config.frames.iter().any(|f| f.segmentation.is_some()) {
        mkdir("segmentation")?;
    }
    if config.frames.iter().any(|f| f.mask.is_some()) {
        mkdir("masks")?;
    }
    config
        .frames
        .par_iter()
        .map(|f| {
            let files = frame_files(&f.name);
            images::save_png(&dir.join(&files.image), &f.image)?;
            let (w, h) = f.image.dimensions();
            if let Some(d) = &f.depth {
                images::save_depth_png(&dir.join(&files.depth), d, w, h)?;
            }
            if let Some(s) = &f.segmentation {
                images::save_png(&dir.join(&files.segmentation), s)?;
            }
            if let Some(m) = &f.mask {
                images::save_png(&dir.join(&files.mask), m)?;
            }
            Ok(())
        })
        .collect::<Vec<Result<(), DataError>>>()
        .into_iter()
        .collect::<Result<(), DataError>>()?;

    let k0 = first.camera.intrinsics;
    let differs = |a: f64, b: f64| (a != b).then_some(a);
    let frames = config
        .frames
        .iter()
        .map(|f| {
            let files = frame_files(&f.name);
            let k = f.camera.intrinsics;
            OutFrame {
                file_path: files.image,
                transform_matrix: f.camera.to_opengl_c2w().to_rows(),
                fl_x: differs(k.fx, k0.fx),
                fl_y: differs(k.fy, k0.fy),
                cx: differs(k.cx, k0.cx),
                cy: differs(k.cy, k0.cy),
                w: (k.width != k0.width).then_some(k.width),
                h: (k.height != k0.height).then_some(k.height),
                mask_path: f.mask.as_ref().map(|_| files.mask),
                depth_file_path: f.depth.as_ref().map(|_| files.depth),
                segmentation_path: f.segmentation.as_ref().map(|_| files.segmentation),
            }
        })
        .collect();
    let out = OutFile {
        camera_model: "OPENCV",
        fl_x: k0.fx,
        fl_y: k0.fy,
        cx: k0.cx,
        cy: k0.cy,
        w: k0.width,
        h: k0.height,
        k1: 0.0,
        k2: 0.0,
        p1: 0.0,
        p2: 0.0,
        depth_unit_scale_factor: DEPTH_PNG_SCALE,
        frames,
    };
    write_json(&json_path, &out)
}

/// Writes pretty JSON; refuses non-finite numbers, which JSON cannot carry.
pub(crate) fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), DataError> {
    let text = serde_json::to_string_pretty(value)
        .map_err(|e| DataError::invalid(path, format!("cannot encode JSON: {e}")))?;
    crate::error::write_file(path, (text + "\n").as_bytes())
}
