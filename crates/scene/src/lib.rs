//! Articulated objects as ground truth: triangle meshes with materials,
//! links joined by fixed, revolute, prismatic or continuous joints, posing at
//! joint values, and area-weighted surface sampling per rigid part.
//!
//! Objects come from PartNet-Mobility style URDF + OBJ/MTL files
//! ([`urdf::load_urdf`]) or are built in ([`builtin::builtin`]).

#![warn(missing_docs)]

pub mod builtin;
pub mod mesh;
pub mod obj;
pub mod object;
pub mod procedural;
pub mod sample;
pub mod urdf;

pub use mesh::{Material, Mesh, Texture, Triangle};
pub use object::{ArticulatedObject, Joint, Link, Placement, UrdfJointType, WorldJoint};

/// Errors from loading or building an object.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// A file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A file was read but its content is wrong.
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong, and where in the file when known.
        message: String,
    },
    /// The object as a whole is inconsistent (bad joint graph, unknown name...).
    #[error("{0}")]
    Invalid(String),
}
