//! The crate's error type.

use std::fmt;
use std::path::PathBuf;

/// Where the user gets the weights [`crate::ClipModel::load`] expects.
pub const WEIGHTS_HINT: &str = "download model.safetensors from the Hugging Face repository \
                                openai/clip-vit-base-patch32 and pass the path of that file";

/// A tensor whose shape in the weight file differs from the one the model needs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ShapeMismatch {
    /// The tensor's name in the weight file.
    pub name: String,
    /// The shape the configuration asks for.
    pub expected: Vec<usize>,
    /// The shape stored in the file.
    pub found: Vec<usize>,
}

impl fmt::Display for ShapeMismatch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} (expected {:?}, found {:?})",
            self.name, self.expected, self.found
        )
    }
}

/// Everything that can go wrong while loading CLIP or embedding inputs.
#[derive(Debug, thiserror::Error)]
pub enum ClipError {
    /// The weight file does not exist.
    #[error("CLIP weights not found at {}: {WEIGHTS_HINT}", path.display())]
    WeightsNotFound {
        /// The path that was tried.
        path: PathBuf,
    },
    /// The weight file exists but could not be read.
    #[error("cannot read CLIP weights {}: {source}", path.display())]
    Io {
        /// The weight file.
        path: PathBuf,
        /// The underlying failure.
        source: std::io::Error,
    },
    /// The file is not a readable safetensors file.
    #[error("{} is not a valid safetensors file: {source}", path.display())]
    InvalidWeights {
        /// The weight file.
        path: PathBuf,
        /// The parser's complaint.
        source: candle_core::Error,
    },
    /// Tensors the model needs are absent from the weight file.
    ///
    /// Reported before the model is built, because some loading paths would
    /// otherwise fill an absent tensor with random values without a word.
    #[error(
        "CLIP weights {} lack {} tensor(s) the model needs: {} ({WEIGHTS_HINT})",
        path.display(),
        missing.len(),
        abbreviate(missing)
    )]
    MissingTensors {
        /// The weight file.
        path: PathBuf,
        /// Every absent tensor name, sorted.
        missing: Vec<String>,
    },
    /// Tensors are present with shapes other than the configuration's.
    #[error(
        "CLIP weights {} do not match the configuration: {}",
        path.display(),
        abbreviate(mismatches)
    )]
    ShapeMismatch {
        /// The weight file.
        path: PathBuf,
        /// Every tensor whose shape differs, sorted by name.
        mismatches: Vec<ShapeMismatch>,
    },
    /// The configuration cannot describe a working model.
    #[error("invalid CLIP configuration: {0}")]
    Config(String),
    /// An image input is malformed (empty, or its buffer length disagrees with its size).
    #[error("invalid image: {0}")]
    Image(String),
    /// A failure inside the tensor library.
    #[error(transparent)]
    Tensor(#[from] candle_core::Error),
}

/// Lists the first few items and counts the rest, so a file of the wrong
/// model does not produce a message hundreds of names long.
fn abbreviate<T: fmt::Display>(items: &[T]) -> String {
    const SHOWN: usize = 8;
    let mut text = items
        .iter()
        .take(SHOWN)
        .map(ToString::to_string)
        .collect::<Vec<_>>()
        .join(", ");
    if items.len() > SHOWN {
        text.push_str(&format!(" and {} more", items.len() - SHOWN));
    }
    text
}
