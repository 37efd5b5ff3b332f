//! Evaluation of fitted ScrewSplat models by the paper's protocol (Section
//! 5.1, Appendix C.1); the renders and meshes it is built on are the run
//! crate's (`screwsplat_run`).
//!
//! - [`motion`]: axis angle and line distance, joint value errors, Hungarian
//!   matching of recovered to ground-truth joints;
//! - [`metrics`]: motion, geometry and appearance metrics, `metrics.json`
//!   and a row of the paper's Table 1.
//!
//! Bad input (a model whose tensors disagree, a dataset of another object,
//! non-finite values, unwritable paths) is reported as an [`EvalError`],
//! never a panic.

#![warn(missing_docs)]

pub mod error;
pub mod metrics;
pub mod motion;

pub use error::{EvalError, Result};
pub use metrics::{
    AppearanceMetrics, ConfigAppearance, ConfigGeometry, FitFacts, GeometryMetrics, JointMetrics,
    Metrics, MetricsOptions, MotionMetrics, evaluate, read_metrics, recognition_header,
    recognition_row, structure_correct, table_header, table_row, write_metrics,
};
pub use motion::{
    JointComparison, JointLine, JointMatch, axis_angle_deg, compare_joints, hungarian,
    line_distance, match_joints, value_error,
};
