//! Datasets of articulated objects: the one in-memory type ([`Dataset`]),
//! readers for our layout, the official ScrewSplat layout, PARIS, COLMAP
//! sparse models and single nerfstudio / Blender configurations, an atomic
//! writer of our layout, and
//! validation, and variants of a dataset (fewer configurations, fewer
//! views). Each format converts into [`Dataset`] at the edge, so nothing
//! downstream knows where the data came from.

#![warn(missing_docs)]

pub mod colmap;
pub mod dataset;
mod downscale;
pub mod error;
mod images;
pub mod nerfstudio;
pub mod npy;
pub mod official;
pub mod paris;
pub mod ply;
pub mod screwsplat;
mod validate;
pub mod variant;

pub use colmap::read_colmap;
pub use dataset::*;
pub use downscale::MAX_DOWNSCALE;
pub use error::DataError;
pub use nerfstudio::{read_transforms, write_transforms};
pub use official::{read_official, read_official_single};
pub use paris::read_paris;
pub use screwsplat::{WriteMeta, read_screwsplat, read_screwsplat_with_meta, write_dataset};
pub use validate::validate;
pub use variant::Variant;

use screwsplat_math::JointKind;
use std::fmt::Write as _;
use std::path::Path;
use validate::{Origins, validate_with};

/// What [`read_dataset`] looks for, for its error message.
const LOOKED_FOR: &str = "looked for articulation.json (screwsplat layout), start/ and end/ \
     (PARIS), gt.json, train/<n>/intrinsic.npy or <n>/intrinsic.npy (official ScrewSplat \
     layout), transforms.json or transforms_train.json (one nerfstudio/Blender configuration), \
     intrinsic.npy (one official configuration) and a COLMAP sparse model (sparse/0/cameras.bin \
     or .txt) beside images/";

/// Reads a dataset, detecting its format.
///
/// A folder is read as: our layout when it holds `articulation.json`; PARIS
/// when it holds `start/` and `end/`; the official layout when it holds
/// `gt.json`, `train/<n>/intrinsic.npy` or `<n>/intrinsic.npy`; one
/// configuration when it holds `transforms.json` (or
/// `transforms_train.json`) or `intrinsic.npy`; a COLMAP dataset when it
/// holds a sparse model and `images/` ([`colmap`]). A file path may name
/// `articulation.json`, `gt.json`, `trans.json`, `intrinsic.npy` or any
/// nerfstudio `.json` directly. Temporary folders of unfinished writes are
/// refused.
pub fn read_dataset(path: &Path) -> Result<Dataset, DataError> {
    let meta = std::fs::metadata(path).map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            DataError::missing(path, "no such dataset file or folder")
        } else {
            DataError::io(path, e)
        }
    })?;
    if screwsplat::is_partial_write(path) {
        return Err(DataError::invalid(
            path,
            "this is the temporary folder of an unfinished or interrupted dataset write, not a dataset",
        ));
    }
    if meta.is_file() {
        let parent = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        return match name.as_str() {
            screwsplat::ARTICULATION_FILE => read_screwsplat(parent),
            official::GT_FILE => read_official(parent),
            "trans.json" => read_paris(parent),
            "intrinsic.npy" => read_official_single(parent),
            n if n.ends_with(".json") => read_single_transforms(path),
            _ => Err(DataError::invalid(
                path,
                "not a dataset file (expected a folder, articulation.json, gt.json, trans.json, \
                 intrinsic.npy or a nerfstudio transforms .json)",
            )),
        };
    }
    if path.join(screwsplat::ARTICULATION_FILE).is_file() {
        return read_screwsplat(path);
    }
    if paris::looks_paris(path) {
        return read_paris(path);
    }
    if path.join(official::GT_FILE).is_file() || official::looks_official(path) {
        return read_official(path);
    }
    for name in ["transforms.json", "transforms_train.json"] {
        let p = path.join(name);
        if p.is_file() {
            return read_single_transforms(&p);
        }
    }
    if path.join("intrinsic.npy").is_file() {
        return read_official_single(path);
    }
    if colmap::looks_colmap(path) {
        return read_colmap(path);
    }
    Err(DataError::invalid(
        path,
        format!("no dataset found: {LOOKED_FOR}"),
    ))
}

/// One nerfstudio configuration as a dataset without ground truth.
fn read_single_transforms(json: &Path) -> Result<Dataset, DataError> {
    let config = read_transforms(json)?;
    let ds = Dataset {
        source: json.parent().unwrap_or(Path::new(".")).to_path_buf(),
        format: Format::Nerfstudio,
        configurations: vec![config],
        eval: Vec::new(),
        ground_truth: None,
        capture: None,
        left_out: Vec::new(),
    };
    validate_with(
        &ds,
        &Origins {
            train: vec![json.to_path_buf()],
            eval: Vec::new(),
            ground_truth: json.to_path_buf(),
        },
    )?;
    Ok(ds)
}

/// A human-readable multi-line description: format, source, each
/// configuration (views, image size, intrinsics, masks, depth,
/// segmentation, joint values), eval configurations, ground-truth joints and
/// surface samples. Revolute values are shown in degrees, prismatic ones in
/// metres.
pub fn summary(ds: &Dataset) -> String {
    let mut s = String::new();
    let joints = ds
        .ground_truth
        .as_ref()
        .map(|g| g.joints.as_slice())
        .unwrap_or(&[]);
    let value = |j: usize, v: f64| match joints.get(j).map(|j| j.kind) {
        Some(JointKind::Revolute) => format!("{:.2}°", v.to_degrees()),
        Some(JointKind::Prismatic) => format!("{v:.4} m"),
        None => format!("{v:.4}"),
    };
    let values = |vs: &[f64]| {
        let parts: Vec<String> = vs.iter().enumerate().map(|(j, &v)| value(j, v)).collect();
        format!("[{}]", parts.join(", "))
    };
    let format_name = serde_json::to_value(ds.format)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default();
    let _ = writeln!(s, "format: {format_name}");
    let _ = writeln!(s, "source: {}", ds.source.display());
    if let Some(c) = &ds.capture {
        let o = c.centre;
        let _ = writeln!(
            s,
            "normalised from the capture: centre ({:.4}, {:.4}, {:.4}) to the origin, \
             {:.4} scene units per capture unit, the cameras' up to +z",
            o.x, o.y, o.z, c.scale
        );
    }
    let describe = |s: &mut String, c: &Configuration, note: &str| {
        let n = c.frames.len();
        let _ = write!(s, "  {}: {n} views", c.name);
        if let Some(f) = c.frames.first() {
            let k = f.camera.intrinsics;
            let same_k = c.frames.iter().all(|g| g.camera.intrinsics == k);
            if same_k {
                let _ = write!(
                    s,
                    ", {}x{}, fx {:.3} fy {:.3} cx {:.3} cy {:.3}",
                    k.width, k.height, k.fx, k.fy, k.cx, k.cy
                );
            } else {
                let _ = write!(s, ", intrinsics vary per view");
            }
        }
        let count = |p: &dyn Fn(&Frame) -> bool| c.frames.iter().filter(|f| p(f)).count();
        let alpha = count(&|f| f.image.pixels().any(|p| p[3] < 255));
        let _ = write!(
            s,
            ", alpha masks {alpha}/{n}, masks {}/{n}, depth {}/{n}, segmentation {}/{n}",
            count(&|f| f.mask.is_some()),
            count(&|f| f.depth.is_some()),
            count(&|f| f.segmentation.is_some()),
        );
        if let Some(v) = &c.values {
            let _ = write!(s, ", values {}", values(v));
        }
        let _ = writeln!(s, "{note}");
    };
    let _ = writeln!(
        s,
        "training configurations: {} ({} views)",
        ds.configurations.len(),
        ds.frame_count()
    );
    for c in &ds.configurations {
        describe(&mut s, c, "");
    }
    let _ = writeln!(
        s,
        "eval configurations: {} ({} unseen)",
        ds.eval.len(),
        ds.unseen_eval().len()
    );
    for c in &ds.eval {
        let note = if ds.is_training_state(c) {
            " (same state as a training configuration)"
        } else {
            ""
        };
        describe(&mut s, c, note);
    }
    match &ds.ground_truth {
        None => {
            let _ = writeln!(s, "ground truth: none");
        }
        Some(gt) => {
            let _ = writeln!(s, "ground-truth joints: {}", gt.joints.len());
            for (j, joint) in gt.joints.iter().enumerate() {
                let a = joint.axis;
                let p = joint.point;
                let _ = writeln!(
                    s,
                    "  {}: {}, axis [{:.4}, {:.4}, {:.4}], point [{:.4}, {:.4}, {:.4}]",
                    joint.name,
                    joint.kind.as_str(),
                    a.x,
                    a.y,
                    a.z,
                    p.x,
                    p.y,
                    p.z
                );
                let list = |vs: &[f64]| {
                    vs.iter()
                        .map(|&v| value(j, v))
                        .collect::<Vec<_>>()
                        .join(", ")
                };
                let _ = writeln!(s, "    values: {}", list(&joint.values));
                if !joint.eval_values.is_empty() {
                    let _ = writeln!(s, "    eval values: {}", list(&joint.eval_values));
                }
                let _ = writeln!(s, "    limits: [{}]", list(&joint.limits));
            }
            let _ = writeln!(s, "surface samples: {} sets", gt.samples.len());
            let mut configs: Vec<&str> = Vec::new();
            for smp in &gt.samples {
                if !configs.contains(&smp.config.as_str()) {
                    configs.push(&smp.config);
                }
            }
            for c in configs {
                let parts: Vec<String> = gt
                    .samples
                    .iter()
                    .filter(|x| x.config == c)
                    .map(|x| format!("{} ({} points)", x.part, x.points.len()))
                    .collect();
                let _ = writeln!(s, "  {c}: {}", parts.join(", "));
            }
        }
    }
    s
}
