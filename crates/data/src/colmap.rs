//! COLMAP sparse models (`cameras`, `images`, `points3D`, as `.txt` or
//! `.bin`) read as a dataset of several configurations.
//!
//! ```text
//! <root>/sparse/0/cameras.bin|txt     or <root>/sparse/… or <root>/…
//! <root>/sparse/0/images.bin|txt
//! <root>/sparse/0/points3D.bin|txt    (optional)
//! <root>/images/<config>/<name>       one subfolder per configuration
//! <root>/configurations.json          or: which image is in which
//! <root>/masks/<image name>[.png]     optional, 0 = background
//! ```
//!
//! An image's configuration is the first component of its COLMAP name
//! (`closed/0001.jpg`), or the one `configurations.json` gives it:
//! `{"configurations": [{"name": "closed", "images": ["0001.jpg", …]}, …]}`
//! (configurations in that order; without it, in natural order of their
//! names). Images COLMAP did not register are left out, and so are model
//! images `configurations.json` does not name; the dataset's warnings list
//! both. A name in `configurations.json` that is neither in the model nor
//! under `images/` is refused as a misspelling.
//!
//! PINHOLE and SIMPLE_PINHOLE cameras are used as they are;
//! SIMPLE_RADIAL, RADIAL and OPENCV images (and their masks) are
//! undistorted on read to the pinhole camera with the same focal lengths
//! and principal point. Other models are refused, naming the model
//! (`colmap image_undistorter` writes PINHOLE images from any of them).
//!
//! The poses are normalised on read into the frame every fit assumes (the
//! object at the origin, cameras about a unit distance away, z up), and
//! the similarity is kept in [`Dataset::capture`] so that outputs can be
//! given back in the capture's units ([`CaptureFrame`]).

use crate::dataset::{Configuration, Dataset, Format, Frame};
use crate::error::{DataError, read_file, read_json};
use crate::images;
use crate::validate::{Origins, validate_with};
use glam::{DMat3, DQuat, DVec3};
use image::{GrayImage, RgbaImage};
use screwsplat_math::{Camera, CaptureFrame, Intrinsics, Rigid};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The optional file that assigns images to configurations.
pub const CONFIGURATIONS_FILE: &str = "configurations.json";

/// One COLMAP camera.
#[derive(Debug, Clone, PartialEq)]
pub struct SparseCamera {
    /// COLMAP's model name (`PINHOLE`, `SIMPLE_RADIAL`, …).
    pub model: String,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// The model's parameters, in COLMAP's order.
    pub params: Vec<f64>,
}

/// One registered COLMAP image.
#[derive(Debug, Clone, PartialEq)]
pub struct SparseImage {
    /// COLMAP's image id.
    pub id: u32,
    /// World-to-camera rotation as a unit quaternion `(w, x, y, z)`.
    pub qvec: [f64; 4],
    /// World-to-camera translation.
    pub tvec: [f64; 3],
    /// The camera it was taken with.
    pub camera_id: u32,
    /// Its name, relative to the image folder.
    pub name: String,
}

/// One COLMAP 3D point.
#[derive(Debug, Clone, PartialEq)]
pub struct SparsePoint {
    /// Position.
    pub xyz: [f64; 3],
    /// Colour.
    pub rgb: [u8; 3],
}

/// A COLMAP sparse model.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SparseModel {
    /// Cameras by id.
    pub cameras: BTreeMap<u32, SparseCamera>,
    /// Registered images, in the file's order.
    pub images: Vec<SparseImage>,
    /// 3D points (empty when the model has no `points3D` file).
    pub points: Vec<SparsePoint>,
}

/// COLMAP's camera models: id, name and parameter count.
const MODELS: [(i32, &str, usize); 11] = [
    (0, "SIMPLE_PINHOLE", 3),
    (1, "PINHOLE", 4),
    (2, "SIMPLE_RADIAL", 4),
    (3, "RADIAL", 5),
    (4, "OPENCV", 8),
    (5, "OPENCV_FISHEYE", 8),
    (6, "FULL_OPENCV", 12),
    (7, "FOV", 5),
    (8, "SIMPLE_RADIAL_FISHEYE", 4),
    (9, "RADIAL_FISHEYE", 5),
    (10, "THIN_PRISM_FISHEYE", 12),
];

fn param_count(model: &str) -> Option<usize> {
    MODELS.iter().find(|m| m.1 == model).map(|m| m.2)
}

/// The folder of a dataset root's sparse model: `sparse/0`, `sparse` or
/// the root itself, whichever holds `cameras.bin` or `cameras.txt`.
pub fn sparse_dir(root: &Path) -> Option<PathBuf> {
    [
        root.join("sparse").join("0"),
        root.join("sparse"),
        root.to_path_buf(),
    ]
    .into_iter()
    .find(|d| d.join("cameras.bin").is_file() || d.join("cameras.txt").is_file())
}

/// Whether `dir` looks like a COLMAP dataset root: a sparse model and an
/// `images` folder.
pub fn looks_colmap(dir: &Path) -> bool {
    sparse_dir(dir).is_some() && dir.join("images").is_dir()
}

/// Reads the sparse model in `dir`: binary files where they exist, text
/// otherwise; `points3D` may be missing.
pub fn read_sparse(dir: &Path) -> Result<SparseModel, DataError> {
    let pick = |stem: &str| -> Option<(PathBuf, bool)> {
        let bin = dir.join(format!("{stem}.bin"));
        let txt = dir.join(format!("{stem}.txt"));
        if bin.is_file() {
            Some((bin, true))
        } else if txt.is_file() {
            Some((txt, false))
        } else {
            None
        }
    };
    let need = |stem: &str| {
        pick(stem).ok_or_else(|| {
            DataError::missing(
                dir.join(format!("{stem}.bin")),
                &format!("{stem}.bin or {stem}.txt"),
            )
        })
    };
    let (cam_path, cam_bin) = need("cameras")?;
    let cameras = if cam_bin {
        cameras_bin(&cam_path)?
    } else {
        cameras_txt(&cam_path)?
    };
    let (img_path, img_bin) = need("images")?;
    let images = if img_bin {
        images_bin(&img_path)?
    } else {
        images_txt(&img_path)?
    };
    for im in &images {
        if !cameras.contains_key(&im.camera_id) {
            return Err(DataError::invalid(
                &img_path,
                format!(
                    "image {} ({}) names camera {}, which cameras does not hold",
                    im.id, im.name, im.camera_id
                ),
            ));
        }
    }
    let points = match pick("points3D") {
        None => Vec::new(),
        Some((p, true)) => points_bin(&p)?,
        Some((p, false)) => points_txt(&p)?,
    };
    Ok(SparseModel {
        cameras,
        images,
        points,
    })
}

/// The non-comment lines of a text file, with their line numbers.
fn text_lines(path: &Path) -> Result<Vec<(usize, String)>, DataError> {
    let bytes = read_file(path, "COLMAP text file")?;
    let text = String::from_utf8(bytes).map_err(|_| DataError::invalid(path, "not UTF-8 text"))?;
    Ok(text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim().to_string()))
        .filter(|(_, l)| !l.starts_with('#'))
        .collect())
}

fn parse<T: std::str::FromStr>(
    path: &Path,
    line: usize,
    what: &str,
    s: Option<&str>,
) -> Result<T, DataError> {
    let s = s.ok_or_else(|| DataError::invalid(path, format!("line {line}: {what} is missing")))?;
    s.parse().map_err(|_| {
        DataError::invalid(
            path,
            format!("line {line}: {what} `{s}` is not a valid number"),
        )
    })
}

fn finite(path: &Path, at: &str, v: &[f64]) -> Result<(), DataError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(DataError::invalid(
            path,
            format!("{at}: a value is not finite"),
        ))
    }
}

fn camera_checked(
    path: &Path,
    at: &str,
    model: &str,
    width: u64,
    height: u64,
    params: Vec<f64>,
) -> Result<SparseCamera, DataError> {
    let n = param_count(model)
        .ok_or_else(|| DataError::invalid(path, format!("{at}: unknown camera model `{model}`")))?;
    if params.len() != n {
        return Err(DataError::invalid(
            path,
            format!("{at}: {model} has {n} parameters, found {}", params.len()),
        ));
    }
    finite(path, at, &params)?;
    let size = |v: u64, what: &str| {
        u32::try_from(v).ok().filter(|v| *v > 0).ok_or_else(|| {
            DataError::invalid(
                path,
                format!("{at}: {what} {v} is not a positive image size"),
            )
        })
    };
    Ok(SparseCamera {
        model: model.to_string(),
        width: size(width, "width")?,
        height: size(height, "height")?,
        params,
    })
}

fn cameras_txt(path: &Path) -> Result<BTreeMap<u32, SparseCamera>, DataError> {
    let mut out = BTreeMap::new();
    for (line, l) in text_lines(path)? {
        if l.is_empty() {
            continue;
        }
        let mut it = l.split_whitespace();
        let id: u32 = parse(path, line, "CAMERA_ID", it.next())?;
        let model = it
            .next()
            .ok_or_else(|| DataError::invalid(path, format!("line {line}: MODEL is missing")))?
            .to_string();
        let w: u64 = parse(path, line, "WIDTH", it.next())?;
        let h: u64 = parse(path, line, "HEIGHT", it.next())?;
        let params = it
            .map(|s| parse(path, line, "a parameter", Some(s)))
            .collect::<Result<Vec<f64>, _>>()?;
        let cam = camera_checked(path, &format!("line {line}"), &model, w, h, params)?;
        if out.insert(id, cam).is_some() {
            return Err(DataError::invalid(
                path,
                format!("line {line}: camera {id} appears twice"),
            ));
        }
    }
    Ok(out)
}

fn quaternion(path: &Path, at: &str, q: [f64; 4]) -> Result<[f64; 4], DataError> {
    finite(path, at, &q)?;
    let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    if (n - 1.0).abs() > 1e-3 {
        return Err(DataError::invalid(
            path,
            format!("{at}: the rotation quaternion has norm {n:.6}, not 1: not a rigid pose"),
        ));
    }
    Ok(q.map(|x| x / n))
}

fn images_txt(path: &Path) -> Result<Vec<SparseImage>, DataError> {
    let lines = text_lines(path)?;
    let mut out = Vec::new();
    // Two lines per image: the pose, then its 2D points (possibly empty).
    let mut it = lines.into_iter().peekable();
    while let Some((line, l)) = it.next() {
        if l.is_empty() {
            continue;
        }
        let mut f = l.split_whitespace();
        let id: u32 = parse(path, line, "IMAGE_ID", f.next())?;
        let mut q = [0.0; 4];
        for (i, v) in q.iter_mut().enumerate() {
            *v = parse(path, line, ["QW", "QX", "QY", "QZ"][i], f.next())?;
        }
        let mut t = [0.0; 3];
        for (i, v) in t.iter_mut().enumerate() {
            *v = parse(path, line, ["TX", "TY", "TZ"][i], f.next())?;
        }
        let at = format!("line {line}");
        finite(path, &at, &t)?;
        let camera_id: u32 = parse(path, line, "CAMERA_ID", f.next())?;
        let name: Vec<&str> = f.collect();
        if name.is_empty() {
            return Err(DataError::invalid(
                path,
                format!("line {line}: NAME is missing"),
            ));
        }
        out.push(SparseImage {
            id,
            qvec: quaternion(path, &at, q)?,
            tvec: t,
            camera_id,
            name: name.join(" "),
        });
        // The points line follows every image line, even when empty.
        it.next();
    }
    Ok(out)
}

fn points_txt(path: &Path) -> Result<Vec<SparsePoint>, DataError> {
    let mut out = Vec::new();
    for (line, l) in text_lines(path)? {
        if l.is_empty() {
            continue;
        }
        let mut f = l.split_whitespace();
        let _id: u64 = parse(path, line, "POINT3D_ID", f.next())?;
        let mut xyz = [0.0; 3];
        for (i, v) in xyz.iter_mut().enumerate() {
            *v = parse(path, line, ["X", "Y", "Z"][i], f.next())?;
        }
        finite(path, &format!("line {line}"), &xyz)?;
        let mut rgb = [0u8; 3];
        for (i, v) in rgb.iter_mut().enumerate() {
            *v = parse(path, line, ["R", "G", "B"][i], f.next())?;
        }
        out.push(SparsePoint { xyz, rgb });
    }
    Ok(out)
}

/// A little-endian reader over a binary model file that names the file and
/// the offset in its errors.
struct Bin<'a> {
    path: &'a Path,
    bytes: Vec<u8>,
    at: usize,
}

impl<'a> Bin<'a> {
    fn open(path: &'a Path) -> Result<Self, DataError> {
        Ok(Self {
            path,
            bytes: read_file(path, "COLMAP binary file")?,
            at: 0,
        })
    }

    fn take<const N: usize>(&mut self, what: &str) -> Result<[u8; N], DataError> {
        let end = self.at.checked_add(N).filter(|e| *e <= self.bytes.len());
        let Some(end) = end else {
            return Err(DataError::invalid(
                self.path,
                format!(
                    "truncated: {what} at byte {} runs past the end ({} bytes)",
                    self.at,
                    self.bytes.len()
                ),
            ));
        };
        let mut out = [0u8; N];
        out.copy_from_slice(&self.bytes[self.at..end]);
        self.at = end;
        Ok(out)
    }

    fn u64(&mut self, what: &str) -> Result<u64, DataError> {
        self.take::<8>(what).map(u64::from_le_bytes)
    }
    fn i32(&mut self, what: &str) -> Result<i32, DataError> {
        self.take::<4>(what).map(i32::from_le_bytes)
    }
    fn u32(&mut self, what: &str) -> Result<u32, DataError> {
        self.take::<4>(what).map(u32::from_le_bytes)
    }
    fn f64(&mut self, what: &str) -> Result<f64, DataError> {
        self.take::<8>(what).map(f64::from_le_bytes)
    }
    fn u8(&mut self, what: &str) -> Result<u8, DataError> {
        self.take::<1>(what).map(|b| b[0])
    }

    /// A count of records of at least `min_size` bytes each, checked
    /// against what is left so that a damaged count cannot ask for memory
    /// the file could never fill.
    fn count(&mut self, what: &str, min_size: usize) -> Result<usize, DataError> {
        let n = self.u64(what)?;
        let left = (self.bytes.len() - self.at) as u64;
        if n.saturating_mul(min_size as u64) > left {
            return Err(DataError::invalid(
                self.path,
                format!(
                    "{what} {n} at byte {} needs more than the {left} bytes left",
                    self.at - 8
                ),
            ));
        }
        Ok(n as usize)
    }

    fn skip(&mut self, n: usize, what: &str) -> Result<(), DataError> {
        let end = self.at.checked_add(n).filter(|e| *e <= self.bytes.len());
        let Some(end) = end else {
            return Err(DataError::invalid(
                self.path,
                format!("truncated: {what} at byte {}", self.at),
            ));
        };
        self.at = end;
        Ok(())
    }

    fn name(&mut self) -> Result<String, DataError> {
        let start = self.at;
        let Some(len) = self.bytes[start..].iter().position(|b| *b == 0) else {
            return Err(DataError::invalid(
                self.path,
                format!("truncated: an image name at byte {start} has no end"),
            ));
        };
        self.at = start + len + 1;
        String::from_utf8(self.bytes[start..start + len].to_vec()).map_err(|_| {
            DataError::invalid(
                self.path,
                format!("the image name at byte {start} is not UTF-8"),
            )
        })
    }

    fn done(&self) -> Result<(), DataError> {
        if self.at == self.bytes.len() {
            Ok(())
        } else {
            Err(DataError::invalid(
                self.path,
                format!("{} bytes after the last record", self.bytes.len() - self.at),
            ))
        }
    }
}

fn cameras_bin(path: &Path) -> Result<BTreeMap<u32, SparseCamera>, DataError> {
    let mut b = Bin::open(path)?;
    let n = b.count("number of cameras", 24)?;
    let mut out = BTreeMap::new();
    for i in 0..n {
        let at = format!("camera record {i}");
        let id = b.u32("camera id")?;
        let model_id = b.i32("model id")?;
        let Some(&(_, model, count)) = MODELS.iter().find(|m| m.0 == model_id) else {
            return Err(DataError::invalid(
                path,
                format!("{at}: unknown camera model id {model_id}"),
            ));
        };
        let w = b.u64("width")?;
        let h = b.u64("height")?;
        let params = (0..count)
            .map(|_| b.f64("a parameter"))
            .collect::<Result<Vec<_>, _>>()?;
        let cam = camera_checked(path, &at, model, w, h, params)?;
        if out.insert(id, cam).is_some() {
            return Err(DataError::invalid(
                path,
                format!("{at}: camera {id} appears twice"),
            ));
        }
    }
    b.done()?;
    Ok(out)
}

fn images_bin(path: &Path) -> Result<Vec<SparseImage>, DataError> {
    let mut b = Bin::open(path)?;
    let n = b.count("number of images", 64)?;
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let id = b.u32("image id")?;
        let at = format!("image record {i} (id {id})");
        let mut q = [0.0; 4];
        for v in &mut q {
            *v = b.f64("a quaternion component")?;
        }
        let mut t = [0.0; 3];
        for v in &mut t {
            *v = b.f64("a translation component")?;
        }
        finite(path, &at, &t)?;
        let camera_id = b.u32("camera id")?;
        let name = b.name()?;
        let points = b.count("number of 2D points", 24)?;
        b.skip(points * 24, "2D points")?;
        out.push(SparseImage {
            id,
            qvec: quaternion(path, &at, q)?,
            tvec: t,
            camera_id,
            name,
        });
    }
    b.done()?;
    Ok(out)
}

fn points_bin(path: &Path) -> Result<Vec<SparsePoint>, DataError> {
    let mut b = Bin::open(path)?;
    let n = b.count("number of points", 43)?;
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let _id = b.u64("point id")?;
        let mut xyz = [0.0; 3];
        for v in &mut xyz {
            *v = b.f64("a coordinate")?;
        }
        finite(path, &format!("point record {i}"), &xyz)?;
        let rgb = [b.u8("red")?, b.u8("green")?, b.u8("blue")?];
        let _error = b.f64("reprojection error")?;
        let track = b.count("track length", 8)?;
        b.skip(track * 8, "track")?;
        out.push(SparsePoint { xyz, rgb });
    }
    b.done()?;
    Ok(out)
}

/// The pinhole part of a camera and its distortion, or why it is refused.
fn pinhole(path: &Path, id: u32, c: &SparseCamera) -> Result<(Intrinsics, Distortion), DataError> {
    let p = &c.params;
    let (fx, fy, cx, cy, d) = match c.model.as_str() {
        "SIMPLE_PINHOLE" => (p[0], p[0], p[1], p[2], Distortion::None),
        "PINHOLE" => (p[0], p[1], p[2], p[3], Distortion::None),
        "SIMPLE_RADIAL" => (p[0], p[0], p[1], p[2], Distortion::Radial([p[3], 0.0])),
        "RADIAL" => (p[0], p[0], p[1], p[2], Distortion::Radial([p[3], p[4]])),
        "OPENCV" => (
            p[0],
            p[1],
            p[2],
            p[3],
            Distortion::OpenCv([p[4], p[5], p[6], p[7]]),
        ),
        other => {
            return Err(DataError::invalid(
                path,
                format!(
                    "camera {id}: the {other} model is not supported (PINHOLE, SIMPLE_PINHOLE, \
                     SIMPLE_RADIAL, RADIAL and OPENCV are); `colmap image_undistorter` writes \
                     PINHOLE images from it"
                ),
            ));
        }
    };
    let k = Intrinsics {
        fx,
        fy,
        cx,
        cy,
        width: c.width,
        height: c.height,
    };
    k.validate()
        .map_err(|e| DataError::invalid(path, format!("camera {id}: {e}")))?;
    Ok((k, d))
}

/// Lens distortion of the models read, in normalised image coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Distortion {
    None,
    /// `k1, k2`: `x (1 + k1 r² + k2 r⁴)`.
    Radial([f64; 2]),
    /// `k1, k2, p1, p2`: radial and tangential, as OpenCV.
    OpenCv([f64; 4]),
}

impl Distortion {
    fn apply(&self, x: f64, y: f64) -> (f64, f64) {
        match *self {
            Distortion::None => (x, y),
            Distortion::Radial([k1, k2]) => {
                let r2 = x * x + y * y;
                let s = 1.0 + k1 * r2 + k2 * r2 * r2;
                (x * s, y * s)
            }
            Distortion::OpenCv([k1, k2, p1, p2]) => {
                let (xx, yy, xy) = (x * x, y * y, x * y);
                let r2 = xx + yy;
                let s = 1.0 + k1 * r2 + k2 * r2 * r2;
                (
                    x * s + 2.0 * p1 * xy + p2 * (r2 + 2.0 * xx),
                    y * s + p1 * (r2 + 2.0 * yy) + 2.0 * p2 * xy,
                )
            }
        }
    }

    fn is_none(&self) -> bool {
        match *self {
            Distortion::None => true,
            Distortion::Radial(k) => k.iter().all(|v| *v == 0.0),
            Distortion::OpenCv(k) => k.iter().all(|v| *v == 0.0),
        }
    }
}

/// For each pixel of the undistorted (pinhole) image, where to sample the
/// distorted one, in pixels.
fn undistort_map(k: &Intrinsics, d: Distortion) -> Vec<(f32, f32)> {
    let (w, h) = (k.width as usize, k.height as usize);
    let mut out = Vec::with_capacity(w * h);
    for j in 0..h {
        for i in 0..w {
            // Pixel centres at +0.5, as COLMAP and the renderer put them.
            let x = (i as f64 + 0.5 - k.cx) / k.fx;
            let y = (j as f64 + 0.5 - k.cy) / k.fy;
            let (xd, yd) = d.apply(x, y);
            out.push((
                (xd * k.fx + k.cx - 0.5) as f32,
                (yd * k.fy + k.cy - 0.5) as f32,
            ));
        }
    }
    out
}

/// Bilinear samples of `src` (`channels` bytes per pixel) at `map`; what
/// falls outside the source image comes out as zeros (transparent, or
/// background in a mask).
fn remap(src: &[u8], w: usize, h: usize, channels: usize, map: &[(f32, f32)]) -> Vec<u8> {
    let mut out = vec![0u8; map.len() * channels];
    for (o, &(x, y)) in out.chunks_exact_mut(channels).zip(map) {
        if !(x > -1.0 && y > -1.0 && x < w as f32 && y < h as f32) {
            continue;
        }
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let at = |xi: f32, yi: f32, c: usize| -> f32 {
            if xi < 0.0 || yi < 0.0 || xi >= w as f32 || yi >= h as f32 {
                0.0
            } else {
                src[(yi as usize * w + xi as usize) * channels + c] as f32
            }
        };
        for (c, v) in o.iter_mut().enumerate() {
            let top = at(x0, y0, c) * (1.0 - fx) + at(x0 + 1.0, y0, c) * fx;
            let bottom = at(x0, y0 + 1.0, c) * (1.0 - fx) + at(x0 + 1.0, y0 + 1.0, c) * fx;
            *v = (top * (1.0 - fy) + bottom * fy).round().clamp(0.0, 255.0) as u8;
        }
    }
    out
}

/// `configurations.json`: which images make up each configuration.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct ConfigurationsFile {
    configurations: Vec<ConfigurationEntry>,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct ConfigurationEntry {
    name: String,
    images: Vec<String>,
}

/// The configuration of every image name, and the configurations' order.
fn assignment(
    root: &Path,
    model: &SparseModel,
) -> Result<(Vec<String>, BTreeMap<String, usize>), DataError> {
    let file = root.join(CONFIGURATIONS_FILE);
    let mut of = BTreeMap::new();
    if file.is_file() {
        let f: ConfigurationsFile = read_json(&file, "configurations file")?;
        if f.configurations.is_empty() {
            return Err(DataError::invalid(&file, "no configurations"));
        }
        let mut names = Vec::new();
        for (k, c) in f.configurations.iter().enumerate() {
            if names.contains(&c.name) {
                return Err(DataError::invalid(
                    &file,
                    format!("configuration `{}` appears twice", c.name),
                ));
            }
            names.push(c.name.clone());
            for im in &c.images {
                if of.insert(im.clone(), k).is_some() {
                    return Err(DataError::invalid(
                        &file,
                        format!("image `{im}` is in two configurations"),
                    ));
                }
            }
        }
        let registered: std::collections::BTreeSet<&str> =
            model.images.iter().map(|im| im.name.as_str()).collect();
        for im in of.keys() {
            if !registered.contains(im.as_str()) && !root.join("images").join(im).is_file() {
                return Err(DataError::invalid(
                    &file,
                    format!(
                        "image `{im}` is neither in the COLMAP model nor under images/ (a misspelt name?)"
                    ),
                ));
            }
        }
        return Ok((names, of));
    }
    let mut names: Vec<String> = Vec::new();
    for im in &model.images {
        let Some((config, _)) = im.name.split_once('/') else {
            return Err(DataError::invalid(
                root,
                format!(
                    "image `{}` is not in a configuration subfolder of images/ (images/<configuration>/<name>) \
                     and there is no {CONFIGURATIONS_FILE}",
                    im.name
                ),
            ));
        };
        if !names.iter().any(|n| n == config) {
            names.push(config.to_string());
        }
    }
    // A configuration whose photos COLMAP registered none of is refused
    // (below) rather than silently missing.
    if let Ok(entries) = std::fs::read_dir(root.join("images")) {
        for e in entries.flatten() {
            let Some(config) = e.file_name().to_str().map(str::to_string) else {
                continue;
            };
            if !names.contains(&config) && has_photos(&e.path()) {
                names.push(config);
            }
        }
    }
    names.sort_by(|a, b| images::natural_cmp(a, b));
    for im in &model.images {
        if let Some((config, _)) = im.name.split_once('/') {
            let k = names
                .iter()
                .position(|n| n == config)
                .expect("collected above");
            of.insert(im.name.clone(), k);
        }
    }
    Ok((names, of))
}

/// The similarity into the frame fits assume: centred where the cameras'
/// optical axes pass closest (the object they look at), the cameras' mean
/// up direction turned to +z, and scaled so the cameras are at a mean
/// distance of 1 from the centre (the paper rig's radius).
pub fn normalisation(cameras: &[Rigid]) -> Result<CaptureFrame, String> {
    if cameras.len() < 2 {
        return Err(format!(
            "{} registered camera(s): at least two are needed",
            cameras.len()
        ));
    }
    // Least-squares point nearest every optical axis: sum (I - d d^T) (p - c) = 0.
    let mut a = DMat3::ZERO;
    let mut rhs = DVec3::ZERO;
    let mut up = DVec3::ZERO;
    let centres: Vec<DVec3> = cameras
        .iter()
        .map(|w2c| {
            let r_t = w2c.rotation.transpose();
            let c = -(r_t * w2c.translation);
            let d = r_t * DVec3::Z;
            let m = DMat3::IDENTITY - DMat3::from_cols(d * d.x, d * d.y, d * d.z);
            a += m;
            rhs += m * c;
            // OpenCV cameras: image up is -y.
            up += r_t * -DVec3::Y;
            c
        })
        .collect();
    if a.determinant().abs() < 1e-9 {
        return Err(
            "the cameras' optical axes are all parallel: nothing they look at in common".into(),
        );
    }
    let centre = a.inverse() * rhs;
    let mean_distance =
        centres.iter().map(|c| c.distance(centre)).sum::<f64>() / centres.len() as f64;
    if !(mean_distance.is_finite() && mean_distance > 1e-12) || up.length() < 1e-9 {
        return Err("the cameras do not surround a common centre".into());
    }
    let rotation = DMat3::from_quat(DQuat::from_rotation_arc(up.normalize(), DVec3::Z));
    Ok(CaptureFrame {
        scale: 1.0 / mean_distance,
        rotation,
        centre,
    })
}

/// How one capture frame differs from another, measured in the scene
/// frame of the second.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameDifference {
    /// Distance between the two scene origins (scene units, where the
    /// cameras are about 1 away).
    pub centre: f64,
    /// Relative difference of the scales.
    pub scale: f64,
    /// Angle between the two rotations (degrees).
    pub rotation_deg: f64,
}

impl FrameDifference {
    /// Whether the two frames agree as closely as two bundle adjustments of
    /// one reconstruction do.
    pub fn is_small(&self) -> bool {
        self.centre <= SAME_FRAME_CENTRE
            && self.scale <= SAME_FRAME_SCALE
            && self.rotation_deg <= SAME_FRAME_ROTATION_DEG
    }
}

/// Largest origin offset (scene units) of frames taken as the same.
pub const SAME_FRAME_CENTRE: f64 = 0.02;
/// Largest relative scale difference of frames taken as the same.
pub const SAME_FRAME_SCALE: f64 = 0.02;
/// Largest rotation (degrees) between frames taken as the same.
pub const SAME_FRAME_ROTATION_DEG: f64 = 2.0;

/// `ds`, a capture, with its cameras moved from the frame its reader chose
/// into `frame`: the frame of a fit whose photos were registered in the
/// same COLMAP reconstruction as these.
pub fn reframed(ds: &Dataset, frame: CaptureFrame) -> Result<Dataset, String> {
    let own = ds
        .capture
        .ok_or("the images are not a COLMAP capture, so they have no capture frame")?;
    let mut out = ds.clone();
    for c in out.configurations.iter_mut().chain(out.eval.iter_mut()) {
        for f in &mut c.frames {
            f.camera.world_to_camera = frame.pose_into(&own.pose_from(&f.camera.world_to_camera));
        }
    }
    out.capture = Some(frame);
    Ok(out)
}

/// How the normalisation of the cameras of `ds`'s configurations named in
/// `names` differs from `frame`; `None` where none of them is in `ds`. A
/// fit's photos registered again with new ones give back the fit's frame
/// within [`FrameDifference::is_small`]; another reconstruction does not.
pub fn frame_difference(
    ds: &Dataset,
    frame: &CaptureFrame,
    names: &[String],
) -> Result<Option<FrameDifference>, String> {
    let own = ds
        .capture
        .ok_or("the images are not a COLMAP capture, so they have no capture frame")?;
    let poses: Vec<Rigid> = ds
        .configurations
        .iter()
        .filter(|c| names.contains(&c.name))
        .flat_map(|c| &c.frames)
        .map(|f| own.pose_from(&f.camera.world_to_camera))
        .collect();
    if poses.is_empty() {
        return Ok(None);
    }
    let other = normalisation(&poses)?;
    let turn = other.rotation * frame.rotation.transpose();
    let cos = ((turn.x_axis.x + turn.y_axis.y + turn.z_axis.z - 1.0) / 2.0).clamp(-1.0, 1.0);
    Ok(Some(FrameDifference {
        centre: frame.point_into(other.centre).length(),
        scale: (other.scale / frame.scale - 1.0).abs(),
        rotation_deg: cos.acos().to_degrees(),
    }))
}

/// Reads a COLMAP dataset root (see the module documentation).
pub fn read_colmap(root: &Path) -> Result<Dataset, DataError> {
    let dir = sparse_dir(root).ok_or_else(|| {
        DataError::missing(
            root.join("sparse/0/cameras.bin"),
            "a COLMAP sparse model (cameras.bin or cameras.txt in sparse/0, sparse or the root)",
        )
    })?;
    let model = read_sparse(&dir)?;
    if model.images.is_empty() {
        return Err(DataError::invalid(
            &dir,
            "the model has no registered images",
        ));
    }
    let (names, of) = assignment(root, &model)?;
    let w2c: Vec<Rigid> = model
        .images
        .iter()
        .map(|im| {
            let [w, x, y, z] = im.qvec;
            Rigid::new(
                DMat3::from_quat(DQuat::from_xyzw(x, y, z, w)),
                DVec3::from_array(im.tvec),
            )
        })
        .collect();
    let frame = normalisation(&w2c).map_err(|e| DataError::invalid(&dir, e))?;
    let mut configurations: Vec<Configuration> = names
        .iter()
        .map(|n| Configuration {
            name: n.clone(),
            values: None,
            frames: Vec::new(),
        })
        .collect();
    let image_dir = root.join("images");
    let mask_dir = root.join("masks");
    let left_out = left_out(&image_dir, &names, &model, &of);
    for (im, pose) in model.images.iter().zip(&w2c) {
        let Some(&k) = of.get(&im.name) else {
            continue;
        };
        let cam = &model.cameras[&im.camera_id];
        let (intrinsics, distortion) = pinhole(&dir, im.camera_id, cam)?;
        let path = image_dir.join(&im.name);
        let image = images::load_rgba(&path)?;
        if image.dimensions() != (cam.width, cam.height) {
            return Err(DataError::invalid(
                &path,
                format!(
                    "image is {}x{} but its camera {} is {}x{}",
                    image.width(),
                    image.height(),
                    im.camera_id,
                    cam.width,
                    cam.height
                ),
            ));
        }
        let mask = mask_for(&mask_dir, &im.name)?
            .map(|p| {
                let m = images::load_mask(&p)?;
                if m.dimensions() != image.dimensions() {
                    return Err(DataError::invalid(
                        &p,
                        format!(
                            "mask is {}x{} but its image is {}x{}",
                            m.width(),
                            m.height(),
                            image.width(),
                            image.height()
                        ),
                    ));
                }
                Ok(m)
            })
            .transpose()?;
        let (image, mask) = if distortion.is_none() {
            (image, mask)
        } else {
            let map = undistort_map(&intrinsics, distortion);
            let (w, h) = (cam.width, cam.height);
            let rgba = remap(image.as_raw(), w as usize, h as usize, 4, &map);
            let image = RgbaImage::from_raw(w, h, rgba).expect("sized above");
            let mask = mask.map(|m| {
                GrayImage::from_raw(w, h, remap(m.as_raw(), w as usize, h as usize, 1, &map))
                    .expect("sized above")
            });
            (image, mask)
        };
        configurations[k].frames.push(Frame {
            name: stem(&im.name),
            camera: Camera::new(intrinsics, frame.pose_into(pose)),
            image,
            mask,
            depth: None,
            segmentation: None,
        });
    }
    for c in &mut configurations {
        c.frames
            .sort_by(|a, b| images::natural_cmp(&a.name, &b.name));
    }
    if let Some(c) = configurations.iter().find(|c| c.frames.is_empty()) {
        return Err(DataError::invalid(
            root,
            format!("configuration `{}` has no registered image", c.name),
        ));
    }
    let ds = Dataset {
        source: root.to_path_buf(),
        format: Format::Colmap,
        configurations,
        eval: Vec::new(),
        ground_truth: None,
        capture: Some(frame),
        left_out,
    };
    let origins = Origins {
        train: ds
            .configurations
            .iter()
            .map(|c| image_dir.join(&c.name))
            .collect(),
        eval: Vec::new(),
        ground_truth: dir.clone(),
    };
    validate_with(&ds, &origins)?;
    Ok(ds)
}

/// How many names a warning lists before it gives the rest as a count.
const LISTED_NAMES: usize = 5;

/// File extensions counted as photos when looking for images COLMAP did
/// not register.
const IMAGE_EXTENSIONS: [&str; 6] = ["png", "jpg", "jpeg", "tif", "tiff", "bmp"];

/// Whether `path` is a file with a photo's extension.
fn is_photo(path: &Path) -> bool {
    path.is_file()
        && path
            .extension()
            .and_then(|x| x.to_str())
            .is_some_and(|x| IMAGE_EXTENSIONS.contains(&x.to_ascii_lowercase().as_str()))
}

/// Whether folder `dir` holds a photo.
fn has_photos(dir: &Path) -> bool {
    std::fs::read_dir(dir).is_ok_and(|entries| entries.flatten().any(|e| is_photo(&e.path())))
}

/// `names` as `a, b, c, d, e and 4 more`.
fn listed(names: &[String]) -> String {
    let shown = names[..names.len().min(LISTED_NAMES)].join(", ");
    match names.len().saturating_sub(LISTED_NAMES) {
        0 => shown,
        more => format!("{shown} and {more} more"),
    }
}

/// Sentences on the images a COLMAP dataset leaves out: photos of a
/// configuration COLMAP did not register (named by `configurations.json`
/// or lying in a configuration's folder under `images/`), and registered
/// images no configuration names.
fn left_out(
    image_dir: &Path,
    names: &[String],
    model: &SparseModel,
    of: &BTreeMap<String, usize>,
) -> Vec<String> {
    let registered: std::collections::BTreeSet<&str> =
        model.images.iter().map(|im| im.name.as_str()).collect();
    let mut unregistered: Vec<Vec<String>> = vec![Vec::new(); names.len()];
    for (im, &k) in of {
        if !registered.contains(im.as_str()) {
            unregistered[k].push(im.clone());
        }
    }
    // In the folder layout the photos COLMAP dropped are only on disk.
    for (k, config) in names.iter().enumerate() {
        let Ok(entries) = std::fs::read_dir(image_dir.join(config)) else {
            continue;
        };
        for e in entries.flatten() {
            let Some(file) = e.file_name().to_str().map(str::to_string) else {
                continue;
            };
            let name = format!("{config}/{file}");
            if is_photo(&e.path()) && !registered.contains(name.as_str()) && !of.contains_key(&name)
            {
                unregistered[k].push(name);
            }
        }
    }
    let mut out = Vec::new();
    for (k, mut u) in unregistered.into_iter().enumerate() {
        if u.is_empty() {
            continue;
        }
        u.sort_by(|a, b| images::natural_cmp(a, b));
        out.push(format!(
            "configuration `{}`: {} photo(s) that COLMAP did not register are left out ({})",
            names[k],
            u.len(),
            listed(&u)
        ));
    }
    let mut unassigned: Vec<String> = model
        .images
        .iter()
        .filter(|im| !of.contains_key(&im.name))
        .map(|im| im.name.clone())
        .collect();
    if !unassigned.is_empty() {
        unassigned.sort_by(|a, b| images::natural_cmp(a, b));
        out.push(format!(
            "{} registered image(s) are in no configuration of {CONFIGURATIONS_FILE} and are left out ({})",
            unassigned.len(),
            listed(&unassigned)
        ));
    }
    out
}

fn stem(name: &str) -> String {
    crate::nerfstudio::stem(Path::new(name))
}

/// The mask of image `name`: `masks/<name>`, `masks/<name>.png` (COLMAP's
/// own convention) or `masks/<name without extension>.png`.
fn mask_for(mask_dir: &Path, name: &str) -> Result<Option<PathBuf>, DataError> {
    if !mask_dir.is_dir() {
        return Ok(None);
    }
    let plain = mask_dir.join(name);
    let tries = [
        plain.clone(),
        mask_dir.join(format!("{name}.png")),
        plain.with_extension("png"),
    ];
    match tries.iter().find(|p| p.is_file()) {
        Some(p) => Ok(Some(p.clone())),
        None => Err(DataError::missing(
            plain,
            &format!(
                "the mask of image {name} (masks/ exists, so every image needs one; also tried .png)"
            ),
        )),
    }
}

/// The sparse points in the normalised frame, with their colours in
/// `[0, 1]`: seeds for the Gaussians.
pub fn seed_points(model: &SparseModel, frame: &CaptureFrame) -> Vec<([f64; 3], [f32; 3])> {
    model
        .points
        .iter()
        .map(|p| {
            (
                frame.point_into(DVec3::from_array(p.xyz)).to_array(),
                p.rgb.map(|c| c as f32 / 255.0),
            )
        })
        .collect()
}

/// Share of the views a seed point projects into whose object mask must
/// cover it for [`points_on_object`] to keep it.
pub const ON_OBJECT_SHARE: f64 = 0.5;

/// The seed points (scene frame) that lie on the object: those covered by
/// the object's mask (alpha times mask, at least one half) in at least
/// [`ON_OBJECT_SHARE`] of the training views they project into. Structure
/// from motion finds most of its points on the textured surroundings, which
/// the masks take out of the fit; a dataset without masks keeps every
/// point.
pub fn points_on_object(
    points: &[([f64; 3], [f32; 3])],
    dataset: &Dataset,
) -> Vec<([f64; 3], [f32; 3])> {
    let frames: Vec<&Frame> = dataset
        .configurations
        .iter()
        .flat_map(|c| &c.frames)
        .collect();
    points
        .iter()
        .filter(|(p, _)| {
            let (mut seen, mut covered) = (0usize, 0usize);
            for f in &frames {
                let Some((x, y)) = f.camera.project_to_pixel(DVec3::from_array(*p)) else {
                    continue;
                };
                if x >= f.image.width() || y >= f.image.height() {
                    continue;
                }
                seen += 1;
                let alpha = f.image.get_pixel(x, y).0[3] as f64 / 255.0;
                let mask = f
                    .mask
                    .as_ref()
                    .filter(|m| m.dimensions() == f.image.dimensions())
                    .map_or(1.0, |m| m.get_pixel(x, y).0[0] as f64 / 255.0);
                if alpha * mask >= 0.5 {
                    covered += 1;
                }
            }
            seen > 0 && covered as f64 >= ON_OBJECT_SHARE * seen as f64
        })
        .copied()
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seed_points_are_kept_where_the_masks_cover_them() {
        let k = Intrinsics {
            fx: 40.0,
            fy: 40.0,
            cx: 20.0,
            cy: 20.0,
            width: 40,
            height: 40,
        };
        // Four cameras round the origin; each mask covers a disc of radius
        // 8 pixels about the image centre (the object, 0.2 units across).
        let frames: Vec<Frame> = [0.0f64, 1.0, 2.0, 3.0]
            .iter()
            .map(|i| {
                let a = i * std::f64::consts::FRAC_PI_2;
                let eye = DVec3::new(a.cos(), a.sin(), 0.3);
                let mask = GrayImage::from_fn(40, 40, |x, y| {
                    let (dx, dy) = (x as f64 + 0.5 - 20.0, y as f64 + 0.5 - 20.0);
                    image::Luma([if dx * dx + dy * dy < 64.0 { 255 } else { 0 }])
                });
                Frame {
                    name: format!("{i}"),
                    camera: Camera::look_at(k, eye, DVec3::ZERO, DVec3::Z),
                    image: RgbaImage::from_pixel(40, 40, image::Rgba([9, 9, 9, 255])),
                    mask: Some(mask),
                    depth: None,
                    segmentation: None,
                }
            })
            .collect();
        let ds = Dataset {
            source: "x".into(),
            format: Format::Memory,
            configurations: vec![Configuration {
                name: "0".into(),
                values: None,
                frames,
            }],
            eval: vec![],
            ground_truth: None,
            capture: None,
            left_out: Vec::new(),
        };
        let c = [0.5f32; 3];
        let on = ([0.02, -0.03, 0.01], c);
        // Behind the object seen from camera 0 (on its axis), beside it
        // from the other three.
        let behind = ([-0.35, 0.0, -0.105], c);
        let far = ([0.0, 5.0, 3.0], c);
        let kept = points_on_object(&[on, behind, far], &ds);
        assert_eq!(kept, vec![on]);
        // Without masks every point is kept that some view sees.
        let mut open = ds.clone();
        for f in &mut open.configurations[0].frames {
            f.mask = None;
        }
        assert_eq!(points_on_object(&[on, behind], &open).len(), 2);
    }

    #[test]
    fn distortion_moves_points_outward_with_positive_k1_and_none_stays() {
        let d = Distortion::Radial([0.1, 0.0]);
        let (x, y) = d.apply(0.5, 0.0);
        assert!((x - 0.5 * (1.0 + 0.1 * 0.25)).abs() < 1e-12 && y == 0.0);
        assert_eq!(Distortion::None.apply(0.3, -0.2), (0.3, -0.2));
        assert!(Distortion::OpenCv([0.0; 4]).is_none());
        // Tangential terms as OpenCV writes them.
        let (x, y) = Distortion::OpenCv([0.0, 0.0, 0.01, 0.02]).apply(0.2, 0.1);
        let r2 = 0.05;
        assert!((x - (0.2 + 2.0 * 0.01 * 0.02 + 0.02 * (r2 + 0.08))).abs() < 1e-12);
        assert!((y - (0.1 + 0.01 * (r2 + 0.02) + 2.0 * 0.02 * 0.02)).abs() < 1e-12);
    }

    #[test]
    fn remapping_with_no_distortion_gives_the_image_back() {
        let k = Intrinsics {
            fx: 10.0,
            fy: 10.0,
            cx: 2.0,
            cy: 1.5,
            width: 4,
            height: 3,
        };
        let src: Vec<u8> = (0..12).map(|v| v * 20).collect();
        let map = undistort_map(&k, Distortion::None);
        assert_eq!(remap(&src, 4, 3, 1, &map), src);
    }

    #[test]
    fn cameras_on_a_sphere_are_normalised_to_unit_distance_about_their_centre() {
        let k = Intrinsics {
            fx: 100.0,
            fy: 100.0,
            cx: 50.0,
            cy: 50.0,
            width: 100,
            height: 100,
        };
        let centre = DVec3::new(3.0, -2.0, 5.0);
        // A capture with y down as its up direction, 4 units away.
        let poses: Vec<Rigid> = (0..8)
            .map(|i| {
                let a = i as f64 / 8.0 * std::f64::consts::TAU;
                let eye = centre + 4.0 * DVec3::new(a.cos(), -0.5, a.sin()).normalize();
                Camera::look_at(k, eye, centre, -DVec3::Y).world_to_camera
            })
            .collect();
        let f = normalisation(&poses).unwrap();
        assert!(f.point_into(centre).length() < 1e-9);
        assert!((f.scale - 0.25).abs() < 1e-9);
        // The capture's up (-y) becomes +z.
        assert!((f.rotation * -DVec3::Y - DVec3::Z).length() < 1e-9);
        let back = f.point_from(f.point_into(DVec3::new(1.0, 2.0, 3.0)));
        assert!((back - DVec3::new(1.0, 2.0, 3.0)).length() < 1e-9);
        assert!(normalisation(&poses[..1]).is_err());
    }
}
