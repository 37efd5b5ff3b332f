//! Checkpoints: the trainer's model (`checkpoint.ssm`) and the optimiser
//! state of the same step (`checkpoint-<step>.opt`, in the format of
//! [`crate::optimizer_state`]), with what else a resume needs: the step,
//! the seconds so far, the folds, splits, retypes and value moves done, the starts and
//! a fingerprint of the dataset. The model names its optimiser file, which
//! is written first under a name of its own, so a kill at any instant
//! leaves one whole pair (see [`save_checkpoint`]).

use crate::adam::ModelOptimizer;
use crate::densify::DensifyStats;
use crate::fit::{TrainError, Trainer, start_seed};
use screwsplat_data::Dataset;
use screwsplat_model::{load_model, save_model};
use screwsplat_run::RunPaths;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// One fingerprint per configuration of `ds`: a CRC-32 of its name, frame
/// names, cameras and image pixels, so a resume can tell that the images
/// are the ones the run started on.
pub fn dataset_fingerprint(ds: &Dataset) -> Vec<String> {
    ds.configurations
        .iter()
        .map(|c| {
            let mut h = crc32fast::Hasher::new();
            h.update(c.name.as_bytes());
            for f in &c.frames {
                h.update(f.name.as_bytes());
                let k = &f.camera.intrinsics;
                for v in [k.fx, k.fy, k.cx, k.cy] {
                    h.update(&v.to_le_bytes());
                }
                h.update(&k.width.to_le_bytes());
                h.update(&k.height.to_le_bytes());
                for row in f.camera.world_to_camera.to_rows() {
                    for v in row {
                        h.update(&v.to_le_bytes());
                    }
                }
                h.update(f.image.as_raw());
            }
            format!("{:08x}", h.finalize())
        })
        .collect()
}

/// The independent starts of a fit and the one that went on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StartChoice {
    /// Step at which they were compared.
    pub select_at: u64,
    /// Each start's seed.
    pub seeds: Vec<u64>,
    /// Each start's mean training objective (image loss and parsimony)
    /// over the steps of [`crate::Schedule::select_window`].
    pub losses: Vec<f64>,
    /// The start with the lowest loss (the first of equals), which the fit
    /// continued.
    pub chosen: u64,
}

/// What a checkpoint records beside the trainer's own state.
#[derive(Debug, Clone, Default)]
pub(crate) struct CheckpointMeta {
    /// Which start the trainer is.
    pub(crate) start: u64,
    /// The comparison of the starts, once made.
    pub(crate) starts: Option<StartChoice>,
    /// A start's loss for the comparison, once it reached the comparison
    /// step.
    pub(crate) select_loss: Option<f64>,
    /// The training objective summed over the steps of the comparison
    /// window done so far, and their number.
    pub(crate) window: (f64, u64),
}

pub(crate) fn save_checkpoint(
    t: &Trainer<'_>,
    dir: &Path,
    seconds: f64,
    meta: &CheckpointMeta,
) -> Result<(), TrainError> {
    let p = RunPaths::new(dir);
    // The optimiser state gets a file of its own step, so the last
    // checkpoint's pair stays whole until the new model names the new
    // state: a kill at any instant leaves one consistent pair.
    let opt_path = p.optimizer_at(t.step);
    crate::optimizer_state::save_state(&opt_path, &t.optimizer, &t.stats)
        .map_err(|e| TrainError::io(&opt_path, e))?;
    let opt_name = opt_path
        .file_name()
        .and_then(|n| n.to_str())
        .expect("a name of our own")
        .to_string();
    let extra = serde_json::json!({
        "dataset": dataset_fingerprint(t.dataset),
        "optimizer": opt_name,
        "step": t.step,
        "seconds": seconds,
        "folds": t.folds,
        "splits": t.splits,
        "retyped": t.retyped,
        "audited": t.audited,
        "pruned_invisible": t.pruned_invisible,
        "start": meta.start,
        "starts": meta.starts,
        "select_loss": meta.select_loss,
        "select_window": [meta.window.0, meta.window.1],
    });
    // The model is written last: a checkpoint counts once its model exists
    // and names the optimiser file saved with it.
    save_model(&p.checkpoint, &t.model, &extra).map_err(|e| TrainError::io(&p.checkpoint, e))?;
    remove_optimizer_files(dir, Some(&opt_name))
}

/// Removes the optimiser states in `dir` other than `keep`: those of older
/// checkpoints, which no model names any more.
pub(crate) fn remove_optimizer_files(dir: &Path, keep: Option<&str>) -> Result<(), TrainError> {
    let entries = std::fs::read_dir(dir).map_err(|e| TrainError::io(dir, e))?;
    for e in entries {
        let e = e.map_err(|e| TrainError::io(dir, e))?;
        let name = e.file_name();
        let Some(name) = name.to_str() else { continue };
        if RunPaths::is_optimizer_name(name) && Some(name) != keep {
            std::fs::remove_file(e.path()).map_err(|err| TrainError::io(&e.path(), err))?;
        }
    }
    Ok(())
}

/// Loads the checkpoint in `dir` into `t`; returns the seconds spent so far
/// and what else it records.
pub(crate) fn load_checkpoint(
    t: &mut Trainer<'_>,
    dir: &Path,
) -> Result<(f64, CheckpointMeta), TrainError> {
    let p = RunPaths::new(dir);
    let (model, extra) = load_model(&p.checkpoint).map_err(|e| TrainError::io(&p.checkpoint, e))?;
    let opt_path = match extra.get("optimizer") {
        // Checkpoints of older versions kept one optimiser file.
        None => p.optimizer.clone(),
        Some(v) => match v.as_str() {
            Some(name) if RunPaths::is_optimizer_name(name) => p.optimizer.with_file_name(name),
            _ => {
                return Err(TrainError::io(
                    &p.checkpoint,
                    format!("it names no optimiser file of this folder ({v})"),
                ));
            }
        },
    };
    let (opt, stats): (ModelOptimizer, DensifyStats) =
        crate::optimizer_state::load_state(&opt_path).map_err(|e| TrainError::io(&opt_path, e))?;
    // Refused rather than resumed: a state of another step would train on
    // silently (or fail far from here) with moments of other Gaussians.
    let mismatch = opt
        .check_shapes(&model)
        .err()
        .map(|e| e.to_string())
        .or_else(|| {
            (stats.len() != model.gaussians.len()).then(|| {
                format!(
                    "its densification statistics cover {} Gaussians, the model has {}",
                    stats.len(),
                    model.gaussians.len()
                )
            })
        });
    if let Some(why) = mismatch {
        return Err(TrainError::io(
            &opt_path,
            format!(
                "does not belong to {} ({why}): the two were written at different steps; \
                 start the fit again with --force",
                p.checkpoint.display()
            ),
        ));
    }
    // Checkpoints of older versions hold no fingerprint.
    if let Some(v) = extra.get("dataset") {
        // A damaged fingerprint is refused, not skipped: it would let any
        // images through.
        let saved: Vec<String> = serde_json::from_value(v.clone())
            .map_err(|e| TrainError::io(&p.checkpoint, format!("its dataset fingerprint: {e}")))?;
        let now = dataset_fingerprint(t.dataset);
        if let Some(k) = (0..now.len().max(saved.len())).find(|&k| now.get(k) != saved.get(k)) {
            let which = t
                .dataset
                .configurations
                .get(k)
                .map_or(format!("configuration {k}"), |c| {
                    format!("configuration {k} ({})", c.name)
                });
            return Err(TrainError::Dataset(format!(
                "{} was made from other images: {which} differs (its frames, cameras or \
                 pixels); resume with the dataset the run started on, or start again with \
                 --force",
                p.checkpoint.display()
            )));
        }
    }
    if model.n_configs() != t.dataset.configurations.len() {
        return Err(TrainError::Dataset(format!(
            "the checkpoint {} has {} configurations but the dataset has {}",
            p.checkpoint.display(),
            model.n_configs(),
            t.dataset.configurations.len()
        )));
    }
    // A damaged record of the starts is refused rather than dropped: the
    // report would lose which start the fit continued.
    let starts = serde_json::from_value(extra["starts"].clone())
        .map_err(|e| TrainError::io(&p.checkpoint, format!("its record of the starts: {e}")))?;
    // Likewise a damaged window sum: read as zero, it would win the
    // comparison. A checkpoint without one (an older version's) holds none
    // of the window's steps, which the comparison refuses.
    let window = match extra.get("select_window") {
        None | Some(serde_json::Value::Null) => (0.0, 0),
        Some(v) => serde_json::from_value(v.clone()).map_err(|e| {
            TrainError::io(
                &p.checkpoint,
                format!("its training loss over the comparison window: {e}"),
            )
        })?,
    };
    let meta = CheckpointMeta {
        start: record(&extra, "start", &p.checkpoint)?,
        starts,
        select_loss: record(&extra, "select_loss", &p.checkpoint)?,
        window,
    };
    if meta.start >= t.config.starts.max(1) {
        return Err(TrainError::io(
            &p.checkpoint,
            format!(
                "the checkpoint is start {} of a fit with {} start(s)",
                meta.start, t.config.starts
            ),
        ));
    }
    t.model = model;
    // Checkpoints of format version 3 and older do not store the cut.
    t.model.min_confidence = t.config.min_confidence;
    t.optimizer = opt;
    t.stats = stats;
    t.seed = start_seed(t.config.seed, meta.start);
    t.step = extra["step"].as_u64().ok_or_else(|| {
        TrainError::io(
            &p.checkpoint,
            format!("its step is {}, not a step count", extra["step"]),
        )
    })?;
    // The pruning step's records feed the report (fold costs, weak flags)
    // and the second look; a damaged one is refused rather than read as
    // empty. A checkpoint from before the pruning step has none.
    t.folds = record(&extra, "folds", &p.checkpoint)?;
    t.splits = record(&extra, "splits", &p.checkpoint)?;
    t.retyped = record(&extra, "retyped", &p.checkpoint)?;
    t.audited = record(&extra, "audited", &p.checkpoint)?;
    t.pruned_invisible = record::<u64>(&extra, "pruned_invisible", &p.checkpoint)? as usize;
    let seconds = record(&extra, "seconds", &p.checkpoint)?;
    Ok((seconds, meta))
}

/// `extra[key]` of a checkpoint: its default when absent or null, an
/// error naming the record when it does not parse.
fn record<T: serde::de::DeserializeOwned + Default>(
    extra: &serde_json::Value,
    key: &str,
    path: &std::path::Path,
) -> Result<T, TrainError> {
    match extra.get(key) {
        None | Some(serde_json::Value::Null) => Ok(T::default()),
        Some(v) => serde_json::from_value(v.clone())
            .map_err(|e| TrainError::io(path, format!("its record {key:?}: {e}"))),
    }
}
