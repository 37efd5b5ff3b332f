//! Geometry shared by every stage of screwsplat: rigid transforms, pinhole
//! cameras in the OpenCV convention, conversions from the OpenGL/Blender
//! convention used by nerfstudio files, and the paper's 48-camera rig.

#![warn(missing_docs)]

pub mod camera;
pub mod capture;
pub mod rig;
pub mod rigid;
pub mod screw;

pub use camera::{Camera, Intrinsics};
pub use capture::CaptureFrame;
pub use glam;
pub use rig::{RigSpec, paper_rig};
pub use rigid::{Rigid, RigidError};
pub use screw::{JointKind, Screw, ScrewJacobian};
