//! Evaluation of fitted ScrewSplat models by the paper's protocol (Section
//! 5.1, Appendix C.1), and the renders and meshes it is built on.
//!
//! - [`motion`]: axis angle and line distance, joint value errors, Hungarian
//!   matching of recovered to ground-truth joints;
//! - [`pose`]: a model posed at any joint values, whole or one part;
//! - [`view`]: colour, depth and part segmentation from any camera, and
//!   their PNG and raw files;
//! - [`mesh`]: meshes by depth fusion from the 48 rig cameras;
//! - [`report`]: the recovered joints of a fit, from `report.json` or the
//!   model;
//! - [`metrics`]: motion, geometry and appearance metrics, `metrics.json`
//!   and a row of the paper's Table 1.
//!
//! Bad input (a model whose tensors disagree, a dataset of another object,
//! non-finite values, unwritable paths) is reported as an [`EvalError`],
//! never a panic.

#![warn(missing_docs)]

pub mod error;
pub mod files;
pub mod mesh;
pub mod metrics;
pub mod motion;
pub mod pose;
pub mod report;
pub mod view;

pub use error::{EvalError, Result};
pub use files::write_atomic;
pub use mesh::{MeshOptions, PartMesh, mesh_gaussians, mesh_model, mesh_parts};
pub use metrics::{
    AppearanceMetrics, ConfigAppearance, ConfigGeometry, FitFacts, GeometryMetrics, JointMetrics,
    Metrics, MetricsOptions, MotionMetrics, evaluate, read_metrics, recognition_header,
    recognition_row, structure_correct, table_header, table_row, write_metrics,
};
pub use motion::{
    JointComparison, JointLine, JointMatch, axis_angle_deg, compare_joints, hungarian,
    line_distance, match_joints, value_error,
};
pub use pose::{Selection, config_values, midpoint_values, posed_gaussians};
pub use report::{RecoveredJoint, RunFacts, joints_from_model, read_report};
pub use view::{Pose, View, ViewFiles, read_depth_f32, render_gaussians, render_view};
