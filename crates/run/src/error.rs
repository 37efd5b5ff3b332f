//! What can go wrong with a fitted run, said in terms of the caller's input.

use std::path::PathBuf;

/// Why a run could not be read, posed, rendered or meshed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The model's tensors do not belong together or hold bad values.
    #[error("invalid model: {0}")]
    Model(String),
    /// The number of joint values does not match the model's screws.
    #[error("{got} joint values were given, but the model has {expected} screws")]
    ValueCount {
        /// Screws of the model.
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// A joint value is NaN or infinite.
    #[error("joint value {index} is not finite ({value})")]
    NonFiniteValue {
        /// Index of the screw.
        index: usize,
        /// The value given.
        value: f64,
    },
    /// A training configuration index beyond the model's.
    #[error("configuration {index} does not exist: the model has {count} configurations")]
    ConfigIndex {
        /// Index asked for.
        index: usize,
        /// Configurations of the model.
        count: usize,
    },
    /// A part index beyond the model's.
    #[error("part {part} does not exist: the model has {count} parts (base and one per screw)")]
    PartIndex {
        /// Part asked for.
        part: usize,
        /// Parts of the model.
        count: usize,
    },
    /// Nothing to mesh: no Gaussian of the selection is visible.
    #[error("{what} has no visible Gaussian to mesh")]
    NothingToMesh {
        /// The selection, in words.
        what: String,
    },
    /// An option is out of range.
    #[error("invalid option: {0}")]
    Options(String),
    /// The rasterizer refused its input.
    #[error("render failed: {0}")]
    Render(#[from] screwsplat_render::RenderError),
    /// Fusion, meshing, sampling or a Chamfer distance failed.
    #[error("geometry failed: {0}")]
    Geometry(#[from] screwsplat_geometry::GeometryError),
    /// Reading or writing a file failed.
    #[error("{}: {action}: {source}", path.display())]
    Io {
        /// The file concerned.
        path: PathBuf,
        /// What was being done.
        action: &'static str,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A file is not in the format expected.
    #[error("{}: {message}", path.display())]
    Format {
        /// The file concerned.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
}

impl From<screwsplat_files::WriteError> for RunError {
    fn from(e: screwsplat_files::WriteError) -> Self {
        RunError::Io {
            path: e.path,
            action: e.action,
            source: e.source,
        }
    }
}

impl From<screwsplat_model::ModelError> for RunError {
    fn from(e: screwsplat_model::ModelError) -> Self {
        Self::Model(e.to_string())
    }
}

/// Shorthand for results of this crate.
pub type Result<T> = std::result::Result<T, RunError>;
