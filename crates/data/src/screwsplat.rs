//! Our layout: one nerfstudio `transforms.json` per configuration plus
//! `articulation.json` that ties them together with the ground truth.
//!
//! ```text
//! DIR/articulation.json
//! DIR/train/<k>/transforms.json, images/, depths/, segmentation/, points/<part>.ply
//! DIR/eval/<name>/...           (unseen configurations, same structure)
//! ```
//!
//! Writes are atomic: everything goes to a hidden sibling folder,
//! `articulation.json` last, and that folder is renamed onto `DIR`.

use crate::error::{DataError, read_json};
use crate::nerfstudio::{check_component, read_transforms, write_json, write_transforms};
use crate::validate::{Origins, validate_with};
use crate::{Configuration, Dataset, Format, GroundTruth, GtJoint, SurfaceSamples};
use glam::DVec3;
use screwsplat_math::JointKind;
use serde::{Deserialize, Serialize};
use std::collections::{HashMap, HashSet};
use std::path::{Component, Path, PathBuf};

/// The `format` tag of `articulation.json`.
pub const FORMAT_TAG: &str = "screwsplat-articulation/1";

/// Name of the file that marks a complete dataset in our layout.
pub const ARTICULATION_FILE: &str = "articulation.json";

/// Marker in the names of the temporary folders of unfinished writes.
pub const PARTIAL_MARKER: &str = ".partial-";

/// Marker in the names of old datasets being replaced by a write.
const OLD_MARKER: &str = ".old-";

/// What `articulation.json` carries besides the dataset itself.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WriteMeta {
    /// Name of the object.
    pub object: String,
    /// How the object was placed in the world (free JSON).
    pub placement: serde_json::Value,
    /// Anything else worth keeping (free JSON).
    pub extra: serde_json::Value,
    /// Replace an existing non-empty folder (only once the new dataset is
    /// completely written).
    pub overwrite: bool,
}

#[derive(Serialize, Deserialize)]
struct ArticulationFile {
    format: String,
    #[serde(default)]
    object: String,
    #[serde(default)]
    placement: serde_json::Value,
    configurations: Vec<ConfigEntry>,
    #[serde(default)]
    eval: Vec<ConfigEntry>,
    #[serde(default)]
    joints: Vec<JointEntry>,
    #[serde(default)]
    samples: Vec<SampleEntry>,
    #[serde(default)]
    extra: serde_json::Value,
}

#[derive(Serialize, Deserialize)]
struct ConfigEntry {
    dir: String,
    #[serde(default)]
    values: Option<Vec<f64>>,
}

/// A joint as stored: like [`GtJoint`] but with the type as text, so that
/// an unknown type gets a message naming the joint.
#[derive(Serialize, Deserialize)]
struct JointEntry {
    name: String,
    #[serde(rename = "type")]
    kind: String,
    axis: [f64; 3],
    point: [f64; 3],
    values: Vec<f64>,
    #[serde(default)]
    eval_values: Vec<f64>,
    #[serde(default)]
    limits: Option<[f64; 2]>,
}

#[derive(Serialize, Deserialize)]
struct SampleEntry {
    config: String,
    part: String,
    #[serde(default)]
    joint: Option<usize>,
    file: String,
}

/// Reads a dataset in our layout from `dir` (the folder holding
/// `articulation.json`).
pub fn read_screwsplat(dir: &Path) -> Result<Dataset, DataError> {
    read_screwsplat_with_meta(dir).map(|(ds, _)| ds)
}

/// Reads a dataset in our layout and the object name, placement and extra
/// JSON stored with it (`overwrite` is false).
pub fn read_screwsplat_with_meta(dir: &Path) -> Result<(Dataset, WriteMeta), DataError> {
    let json = dir.join(ARTICULATION_FILE);
    let file: ArticulationFile = read_json(&json, "expected the screwsplat articulation.json")?;
    let bad = |m: String| DataError::invalid(&json, m);
    if file.format != FORMAT_TAG {
        return Err(bad(format!(
            "format {:?} is not supported (expected {FORMAT_TAG:?})",
            file.format
        )));
    }
    let read_configs = |entries: &[ConfigEntry], key: &str| {
        let mut configs = Vec::new();
        let mut paths = Vec::new();
        for (i, e) in entries.iter().enumerate() {
            let folder = relative(dir, &e.dir).map_err(|m| bad(format!("{key}[{i}].dir: {m}")))?;
            let mut c = read_transforms(&folder.join("transforms.json"))?;
            c.name = e.dir.clone();
            c.values = e.values.clone();
            configs.push(c);
            paths.push(folder);
        }
        Ok::<_, DataError>((configs, paths))
    };
    let (configurations, train_paths) = read_configs(&file.configurations, "configurations")?;
    let (eval, eval_paths) = read_configs(&file.eval, "eval")?;

    let mut joints = Vec::new();
    for (j, e) in file.joints.iter().enumerate() {
        let kind = JointKind::parse(&e.kind).ok_or_else(|| {
            bad(format!(
                "joints[{j}] ({:?}): unknown joint type {:?} (expected revolute or prismatic)",
                e.name, e.kind
            ))
        })?;
        joints.push(GtJoint {
            name: e.name.clone(),
            kind,
            axis: DVec3::from_array(e.axis),
            point: DVec3::from_array(e.point),
            values: e.values.clone(),
            eval_values: e.eval_values.clone(),
            limits: e.limits.unwrap_or_else(|| value_range(&e.values)),
        });
    }
    let mut samples = Vec::new();
    for (i, s) in file.samples.iter().enumerate() {
        let path = relative(dir, &s.file).map_err(|m| bad(format!("samples[{i}].file: {m}")))?;
        samples.push(SurfaceSamples {
            config: s.config.clone(),
            part: s.part.clone(),
            joint: s.joint,
            points: crate::ply::read_ply(&path)?,
        });
    }
    let ground_truth =
        (!joints.is_empty() || !samples.is_empty()).then_some(GroundTruth { joints, samples });
    let ds = Dataset {
        source: dir.to_path_buf(),
        format: Format::Screwsplat,
        configurations,
        eval,
        ground_truth,
        capture: None,
        left_out: Vec::new(),
    };
    validate_with(
        &ds,
        &Origins {
            train: train_paths,
            eval: eval_paths,
            ground_truth: json.clone(),
        },
    )?;
    let meta = WriteMeta {
        object: file.object,
        placement: file.placement,
        extra: file.extra,
        overwrite: false,
    };
    Ok((ds, meta))
}

/// `[min, max]` of some values (`[0, 0]` when there are none).
pub(crate) fn value_range(values: &[f64]) -> [f64; 2] {
    if values.is_empty() {
        return [0.0, 0.0];
    }
    values
        .iter()
        .fold([f64::INFINITY, f64::NEG_INFINITY], |[lo, hi], &v| {
            [lo.min(v), hi.max(v)]
        })
}

/// A path inside `dir` from a relative path in a JSON file; refuses
/// absolute paths and `..` so a dataset cannot point outside itself.
fn relative(dir: &Path, rel: &str) -> Result<PathBuf, String> {
    let p = Path::new(rel);
    if rel.is_empty()
        || !p
            .components()
            .all(|c| matches!(c, Component::Normal(_) | Component::CurDir))
    {
        return Err(format!("{rel:?} is not a relative path inside the dataset"));
    }
    Ok(dir.join(p))
}

/// Writes `ds` in our layout to `dir`, atomically: a reader sees either the
/// old content or the complete new dataset, never a partial one.
///
/// Training configurations go to `train/<index>`, evaluation ones to
/// `eval/<name>` (a leading `eval/` in the name is dropped); surface samples
/// to `<configuration folder>/points/<part>.ply`. Fails without touching
/// `dir` when it exists, is not empty and `meta.overwrite` is false.
pub fn write_dataset(ds: &Dataset, dir: &Path, meta: &WriteMeta) -> Result<(), DataError> {
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .ok_or_else(|| DataError::invalid(dir, "cannot write a dataset here (no folder name)"))?;
    let parent = match dir.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    // Refuse early, before any work, when the target would be kept anyway.
    let existing = target_state(dir)?;
    if existing == Target::NonEmpty && !meta.overwrite {
        return Err(DataError::invalid(
            dir,
            "the folder exists and is not empty (set overwrite to replace it)",
        ));
    }
    validate_with(ds, &Origins::guess(ds))?;
    if !parent.is_dir() {
        return Err(DataError::missing(
            &parent,
            "the folder to write the dataset into",
        ));
    }
    let pid = std::process::id();
    let temp = parent.join(format!(".{name}{PARTIAL_MARKER}{pid}"));
    if temp.exists() {
        std::fs::remove_dir_all(&temp).map_err(|e| DataError::io(&temp, e))?;
    }
    std::fs::create_dir(&temp).map_err(|e| DataError::io(&temp, e))?;
    let result = write_contents(ds, &temp, meta).and_then(|()| replace(&temp, dir, &parent, &name));
    if result.is_err() {
        // Best effort: the error that matters is the one being returned.
        let _ = std::fs::remove_dir_all(&temp);
    }
    result
}

#[derive(Debug, PartialEq, Eq)]
enum Target {
    Absent,
    Empty,
    NonEmpty,
}

fn target_state(dir: &Path) -> Result<Target, DataError> {
    match std::fs::symlink_metadata(dir) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Target::Absent),
        Err(e) => Err(DataError::io(dir, e)),
        Ok(m) if !m.is_dir() => Err(DataError::invalid(dir, "exists and is not a folder")),
        Ok(_) => {
            let mut entries = std::fs::read_dir(dir).map_err(|e| DataError::io(dir, e))?;
            Ok(if entries.next().is_some() {
                Target::NonEmpty
            } else {
                Target::Empty
            })
        }
    }
}

/// Moves the finished `temp` onto `dir`. An old dataset is first moved
/// aside (so it survives a failed rename) and deleted only afterwards.
fn replace(temp: &Path, dir: &Path, parent: &Path, name: &str) -> Result<(), DataError> {
    let old = parent.join(format!(".{name}{OLD_MARKER}{}", std::process::id()));
    let moved_aside = match target_state(dir)? {
        Target::Absent => false,
        Target::Empty => {
            std::fs::remove_dir(dir).map_err(|e| DataError::io(dir, e))?;
            false
        }
        Target::NonEmpty => {
            if old.exists() {
                std::fs::remove_dir_all(&old).map_err(|e| DataError::io(&old, e))?;
            }
            std::fs::rename(dir, &old).map_err(|e| DataError::io(dir, e))?;
            true
        }
    };
    if let Err(e) = std::fs::rename(temp, dir) {
        if moved_aside {
            let _ = std::fs::rename(&old, dir);
        }
        return Err(DataError::io(dir, e));
    }
    if moved_aside {
        std::fs::remove_dir_all(&old).map_err(|e| DataError::io(&old, e))?;
    }
    Ok(())
}

fn write_contents(ds: &Dataset, root: &Path, meta: &WriteMeta) -> Result<(), DataError> {
    let json = root.join(ARTICULATION_FILE);
    let bad = |m: String| DataError::invalid(&json, m);
    let mut dirs: HashMap<&str, String> = HashMap::new();
    let mut used = HashSet::new();
    let mut plan: Vec<(&Configuration, String)> = Vec::new();
    for (i, c) in ds.configurations.iter().enumerate() {
        plan.push((c, format!("train/{i}")));
    }
    for c in &ds.eval {
        let leaf = c.name.strip_prefix("eval/").unwrap_or(&c.name);
        check_component(leaf).map_err(|m| bad(format!("eval configuration: {m}")))?;
        plan.push((c, format!("eval/{leaf}")));
    }
    for (c, d) in &plan {
        if !used.insert(d.clone()) {
            return Err(bad(format!(
                "two eval configurations would both be written to {d}"
            )));
        }
        // The first configuration of a name wins (training before eval).
        dirs.entry(c.name.as_str()).or_insert_with(|| d.clone());
    }
    for (c, d) in &plan {
        write_transforms(c, &root.join(d))?;
    }
    let entry = |(c, d): &(&Configuration, String)| ConfigEntry {
        dir: d.clone(),
        values: c.values.clone(),
    };
    let n_train = ds.configurations.len();
    let mut joints = Vec::new();
    let mut samples = Vec::new();
    if let Some(gt) = &ds.ground_truth {
        joints = gt.joints.iter().map(joint_entry).collect();
        let mut files = HashSet::new();
        for s in &gt.samples {
            let at = |m: String| bad(format!("samples {:?} of {:?}: {m}", s.part, s.config));
            let d = dirs
                .get(s.config.as_str())
                .ok_or_else(|| at("refer to an unknown configuration".into()))?;
            check_component(&s.part).map_err(at)?;
            let file = format!("{d}/points/{}.ply", s.part);
            if !files.insert(file.clone()) {
                return Err(at("appear twice".into()));
            }
            let folder = root.join(d).join("points");
            std::fs::create_dir_all(&folder).map_err(|e| DataError::io(&folder, e))?;
            crate::ply::write_ply(&root.join(&file), &s.points)?;
            samples.push(SampleEntry {
                config: d.clone(),
                part: s.part.clone(),
                joint: s.joint,
                file,
            });
        }
    }
    let out = ArticulationFile {
        format: FORMAT_TAG.into(),
        object: meta.object.clone(),
        placement: meta.placement.clone(),
        configurations: plan[..n_train].iter().map(entry).collect(),
        eval: plan[n_train..].iter().map(entry).collect(),
        joints,
        samples,
        extra: meta.extra.clone(),
    };
    // Written last: its presence is what makes the folder a dataset.
    write_json(&json, &out)
}

fn joint_entry(j: &GtJoint) -> JointEntry {
    JointEntry {
        name: j.name.clone(),
        kind: j.kind.as_str().into(),
        axis: j.axis.to_array(),
        point: j.point.to_array(),
        values: j.values.clone(),
        eval_values: j.eval_values.clone(),
        limits: Some(j.limits),
    }
}

/// Whether `path` is, or lies inside, the temporary folder of an
/// unfinished write (`.<name>.partial-<pid>`) or the old copy it is
/// replacing (`.<name>.old-<pid>`).
pub fn is_partial_write(path: &Path) -> bool {
    let marked = |n: &str| {
        let Some(rest) = n.strip_prefix('.') else {
            return false;
        };
        [PARTIAL_MARKER, OLD_MARKER].iter().any(|m| {
            rest.rsplit_once(m).is_some_and(|(name, pid)| {
                !name.is_empty() && !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit())
            })
        })
    };
    path.ancestors()
        .any(|a| a.file_name().and_then(|n| n.to_str()).is_some_and(marked))
}
