//! Gripper trajectories along a recovered screw (paper Appendix B.3).
//!
//! The tip (the gripper's TCP) follows the affordance point as the part moves
//! by the screw from joint value `from - offset` to `to`, in `N` evenly
//! spaced joint values. The approach offset is in joint units (radians for a
//! revolute screw, metres for a prismatic one) and is taken against the
//! direction of motion, `from - offset * sign(to - from)`: the first
//! waypoint is a pre-contact point where the surface would be had the part
//! moved that much the other way, so the gripper arrives clear of the part
//! and meets it at `from`. When `from == to` there is no direction and no
//! offset is applied.
//!
//! The gripper keeps one orientation throughout: its z axis points straight
//! down (world -Z) and its x axis is the world x axis turned by `gripper_yaw`
//! about world z, i.e. `R = Rz(yaw) Rx(pi)`. With the base unrotated and
//! `yaw = 0` this is the hand orientation of Franka's ready pose.
//!
//! Inverse kinematics solves every waypoint, the first from the options'
//! initial configuration, each later one warm-started from the previous
//! solution so the joint trajectory stays on one branch.
//!
//! Points, screw and robot base share one world frame.

use crate::affordance::{self, AffordanceError};
use crate::panda::{IkError, IkOptions, Joints, Panda, READY};
use glam::{DMat3, DVec3};
use screwsplat_math::{JointKind, Rigid, Screw};
use serde::{Deserialize, Serialize};

/// Default approach offset for revolute screws (rad).
pub const DEFAULT_REVOLUTE_APPROACH: f64 = 0.1;

/// Default approach offset for prismatic screws (m).
pub const DEFAULT_PRISMATIC_APPROACH: f64 = 0.03;

/// Settings of [`plan`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryOptions {
    /// Number of waypoints, both ends included (20).
    pub waypoints: usize,
    /// Approach offset in joint units; `None` takes
    /// [`DEFAULT_REVOLUTE_APPROACH`] or [`DEFAULT_PRISMATIC_APPROACH`].
    pub approach_offset: Option<f64>,
    /// Joint value of the part at which the affordance point was measured
    /// (0: the model's Gaussians sit at joint value 0).
    pub reference_value: f64,
    /// Gripper yaw about world z (rad, 0).
    pub gripper_yaw: f64,
    /// Configuration the first waypoint's inverse kinematics starts from.
    pub initial_joints: Joints,
    /// Inverse-kinematics settings for every waypoint.
    pub ik: IkOptions,
}

impl Default for TrajectoryOptions {
    fn default() -> Self {
        Self {
            waypoints: 20,
            approach_offset: None,
            reference_value: 0.0,
            gripper_yaw: 0.0,
            initial_joints: READY,
            ik: IkOptions::default(),
        }
    }
}

/// One waypoint of a planned trajectory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Waypoint {
    /// Joint value of the part this waypoint corresponds to.
    pub screw_value: f64,
    /// Tip position in the world (m).
    pub tip: [f64; 3],
    /// Gripper (TCP) pose in the world, row-major 4x4.
    pub gripper: [[f64; 4]; 4],
    /// Robot joint angles (rad).
    pub joints: Joints,
}

/// A joint trajectory for the robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// Waypoints from the approach point to the goal.
    pub waypoints: Vec<Waypoint>,
}

impl Trajectory {
    /// Largest change of any robot joint between consecutive waypoints
    /// (rad); a large value flags a jump between IK branches.
    pub fn max_joint_step(&self) -> f64 {
        self.waypoints
            .windows(2)
            .flat_map(|w| (0..7).map(move |i| (w[1].joints[i] - w[0].joints[i]).abs()))
            .fold(0.0, f64::max)
    }
}

/// Why no trajectory was planned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrajectoryError {
    /// An input or option is out of range.
    #[error("invalid input: {0}")]
    InvalidInput(String),
    /// The affordance point could not be computed.
    #[error("affordance point: {0}")]
    Affordance(#[from] AffordanceError),
    /// Inverse kinematics rejected a waypoint's input (for example a tip
    /// so far away that its pose overflowed).
    #[error("waypoint {index}: {error}")]
    Ik {
        /// Index of the waypoint.
        index: usize,
        /// What inverse kinematics rejected.
        error: IkError,
    },
    /// Some waypoints have no inverse-kinematics solution.
    #[error(
        "{} of {total} waypoints unreachable (indices {indices:?}); first at index {first} with tip {tip:?}: {error}",
        indices.len()
    )]
    Unreachable {
        /// Indices of every unreachable waypoint.
        indices: Vec<usize>,
        /// Number of waypoints planned.
        total: usize,
        /// Index of the first unreachable waypoint.
        first: usize,
        /// Its tip position.
        tip: [f64; 3],
        /// Why inverse kinematics failed there.
        error: IkError,
    },
}

/// The fixed downward gripper orientation `Rz(yaw) Rx(pi)`.
pub fn gripper_orientation(yaw: f64) -> DMat3 {
    DMat3::from_rotation_z(yaw) * DMat3::from_rotation_x(std::f64::consts::PI)
}

/// Joint values and tip positions of the path: the affordance point
/// `affordance` (measured at `options.reference_value`) carried by `screw`
/// from `from - offset` to `to`; see the module notes.
pub fn tip_path(
    screw: &Screw,
    affordance: DVec3,
    from: f64,
    to: f64,
    options: &TrajectoryOptions,
) -> Result<Vec<(f64, DVec3)>, TrajectoryError> {
    let s = affordance::valid_screw(screw).map_err(TrajectoryError::InvalidInput)?;
    let bad = |m: String| Err(TrajectoryError::InvalidInput(m));
    if !affordance.is_finite() {
        return bad(format!("affordance point {affordance:?} is not finite"));
    }
    if !(from.is_finite() && to.is_finite() && options.reference_value.is_finite()) {
        return bad(format!(
            "joint values must be finite: from {from}, to {to}, reference {}",
            options.reference_value
        ));
    }
    if options.waypoints < 2 {
        return bad(format!(
            "need at least 2 waypoints, got {}",
            options.waypoints
        ));
    }
    let offset = options.approach_offset.unwrap_or(match s.kind {
        JointKind::Revolute => DEFAULT_REVOLUTE_APPROACH,
        JointKind::Prismatic => DEFAULT_PRISMATIC_APPROACH,
    });
    if !(offset.is_finite() && offset >= 0.0) {
        return bad(format!(
            "approach offset must be finite and non-negative, got {offset}"
        ));
    }
    let dir = if to > from {
        1.0
    } else if to < from {
        -1.0
    } else {
        0.0
    };
    let start = from - offset * dir;
    let n = options.waypoints;
    Ok((0..n)
        .map(|k| {
            let t = k as f64 / (n - 1) as f64;
            // The last value is `to` exactly, not up to rounding.
            let value = if k + 1 == n {
                to
            } else {
                start + (to - start) * t
            };
            let tip = s
                .exp(value - options.reference_value)
                .transform_point(affordance);
            (value, tip)
        })
        .collect())
}

/// Plans the robot's joint trajectory moving the part from joint value
/// `from` to `to` through the affordance point `affordance`.
pub fn plan(
    robot: &Panda,
    screw: &Screw,
    affordance: DVec3,
    from: f64,
    to: f64,
    options: &TrajectoryOptions,
) -> Result<Trajectory, TrajectoryError> {
    let path = tip_path(screw, affordance, from, to, options)?;
    if !options.gripper_yaw.is_finite() {
        return Err(TrajectoryError::InvalidInput(format!(
            "gripper yaw {} is not finite",
            options.gripper_yaw
        )));
    }
    if options.initial_joints.iter().any(|v| !v.is_finite()) {
        return Err(TrajectoryError::InvalidInput(format!(
            "initial joints {:?} are not finite",
            options.initial_joints
        )));
    }
    let rotation = gripper_orientation(options.gripper_yaw);
    let mut warm = options.initial_joints;
    let mut waypoints = Vec::with_capacity(path.len());
    let mut failed: Vec<(usize, [f64; 3], IkError)> = Vec::new();
    for (k, (value, tip)) in path.iter().enumerate() {
        let pose = Rigid::new(rotation, *tip);
        match robot.ik(&pose, &warm, &options.ik) {
            Ok(sol) => {
                warm = sol.joints;
                waypoints.push(Waypoint {
                    screw_value: *value,
                    tip: tip.to_array(),
                    gripper: pose.to_rows(),
                    joints: sol.joints,
                });
            }
            Err(e @ IkError::Unreachable { .. }) => failed.push((k, tip.to_array(), e)),
            Err(error) => return Err(TrajectoryError::Ik { index: k, error }),
        }
    }
    if let Some((first, tip, error)) = failed.first().cloned() {
        return Err(TrajectoryError::Unreachable {
            indices: failed.iter().map(|f| f.0).collect(),
            total: path.len(),
            first,
            tip,
            error,
        });
    }
    Ok(Trajectory { waypoints })
}

/// Computes the affordance point of a part (Gaussian centres `points` at
/// `options.reference_value`) for the robot's base position, then [`plan`]s.
pub fn plan_for_part(
    robot: &Panda,
    points: &[DVec3],
    screw: &Screw,
    from: f64,
    to: f64,
    options: &TrajectoryOptions,
) -> Result<Trajectory, TrajectoryError> {
    let a = affordance::affordance(points, screw, robot.base.translation)?;
    plan(robot, screw, a.point, from, to, options)
}
