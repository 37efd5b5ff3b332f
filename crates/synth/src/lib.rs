//! Synthetic datasets of articulated objects: choose joint configurations,
//! render every rig camera with the reference mesh renderer, and record the
//! ground truth (joints in world coordinates, per-part surface samples) so
//! that recognition can be measured.

#![warn(missing_docs)]

use glam::DVec3;
use image::RgbaImage;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use screwsplat_data::{
    Configuration, Dataset, Format, Frame, GroundTruth, GtJoint, SurfaceSamples, WriteMeta,
};
use screwsplat_math::JointKind;
use screwsplat_math::{Camera, RigSpec};
use screwsplat_meshrender::{RenderOptions, render};
use screwsplat_scene::{ArticulatedObject, Placement, UrdfJointType, builtin, sample, urdf};
use std::path::{Path, PathBuf};

/// Errors of synthesis.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    /// The object could not be found or loaded.
    #[error("{0}")]
    Object(String),
    /// Options that cannot work.
    #[error("{0}")]
    Options(String),
    /// Rendering failed.
    #[error("rendering failed: {0}")]
    Render(String),
}

/// Where an object comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum ObjectSource {
    /// A built-in procedural object, by name.
    Builtin(String),
    /// A URDF file (PartNet-Mobility `mobility.urdf`).
    Urdf(PathBuf),
}

impl ObjectSource {
    /// Interprets a command-line argument: a built-in name, a URDF file, or a
    /// folder holding `mobility.urdf`.
    pub fn parse(arg: &str) -> Result<Self, SynthError> {
        if builtin::BUILTIN_NAMES.contains(&arg) {
            return Ok(Self::Builtin(arg.to_string()));
        }
        let p = Path::new(arg);
        if p.is_dir() {
            let u = p.join("mobility.urdf");
            if u.is_file() {
                return Ok(Self::Urdf(u));
            }
            return Err(SynthError::Object(format!(
                "{}: folder has no mobility.urdf",
                p.display()
            )));
        }
        if p.is_file() {
            return Ok(Self::Urdf(p.to_path_buf()));
        }
        Err(SynthError::Object(format!(
            "'{arg}' is neither a built-in object ({}) nor an existing URDF file or folder",
            builtin::BUILTIN_NAMES.join(", ")
        )))
    }

    /// A short name for the object.
    pub fn name(&self) -> String {
        match self {
            Self::Builtin(n) => n.clone(),
            Self::Urdf(p) => p
                .parent()
                .and_then(|d| d.file_name())
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| p.display().to_string()),
        }
    }
}

/// How joint values of the training configurations are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ConfigMode {
    /// Every joint evenly spaced over its limits, all moving together.
    Sequential,
    /// Stratified random values per joint (a Latin hypercube over the limits,
    /// so every joint spans most of its range).
    Random,
    /// Sequential for one joint, random for several (the paper's protocol).
    Auto,
}

/// Options of [`synthesize`]; the defaults are the paper's protocol.
#[derive(Debug, Clone)]
pub struct SynthOptions {
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Number of training configurations.
    pub configs: usize,
    /// How joint values are chosen.
    pub mode: ConfigMode,
    /// Seed for every random choice.
    pub seed: u64,
    /// Supersampling per axis of the reference renderer (odd).
    pub supersample: u32,
    /// Surface samples per part and configuration.
    pub samples: usize,
    /// Number of rig cameras to use (evenly chosen among the 48); `None` = all.
    pub views: Option<usize>,
    /// Uniform scale for URDF objects; `None` fits the largest side of the
    /// bounding box over all configurations to `max_extent`.
    pub scale: Option<f64>,
    /// Largest side after automatic scaling, in scene units.
    pub max_extent: f64,
    /// Move the bounding-box centre (over all configurations) to the origin.
    pub center: bool,
}

impl Default for SynthOptions {
    fn default() -> Self {
        Self {
            width: 640,
            height: 480,
            configs: 5,
            mode: ConfigMode::Auto,
            seed: 0,
            supersample: 3,
            samples: 2048,
            views: None,
            scale: None,
            max_extent: 0.4,
            center: true,
        }
    }
}

/// Loads an object and places it in the world according to `opts`.
pub fn load_object(
    src: &ObjectSource,
    opts: &SynthOptions,
) -> Result<ArticulatedObject, SynthError> {
    let mut obj = match src {
        ObjectSource::Builtin(n) => builtin::builtin(n)
            .ok_or_else(|| SynthError::Object(format!("unknown built-in object '{n}'")))?,
        ObjectSource::Urdf(p) => {
            let mut o = urdf::load_urdf(p).map_err(|e| SynthError::Object(e.to_string()))?;
            if opts.scale.is_none() {
                o.placement = fit_placement(&o, opts.max_extent, opts.center)?;
            }
            o
        }
    };
    if let Some(s) = opts.scale {
        if !(s.is_finite() && s > 0.0) {
            return Err(SynthError::Options(format!(
                "scale must be positive, got {s}"
            )));
        }
        obj.placement = Placement {
            scale: s,
            offset: DVec3::ZERO,
        };
        if opts.center {
            let p = fit_placement(&obj, 1.0, true)?;
            obj.placement.offset = p.offset / p.scale * s;
        }
    }
    if obj.dof() == 0 {
        return Err(SynthError::Object(format!(
            "object '{}' has no movable joint: nothing to recognise",
            obj.name
        )));
    }
    Ok(obj)
}

/// Scale and offset that fit the union of the bounding boxes at the joints'
/// lower limits, midpoints and upper limits into a cube of side `extent`,
/// centred at the origin when `center` is set.
fn fit_placement(
    obj: &ArticulatedObject,
    extent: f64,
    center: bool,
) -> Result<Placement, SynthError> {
    let mut unit = obj.clone();
    unit.placement = Placement::default();
    let limits = unit.joint_limits();
    let mut lo = DVec3::splat(f64::MAX);
    let mut hi = DVec3::splat(f64::MIN);
    for t in [0.0, 0.5, 1.0] {
        let q: Vec<f64> = limits.iter().map(|(a, b)| a + (b - a) * t).collect();
        if let Some((a, b)) = unit.bounds(&q) {
            lo = lo.min(a.as_dvec3());
            hi = hi.max(b.as_dvec3());
        }
    }
    if lo.x > hi.x {
        return Err(SynthError::Object(format!(
            "object '{}' has no geometry",
            obj.name
        )));
    }
    let side = (hi - lo).max_element();
    if !(side.is_finite() && side > 0.0) {
        return Err(SynthError::Object(format!(
            "object '{}' has a degenerate bounding box",
            obj.name
        )));
    }
    let scale = extent / side;
    let offset = if center {
        -(lo + hi) * 0.5 * scale
    } else {
        DVec3::ZERO
    };
    Ok(Placement { scale, offset })
}

/// Joint values of `k` training configurations within `limits`.
pub fn joint_values(limits: &[(f64, f64)], k: usize, mode: ConfigMode, seed: u64) -> Vec<Vec<f64>> {
    let mode = match mode {
        ConfigMode::Auto if limits.len() <= 1 => ConfigMode::Sequential,
        ConfigMode::Auto => ConfigMode::Random,
        m => m,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = vec![vec![0.0; limits.len()]; k];
    for (j, &(lo, hi)) in limits.iter().enumerate() {
        match mode {
            ConfigMode::Sequential | ConfigMode::Auto => {
                for (i, q) in out.iter_mut().enumerate() {
                    let t = if k == 1 {
                        0.0
                    } else {
                        i as f64 / (k - 1) as f64
                    };
                    q[j] = lo + (hi - lo) * t;
                }
            }
            ConfigMode::Random => {
                let mut strata: Vec<usize> = (0..k).collect();
                strata.shuffle(&mut rng);
                for (i, q) in out.iter_mut().enumerate() {
                    let t = (strata[i] as f64 + rng.random::<f64>()) / k as f64;
                    q[j] = lo + (hi - lo) * t;
                }
            }
        }
    }
    out
}

/// Midpoints between consecutive configurations (the paper's unseen states).
pub fn midpoints(configs: &[Vec<f64>]) -> Vec<Vec<f64>> {
    configs
        .windows(2)
        .map(|w| w[0].iter().zip(&w[1]).map(|(a, b)| 0.5 * (a + b)).collect())
        .collect()
}

/// Rig camera indices used for `views` cameras out of `total`.
pub fn view_indices(total: usize, views: Option<usize>) -> Vec<usize> {
    match views {
        None => (0..total).collect(),
        Some(n) => {
            let n = n.clamp(1, total);
            (0..n).map(|i| i * total / n).collect()
        }
    }
}

/// Ground-truth joints of `obj` at the reference configuration `q0`,
/// with the given per-configuration values.
pub fn ground_truth_joints(
    obj: &ArticulatedObject,
    train: &[Vec<f64>],
    eval: &[Vec<f64>],
) -> Vec<GtJoint> {
    let q0 = &train[0];
    let center = obj
        .bounds(q0)
        .map(|(a, b)| ((a + b) * 0.5).as_dvec3())
        .unwrap_or(DVec3::ZERO);
    let names: Vec<String> = obj
        .movable_joints()
        .into_iter()
        .map(|j| obj.joints[j].name.clone())
        .collect();
    let limits = obj.joint_limits();
    obj.world_joints(q0)
        .into_iter()
        .enumerate()
        .map(|(i, wj)| {
            // The point on the axis nearest the object's centre.
            let point = wj.point + wj.axis * (center - wj.point).dot(wj.axis);
            // Joint values are in the object's own units; translations scale
            // with the placement, rotations do not.
            let unit = if wj.kind == UrdfJointType::Prismatic {
                obj.placement.scale
            } else {
                1.0
            };
            GtJoint {
                name: names[i].clone(),
                kind: if wj.kind == UrdfJointType::Prismatic {
                    JointKind::Prismatic
                } else {
                    JointKind::Revolute
                },
                axis: wj.axis,
                point,
                values: train.iter().map(|q| q[i] * unit).collect(),
                eval_values: eval.iter().map(|q| q[i] * unit).collect(),
                limits: [limits[i].0 * unit, limits[i].1 * unit],
            }
        })
        .collect()
}

/// What [`synthesize`] made: the dataset and the metadata to write with it.
pub struct Synthesized {
    /// The dataset, images in memory.
    pub dataset: Dataset,
    /// Metadata for [`screwsplat_data::write_dataset`].
    pub meta: WriteMeta,
}

/// Renders every configuration of `obj` from the rig and collects ground
/// truth. `progress(done, total)` is called after each rendered view.
pub fn synthesize(
    obj: &ArticulatedObject,
    source: &ObjectSource,
    opts: &SynthOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Synthesized, SynthError> {
    if opts.configs < 2 {
        return Err(SynthError::Options(format!(
            "need at least 2 configurations to show motion, got {}",
            opts.configs
        )));
    }
    if opts.width < 8 || opts.height < 8 {
        return Err(SynthError::Options(format!(
            "image size {}x{} is too small",
            opts.width, opts.height
        )));
    }
    let limits = obj.joint_limits();
    let train = joint_values(&limits, opts.configs, opts.mode, opts.seed);
    let eval = midpoints(&train);
    let rig = RigSpec::PAPER.cameras(opts.width, opts.height);
    let views = view_indices(rig.len(), opts.views);
    let ropts = RenderOptions {
        supersample: opts.supersample,
        ..RenderOptions::default()
    };
    let total = (train.len() + eval.len()) * views.len();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let render_config = |name: String, q: &Vec<f64>| -> Result<Configuration, SynthError> {
        let parts = obj.posed_parts(q);
        let frames = views
            .par_iter()
            .map(|&v| {
                let cam: Camera = rig[v];
                let out =
                    render(&parts, &cam, &ropts).map_err(|e| SynthError::Render(e.to_string()))?;
                let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                progress(n, total);
                Ok(Frame {
                    name: format!("image_{v:03}"),
                    camera: cam,
                    image: out.to_rgba8(),
                    mask: None,
                    depth: Some(out.depth.clone()),
                    segmentation: Some(out.part_image()),
                })
            })
            .collect::<Result<Vec<_>, SynthError>>()?;
        Ok(Configuration {
            name,
            values: Some(q.clone()),
            frames,
        })
    };
    let mut configurations = Vec::new();
    for (k, q) in train.iter().enumerate() {
        configurations.push(render_config(format!("train/{k}"), q)?);
    }
    let mut eval_configs = Vec::new();
    for (k, q) in eval.iter().enumerate() {
        eval_configs.push(render_config(format!("eval/{}", k as f64 + 0.5), q)?);
    }
    let joints = ground_truth_joints(obj, &train, &eval);
    let mut samples = Vec::new();
    let all: Vec<(String, &Vec<f64>)> = configurations
        .iter()
        .chain(eval_configs.iter())
        .map(|c| c.name.clone())
        .zip(train.iter().chain(eval.iter()))
        .collect();
    for (name, q) in all {
        let ps = sample::sample_parts(obj, q, opts.samples, opts.seed ^ 0x5eed);
        for (p, pts) in ps.parts.into_iter().enumerate() {
            samples.push(SurfaceSamples {
                config: name.clone(),
                part: if p == 0 {
                    "static".to_string()
                } else {
                    format!("movable_{p}")
                },
                joint: if p == 0 { None } else { Some(p - 1) },
                points: pts,
            });
        }
        samples.push(SurfaceSamples {
            config: name.clone(),
            part: "whole".into(),
            joint: None,
            points: ps.whole,
        });
    }
    let dataset = Dataset {
        source: PathBuf::new(),
        format: Format::Memory,
        configurations,
        eval: eval_configs,
        ground_truth: Some(GroundTruth { joints, samples }),
        capture: None,
        left_out: Vec::new(),
    };
    let source_json = match source {
        ObjectSource::Builtin(n) => serde_json::json!({"builtin": n}),
        ObjectSource::Urdf(p) => serde_json::json!({"urdf": p.display().to_string()}),
    };
    let meta = WriteMeta {
        object: obj.name.clone(),
        placement: serde_json::json!({
            "scale": obj.placement.scale,
            "offset": [obj.placement.offset.x, obj.placement.offset.y, obj.placement.offset.z],
            "description": "p_world = scale * p_root + offset, z up",
        }),
        extra: serde_json::json!({
            "source": source_json,
            "rig": {"kind": "paper", "radius": RigSpec::PAPER.radius, "views": views},
            "width": opts.width,
            "height": opts.height,
            "mode": opts.mode,
            "seed": opts.seed,
            "supersample": opts.supersample,
            "samples_per_part": opts.samples,
        }),
        overwrite: false,
    };
    Ok(Synthesized { dataset, meta })
}

/// Formats joint values for people: degrees for revolute, metres for
/// prismatic joints.
pub fn format_values(joints: &[GtJoint], values: &[f64]) -> String {
    values
        .iter()
        .zip(joints)
        .map(|(v, j)| match j.kind {
            JointKind::Revolute => format!("{:.1} deg", v.to_degrees()),
            JointKind::Prismatic => format!("{v:.3} m"),
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// A contact sheet: one row per training configuration with a few views.
pub fn contact_sheet(ds: &Dataset, title: &str, views_per_row: usize) -> RgbaImage {
    let joints: &[GtJoint] = ds
        .ground_truth
        .as_ref()
        .map(|g| g.joints.as_slice())
        .unwrap_or(&[]);
    let rows: Vec<(String, Vec<RgbaImage>)> = ds
        .configurations
        .iter()
        .chain(ds.eval.iter())
        .map(|c| {
            let n = c.frames.len();
            let picks: Vec<usize> = (0..views_per_row.min(n))
                .map(|i| (i * n / views_per_row.max(1) + (n / 8) * (i % 2)) % n)
                .collect();
            let imgs = picks
                .iter()
                .map(|&i| {
                    let img = &c.frames[i].image;
                    if img.width() < 120 {
                        image::imageops::resize(
                            img,
                            img.width() * 2,
                            img.height() * 2,
                            image::imageops::FilterType::Nearest,
                        )
                    } else {
                        img.clone()
                    }
                })
                .collect();
            let label = match &c.values {
                Some(v) => format!("{}\n{}", c.name, format_values(joints, v)),
                None => c.name.clone(),
            };
            (label, imgs)
        })
        .collect();
    screwsplat_viz::contact_sheet(title, &rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sequential_values_span_limits() {
        let v = joint_values(&[(0.0, 1.0)], 5, ConfigMode::Auto, 0);
        let got: Vec<f64> = v.iter().map(|q| q[0]).collect();
        assert_eq!(got, vec![0.0, 0.25, 0.5, 0.75, 1.0]);
        let m = midpoints(&v);
        assert_eq!(m.len(), 4);
        assert!((m[0][0] - 0.125).abs() < 1e-12);
    }

    #[test]
    fn random_values_are_stratified_and_seeded() {
        let lim = [(0.0, 1.0), (-0.5, 0.5), (0.0, 0.2)];
        let a = joint_values(&lim, 5, ConfigMode::Auto, 7);
        let b = joint_values(&lim, 5, ConfigMode::Auto, 7);
        assert_eq!(a, b);
        for (j, &(lo, hi)) in lim.iter().enumerate() {
            let mut strata: Vec<usize> = a
                .iter()
                .map(|q| (((q[j] - lo) / (hi - lo)) * 5.0).floor() as usize)
                .collect();
            strata.sort();
            assert_eq!(strata, vec![0, 1, 2, 3, 4], "joint {j} not stratified");
        }
        assert_ne!(a, joint_values(&lim, 5, ConfigMode::Auto, 8));
    }

    #[test]
    fn view_subsets_are_spread() {
        assert_eq!(
            view_indices(48, Some(24)),
            (0..48).step_by(2).collect::<Vec<_>>()
        );
        assert_eq!(view_indices(48, None).len(), 48);
    }

    #[test]
    fn unknown_object_lists_builtins() {
        let e = ObjectSource::parse("no-such-thing")
            .unwrap_err()
            .to_string();
        assert!(e.contains("laptop"), "{e}");
    }
}
