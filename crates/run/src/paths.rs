//! The files of a run folder, named in one place.

use std::path::{Path, PathBuf};

const OPTIMIZER_PREFIX: &str = "checkpoint-";
const OPTIMIZER_SUFFIX: &str = ".opt";

/// Files of a run folder.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunPaths {
    /// The final model.
    pub model: PathBuf,
    /// The latest checkpoint of the model.
    pub checkpoint: PathBuf,
    /// The optimiser state of a checkpoint written before optimiser files
    /// were named by step ([`RunPaths::optimizer_at`]).
    pub optimizer: PathBuf,
    /// Held locked by the process that writes the run.
    pub lock: PathBuf,
    /// The report.
    pub report: PathBuf,
    /// Training curves, one JSON record per line.
    pub log: PathBuf,
    /// A plot of the curves.
    pub curves: PathBuf,
    /// The configuration of the run.
    pub config: PathBuf,
    /// The metrics of `eval`.
    pub metrics: PathBuf,
    /// The one-page summary picture.
    pub summary: PathBuf,
    /// The folder of the independent starts.
    pub starts: PathBuf,
    /// The screws proposed before training.
    pub proposals: PathBuf,
}

impl RunPaths {
    /// The files of the run folder `run`.
    pub fn new(run: &Path) -> Self {
        Self {
            model: run.join("model.ssm"),
            checkpoint: run.join("checkpoint.ssm"),
            optimizer: run.join("checkpoint.opt"),
            lock: run.join("run.lock"),
            report: run.join("report.json"),
            log: run.join("train_log.jsonl"),
            curves: run.join("curves.png"),
            config: run.join("config.json"),
            metrics: run.join("metrics.json"),
            summary: run.join("summary.png"),
            starts: run.join("starts"),
            proposals: run.join("proposals.json"),
        }
    }

    /// The optimiser state of the checkpoint at `step`. Named by step so
    /// that the previous checkpoint's stays whole until the new model has
    /// replaced the old one: model and optimiser state change together.
    pub fn optimizer_at(&self, step: u64) -> PathBuf {
        self.optimizer
            .with_file_name(format!("{OPTIMIZER_PREFIX}{step:09}{OPTIMIZER_SUFFIX}"))
    }

    /// Whether `name` is the file name of an optimiser state of this run
    /// folder ([`RunPaths::optimizer_at`] or the older single name).
    pub fn is_optimizer_name(name: &str) -> bool {
        name == "checkpoint.opt"
            || name
                .strip_prefix(OPTIMIZER_PREFIX)
                .and_then(|r| r.strip_suffix(OPTIMIZER_SUFFIX))
                .is_some_and(|d| !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit()))
    }

    /// The folder of start `i` (a run folder of its own).
    pub fn start(&self, i: u64) -> PathBuf {
        self.starts.join(i.to_string())
    }
}
