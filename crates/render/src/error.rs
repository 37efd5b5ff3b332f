//! Errors reported by the rasterizer and the loss.

use thiserror::Error;

/// Why a render, a backward pass or a loss could not be computed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum RenderError {
    /// A per-Gaussian tensor has the wrong number of entries.
    #[error("tensor `{tensor}` has {got} entries, expected {expected}")]
    LengthMismatch {
        /// Name of the tensor.
        tensor: &'static str,
        /// Entries expected from the number of Gaussians.
        expected: usize,
        /// Entries found.
        got: usize,
    },
    /// A parameter is NaN or infinite.
    #[error("tensor `{tensor}` holds a non-finite value at Gaussian {index}")]
    NonFinite {
        /// Name of the tensor.
        tensor: &'static str,
        /// First Gaussian (not scalar) index with a bad value.
        index: usize,
    },
    /// A quaternion has (nearly) zero length, so it names no rotation.
    #[error("quaternion of Gaussian {index} has zero length")]
    ZeroQuaternion {
        /// Index of the Gaussian.
        index: usize,
    },
    /// An opacity multiplier is negative.
    #[error("opacity_scale of Gaussian {index} is negative ({value})")]
    NegativeOpacityScale {
        /// Index of the Gaussian.
        index: usize,
        /// The offending value.
        value: f32,
    },
    /// The spherical-harmonics layout is inconsistent.
    #[error("invalid spherical harmonics: {0}")]
    InvalidSh(String),
    /// A group label is not below the declared number of labels.
    #[error("label {label} of Gaussian {index} is not below the label count {count}")]
    LabelOutOfRange {
        /// Index of the Gaussian.
        index: usize,
        /// The label found.
        label: u16,
        /// Declared number of labels.
        count: usize,
    },
    /// The camera cannot be used (non-finite or degenerate intrinsics or pose).
    #[error("invalid camera: {0}")]
    InvalidCamera(String),
    /// The configuration is out of range.
    #[error("invalid raster configuration: {0}")]
    InvalidConfig(String),
    /// An image (or image gradient) has the wrong size.
    #[error("image `{name}` has {got} values, expected {expected}")]
    ImageSize {
        /// Which image.
        name: &'static str,
        /// Values expected (pixels times channels).
        expected: usize,
        /// Values found.
        got: usize,
    },
    /// A backward pass was given a forward state that belongs to other inputs.
    #[error("forward state does not match the inputs: {0}")]
    StateMismatch(String),
}
