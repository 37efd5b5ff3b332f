//! Errors of the model's consistency checks.

use thiserror::Error;

/// Why a set of model parameters is inconsistent.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ModelError {
    /// A per-Gaussian tensor has the wrong number of entries.
    #[error("tensor `{tensor}` has {got} entries, expected {expected}")]
    LengthMismatch {
        /// Name of the tensor.
        tensor: &'static str,
        /// Entries expected.
        expected: usize,
        /// Entries found.
        got: usize,
    },
    /// A parameter is NaN or infinite.
    #[error("tensor `{tensor}` holds a non-finite value at entry {index}")]
    NonFinite {
        /// Name of the tensor.
        tensor: &'static str,
        /// First bad entry (Gaussian, screw or configuration index).
        index: usize,
    },
    /// A screw's raw direction is zero, so it defines no axis.
    #[error("screw {index} has a zero direction")]
    DegenerateScrew {
        /// The screw.
        index: usize,
    },
    /// The number of parts does not match the number of screws.
    #[error("{n_parts} parts per Gaussian need {expected} screws, found {got}")]
    PartCount {
        /// Parts per Gaussian.
        n_parts: usize,
        /// Screws expected (`n_parts - 1`).
        expected: usize,
        /// Screws found.
        got: usize,
    },
    /// The joint angles were made for other screw kinds.
    #[error("joint angles do not match the screws: {0}")]
    AngleMismatch(String),
    /// A threshold of the model is not a number in `[0, 1]`.
    #[error("threshold `{name}` is {value}, expected a number in [0, 1]")]
    InvalidThreshold {
        /// Which threshold.
        name: &'static str,
        /// Its value.
        value: f32,
    },
    /// The SH layout is invalid.
    #[error("invalid spherical harmonics: {0}")]
    InvalidSh(String),
    /// Plain Gaussians, or options for importing them, that do not fit
    /// together.
    #[error("invalid Gaussians: {0}")]
    InvalidSplats(String),
    /// PLY bytes that do not hold Gaussians or points (no file named yet:
    /// [`crate::splats::read_ply`] reports [`ModelError::Format`]).
    #[error("invalid PLY data: {0}")]
    Ply(String),
    /// A model file could not be read or written.
    #[error("{}: {message}", .path.display())]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// What kind of I/O failure it was.
        kind: std::io::ErrorKind,
        /// What was being done and why it failed.
        message: String,
    },
    /// A model file is not in the expected format.
    #[error("{}: {message}", .path.display())]
    Format {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// A model file holds, or would hold, inconsistent parameters.
    #[error("{}: {error}", .path.display())]
    InvalidModel {
        /// The file.
        path: std::path::PathBuf,
        /// The consistency check that failed (part of this message, so not
        /// reported again as a source).
        error: Box<ModelError>,
    },
}
