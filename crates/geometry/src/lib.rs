//! Geometry of fitted and ground-truth objects: meshes, surface samples and
//! the geometric metrics of the evaluation protocol.
//!
//! The protocol turns a model into points comparable with ground truth:
//!
//! 1. render depth maps of the model from the 48 rig cameras;
//! 2. fuse them into a [`Tsdf`] on the grid [`TsdfGrid::for_bounds`] makes
//!    from the model's bounding box (box enlarged by 10 %, voxel = smallest
//!    side / 64, truncation 4 voxels);
//! 3. extract the zero level set with [`marching_cubes()`]
//!    ([`Tsdf::extract_mesh`]), a [`Mesh`] with shared vertices;
//! 4. draw 2048 points from it with [`sample_surface`];
//! 5. compare them with ground-truth samples by the bidirectional
//!    Chamfer-L2 distance [`chamfer_l2`]: the mean squared nearest-neighbour
//!    distance from each set to the other, summed over both directions, in
//!    scene units squared.
//!
//! Meshes can be written as PLY or OBJ for inspection. Bad input (empty
//! sets, NaNs, depth maps whose size does not match their camera) is
//! reported as a [`GeometryError`], never a panic.

#![warn(missing_docs)]

pub mod chamfer;
pub mod error;
pub mod marching_cubes;
pub mod mesh;
pub mod point;
pub mod register;
pub mod sample;
pub mod simplify;
pub mod tsdf;

pub use chamfer::{Chamfer, chamfer, chamfer_l2, nearest_squared};
pub use error::{GeometryError, Result};
pub use marching_cubes::marching_cubes;
pub use mesh::Mesh;
pub use point::{Point3, bounds_of};
pub use register::{Registration, register};
pub use sample::sample_surface;
pub use simplify::{MassProperties, convex_hull, mass_properties, simplify};
pub use tsdf::{DepthView, MAX_VOXELS, Tsdf, TsdfGrid};
