//! Fitting the ScrewSplat model to a dataset: Adam per parameter group,
//! 3DGS densification and pruning, the official schedule (re-initialisation,
//! screw pruning, fine-tuning), checkpoints, logs and reports.

#![warn(missing_docs)]

pub mod adam;
pub mod audit;
pub mod checkpoint;
pub mod config;
pub mod densify;
pub mod fit;
pub mod fold;
pub mod grads;
pub mod log;
pub mod optimizer_state;
pub mod profile;
pub mod propose;
pub mod report;
pub mod retype;
pub mod run;
pub mod schedule;
pub mod split;
pub mod step;

pub use config::{Preset, Schedule, Spawn, TrainConfig};
pub use fit::{StepInfo, TrainError, Trainer};
pub use run::{FitOptions, fit};
