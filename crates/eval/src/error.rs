//! What can go wrong in an evaluation, said in terms of the caller's input.

/// Why a metric could not be computed.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// The run could not be read, posed, rendered or meshed, or a file
    /// could not be read or written.
    #[error(transparent)]
    Run(#[from] screwsplat_run::RunError),
    /// The dataset has no ground truth to compare with.
    #[error("the dataset has no ground truth (joints and surface samples) to evaluate against")]
    NoGroundTruth,
    /// The dataset and the model disagree on the number of training
    /// configurations.
    #[error(
        "the dataset has {dataset} training configurations but the model was fitted to {model}: \
         it belongs to another dataset"
    )]
    ConfigCount {
        /// Training configurations of the dataset.
        dataset: usize,
        /// Configurations of the model.
        model: usize,
    },
    /// Ground truth or recovered joints are inconsistent with the rest.
    #[error("inconsistent joints: {0}")]
    Joints(String),
    /// An evaluation configuration cannot be placed between two training
    /// configurations.
    #[error(
        "evaluation configuration {name:?} is not the midpoint of two consecutive training \
         configurations (by its joint values or a name ending in <k>.5)"
    )]
    Unplaced {
        /// Name of the configuration.
        name: String,
    },
    /// An image does not have the size its camera says.
    #[error("{what} is {got_w}x{got_h}, but its camera is {want_w}x{want_h}")]
    ImageSize {
        /// Which image.
        what: String,
        /// Width found.
        got_w: u32,
        /// Height found.
        got_h: u32,
        /// Width of the camera.
        want_w: u32,
        /// Height of the camera.
        want_h: u32,
    },
    /// An option is out of range.
    #[error("invalid option: {0}")]
    Options(String),
}

impl From<screwsplat_model::ModelError> for EvalError {
    fn from(e: screwsplat_model::ModelError) -> Self {
        Self::Run(e.into())
    }
}

impl From<screwsplat_files::WriteError> for EvalError {
    fn from(e: screwsplat_files::WriteError) -> Self {
        Self::Run(e.into())
    }
}

impl From<screwsplat_render::RenderError> for EvalError {
    fn from(e: screwsplat_render::RenderError) -> Self {
        Self::Run(e.into())
    }
}

impl From<screwsplat_geometry::GeometryError> for EvalError {
    fn from(e: screwsplat_geometry::GeometryError) -> Self {
        Self::Run(e.into())
    }
}

/// Shorthand for results of this crate.
pub type Result<T> = std::result::Result<T, EvalError>;
