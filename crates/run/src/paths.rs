//! The files of a run folder, named in one place.

use std::path::{Path, PathBuf};

/// Files of a run folder.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunPaths {
    /// The final model.
    pub model: PathBuf,
    /// The latest checkpoint of the model.
    pub checkpoint: PathBuf,
    /// The optimiser state of that checkpoint.
    pub optimizer: PathBuf,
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
}

impl RunPaths {
    /// The files of the run folder `run`.
    pub fn new(run: &Path) -> Self {
        Self {
            model: run.join("model.ssm"),
            checkpoint: run.join("checkpoint.ssm"),
            optimizer: run.join("checkpoint.opt"),
            report: run.join("report.json"),
            log: run.join("train_log.jsonl"),
            curves: run.join("curves.png"),
            config: run.join("config.json"),
            metrics: run.join("metrics.json"),
            summary: run.join("summary.png"),
            starts: run.join("starts"),
        }
    }

    /// The folder of start `i` (a run folder of its own).
    pub fn start(&self, i: u64) -> PathBuf {
        self.starts.join(i.to_string())
    }
}
