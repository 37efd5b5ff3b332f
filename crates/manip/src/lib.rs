//! Using a recovered articulated-object model for manipulation (paper
//! Section 4.2 and Appendix B.3): Bayesian optimisation of joint values
//! against an image objective, kinematics of the Franka Emika Panda, the
//! affordance point of a moving part, and the gripper trajectory that moves
//! the part along its screw.

#![warn(missing_docs)]

pub mod affordance;
pub mod bo;
mod linalg;
mod nelder_mead;
pub mod panda;
pub mod trajectory;

pub use affordance::{Affordance, AffordanceError, affordance};
pub use bo::{
    BoError, BoOptions, BoResult, Evaluation, GaussianProcess, GpHyperparameters, InitialDesign,
    minimize,
};
pub use panda::{IkError, IkOptions, IkSolution, Joints, Panda};
pub use trajectory::{
    Trajectory, TrajectoryError, TrajectoryOptions, Waypoint, plan, plan_for_part, tip_path,
};
