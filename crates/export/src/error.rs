//! What can go wrong in an export, said in terms of the caller's input.

use std::path::PathBuf;

/// Why an export or an import failed.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// Reading, writing or creating a file or folder failed.
    #[error("{}: {action}: {source}", path.display())]
    Io {
        /// The file or folder concerned.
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
        /// What is wrong with it, and where.
        message: String,
    },
    /// The model's tensors do not belong together or hold bad values, or
    /// one of its files could not be written.
    #[error("{}", model_message(.0))]
    Model(screwsplat_model::ModelError),
    /// A recovered joint does not fit the model it is exported with.
    #[error("recovered joint {index} (screw {screw}): {message}")]
    Joint {
        /// Position of the joint in the list given.
        index: usize,
        /// Screw the joint claims to be.
        screw: usize,
        /// What is wrong with it.
        message: String,
    },
    /// An option or argument is out of range.
    #[error("invalid option: {0}")]
    Options(String),
    /// Posing, rendering, meshing or an atomic write failed.
    #[error(transparent)]
    Run(#[from] screwsplat_run::RunError),
    /// An image or animation could not be encoded.
    #[error("cannot encode {what}: {message}")]
    Encode {
        /// What was being encoded.
        what: &'static str,
        /// The encoder's complaint.
        message: String,
    },
}

impl From<screwsplat_model::ModelError> for ExportError {
    fn from(e: screwsplat_model::ModelError) -> Self {
        Self::Model(e)
    }
}

/// A model error, said as invalid model unless it names its own file.
fn model_message(e: &screwsplat_model::ModelError) -> String {
    use screwsplat_model::ModelError as M;
    match e {
        M::Io { .. } | M::Format { .. } | M::InvalidModel { .. } => e.to_string(),
        _ => format!("invalid model: {e}"),
    }
}

impl From<screwsplat_files::WriteError> for ExportError {
    fn from(e: screwsplat_files::WriteError) -> Self {
        Self::Run(e.into())
    }
}

impl From<screwsplat_geometry::GeometryError> for ExportError {
    fn from(e: screwsplat_geometry::GeometryError) -> Self {
        Self::Run(screwsplat_run::RunError::Geometry(e))
    }
}

/// Shorthand for results of this crate.
pub type Result<T> = std::result::Result<T, ExportError>;

/// Creates `dir` and its parents, saying which folder could not be made.
pub(crate) fn create_dir(dir: &std::path::Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|source| ExportError::Io {
        path: dir.to_path_buf(),
        action: "cannot create the output folder",
        source,
    })
}
