//! What can go wrong, said in terms of the caller's input.

use std::path::PathBuf;

/// Why a geometry operation refused its input or could not finish.
#[derive(Debug, thiserror::Error)]
pub enum GeometryError {
    /// An input that must hold something is empty.
    #[error("{what} is empty")]
    Empty {
        /// Which input.
        what: &'static str,
    },
    /// A coordinate or value is NaN or infinite.
    #[error("{what} has a non-finite value at index {index}")]
    NonFinite {
        /// Which input.
        what: &'static str,
        /// Index of the first offending element.
        index: usize,
    },
    /// A triangle refers to a vertex the mesh does not have.
    #[error("triangle {triangle} refers to vertex {vertex}, but the mesh has {vertices} vertices")]
    BadIndex {
        /// Index of the triangle.
        triangle: usize,
        /// The out-of-range vertex index.
        vertex: u32,
        /// Number of vertices in the mesh.
        vertices: usize,
    },
    /// A depth map does not have one value per pixel of its camera.
    #[error(
        "depth map has {got} values, but its camera's image is {width}x{height} = {expected} pixels"
    )]
    DepthSize {
        /// Number of values given.
        got: usize,
        /// Image width of the camera.
        width: u32,
        /// Image height of the camera.
        height: u32,
        /// `width * height`.
        expected: usize,
    },
    /// A depth map holds a negative depth, which no camera can see.
    #[error("depth map has negative depth {value} at pixel ({x}, {y})")]
    NegativeDepth {
        /// Pixel column.
        x: u32,
        /// Pixel row.
        y: u32,
        /// The value found.
        value: f32,
    },
    /// A camera's intrinsics or pose cannot be used.
    #[error("invalid camera: {0}")]
    Camera(String),
    /// A voxel grid's origin, voxel size or size is unusable.
    #[error("invalid voxel grid: {0}")]
    Grid(String),
    /// A numeric parameter is out of its range.
    #[error("invalid parameter: {0}")]
    Parameter(String),
    /// A shape has no volume where one is needed (a flat hull, an open
    /// mesh).
    #[error("{0}")]
    Degenerate(String),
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
    /// A file is not a mesh in the format this crate reads.
    #[error("{}: {message}", path.display())]
    Format {
        /// The file concerned.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
}

/// Shorthand for results of this crate.
pub type Result<T> = std::result::Result<T, GeometryError>;
