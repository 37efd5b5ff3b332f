//! Kinematics of the Franka Emika Panda, the arm of the paper's real-world
//! experiments: forward kinematics to the gripper's tool centre point (TCP)
//! and numerical inverse kinematics.
//!
//! Parameters are Franka's published ones (Franka Control Interface
//! documentation, "Robot and interface specifications"): the modified
//! (Craig) Denavit-Hartenberg table, with frame `i` reached from frame `i-1`
//! by `Rx(alpha_i) Tx(a_i) Rz(q_i) Tz(d_i)`, the flange 0.107 m along joint
//! 7's z axis, and the joint limits. The Franka Hand sits on the flange
//! rotated by -pi/4 about z, its TCP (between the fingertips) 0.1034 m
//! further along z, as in Franka's `franka_description` (`panda_hand`,
//! `panda_hand_tcp`).
//!
//! Hand calculation at `q = 0` (world = base), used as a test: frames 1 and
//! 2 sit at `z = 0.333`; frame 2 is `Rx(-pi/2)`, frame 3 `Rx(-pi/2) Rx(pi/2)
//! = I` at `z = 0.333 + 0.316 = 0.649`; frame 4 (`Rx(pi/2)`) moves 0.0825
//! along x to `(0.0825, 0, 0.649)`; frame 5 (`I`) moves -0.0825 along x and
//! 0.384 along z to `(0, 0, 1.033)`; frame 6 is `Rx(pi/2)`; frame 7 is
//! `Rx(pi)` and moves 0.088 along x to `(0.088, 0, 1.033)`; the flange is
//! 0.107 along frame 7's z (world -Z) at `(0.088, 0, 0.926)`, and the TCP a
//! further 0.1034 down at `(0.088, 0, 0.8226)`, with orientation
//! `Rx(pi) Rz(-pi/4)`: x = (1, 1, 0)/sqrt2, y = (1, -1, 0)/sqrt2, z = -Z.

use glam::{DMat3, DQuat, DVec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use screwsplat_math::{Rigid, RigidError, rigid::check_rotation};
use serde::{Deserialize, Serialize};
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};

/// Number of joints.
pub const DOF: usize = 7;

/// A joint configuration in radians.
pub type Joints = [f64; DOF];

/// One row of the modified Denavit-Hartenberg table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DhRow {
    /// Link length along the previous x axis (m).
    pub a: f64,
    /// Offset along the new z axis (m).
    pub d: f64,
    /// Twist about the previous x axis (rad).
    pub alpha: f64,
}

/// Franka's modified DH parameters for joints 1-7.
#[rustfmt::skip]
pub const DH: [DhRow; DOF] = [
    DhRow { a: 0.0,     d: 0.333, alpha: 0.0 },
    DhRow { a: 0.0,     d: 0.0,   alpha: -FRAC_PI_2 },
    DhRow { a: 0.0,     d: 0.316, alpha: FRAC_PI_2 },
    DhRow { a: 0.0825,  d: 0.0,   alpha: FRAC_PI_2 },
    DhRow { a: -0.0825, d: 0.384, alpha: -FRAC_PI_2 },
    DhRow { a: 0.0,     d: 0.0,   alpha: FRAC_PI_2 },
    DhRow { a: 0.088,   d: 0.0,   alpha: FRAC_PI_2 },
];

/// Flange offset along joint 7's z axis (m).
pub const FLANGE_D: f64 = 0.107;

/// TCP offset of the Franka Hand along the flange z axis (m).
pub const HAND_TCP_D: f64 = 0.1034;

/// Rotation of the Franka Hand about the flange z axis (rad).
pub const HAND_YAW: f64 = -FRAC_PI_4;

/// Joint limits `(min, max)` in radians, from Franka's specifications.
pub const JOINT_LIMITS: [(f64, f64); DOF] = [
    (-2.8973, 2.8973),
    (-1.7628, 1.7628),
    (-2.8973, 2.8973),
    (-3.0718, -0.0698),
    (-2.8973, 2.8973),
    (-0.0175, 3.7525),
    (-2.8973, 2.8973),
];

/// Franka's "ready" configuration: elbow up, hand pointing straight down
/// with its fingers along the base y axis.
pub const READY: Joints = [
    0.0,
    -FRAC_PI_4,
    0.0,
    -3.0 * FRAC_PI_4,
    0.0,
    FRAC_PI_2,
    FRAC_PI_4,
];

/// Why inverse kinematics gave no solution.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IkError {
    /// The target pose has NaN or infinite entries.
    #[error("target pose is not finite")]
    NonFiniteTarget,
    /// The target rotation is not a rotation matrix.
    #[error("target rotation is invalid: {0}")]
    BadRotation(RigidError),
    /// The seed configuration has a NaN or infinite angle.
    #[error("seed angle of joint {joint} is {value}; it must be finite")]
    NonFiniteSeed {
        /// The joint (1-7).
        joint: usize,
        /// Its value.
        value: f64,
    },
    /// An option is out of range.
    #[error("invalid option: {0}")]
    InvalidOption(String),
    /// The robot's base pose or joint limits are unusable.
    #[error("invalid robot: {0}")]
    InvalidRobot(String),
    /// No attempt reached the tolerances.
    #[error(
        "pose unreachable within tolerance after {attempts} attempts: best position error {position_error:.4} m, orientation error {orientation_error:.4} rad"
    )]
    Unreachable {
        /// Attempts made (the seed plus random restarts).
        attempts: usize,
        /// Position error of the best attempt (m).
        position_error: f64,
        /// Orientation error of the best attempt (rad).
        orientation_error: f64,
    },
}

/// Settings of [`Panda::ik`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IkOptions {
    /// Damped least-squares iterations per attempt (200).
    pub max_iterations: usize,
    /// Random restarts after the seeded attempt fails (10).
    pub restarts: usize,
    /// Accepted TCP position error in metres (1e-4).
    pub position_tolerance: f64,
    /// Accepted TCP orientation error in radians (1e-3).
    pub orientation_tolerance: f64,
    /// Fixes the restart configurations.
    pub seed: u64,
}

impl Default for IkOptions {
    fn default() -> Self {
        Self {
            max_iterations: 200,
            restarts: 10,
            position_tolerance: 1e-4,
            orientation_tolerance: 1e-3,
            seed: 0,
        }
    }
}

/// A solution of [`Panda::ik`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IkSolution {
    /// Joint angles, within the limits.
    pub joints: Joints,
    /// Remaining TCP position error (m).
    pub position_error: f64,
    /// Remaining TCP orientation error (rad).
    pub orientation_error: f64,
    /// Attempt that succeeded (0 = from the seed).
    pub attempt: usize,
    /// Iterations of that attempt.
    pub iterations: usize,
}

/// A Panda arm standing at `base` in the world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Panda {
    /// Pose of the robot's base (link 0) in the world.
    pub base: Rigid,
    /// Joint limits `(min, max)`, Franka's by default.
    pub limits: [(f64, f64); DOF],
}

impl Default for Panda {
    fn default() -> Self {
        Self::new(Rigid::IDENTITY)
    }
}

/// `Rx(alpha) Tx(a) Rz(q) Tz(d)`.
fn dh_transform(row: &DhRow, q: f64) -> Rigid {
    let rx = DMat3::from_rotation_x(row.alpha);
    let (s, c) = row.alpha.sin_cos();
    Rigid::new(
        rx * DMat3::from_rotation_z(q),
        DVec3::new(row.a, -s * row.d, c * row.d),
    )
}

/// TCP relative to joint 7's frame: flange, hand rotation, finger offset.
fn tcp_from_frame7() -> Rigid {
    Rigid::new(
        DMat3::from_rotation_z(HAND_YAW),
        DVec3::new(0.0, 0.0, FLANGE_D + HAND_TCP_D),
    )
}

impl Panda {
    /// A Panda at `base` with Franka's joint limits.
    pub fn new(base: Rigid) -> Self {
        Self {
            base,
            limits: JOINT_LIMITS,
        }
    }

    /// World poses of joint frames 1-7 (each joint turns about its frame's
    /// z axis) followed by the TCP.
    pub fn frames(&self, q: &Joints) -> [Rigid; DOF + 1] {
        let mut out = [Rigid::IDENTITY; DOF + 1];
        let mut t = self.base;
        for i in 0..DOF {
            t = t * dh_transform(&DH[i], q[i]);
            out[i] = t;
        }
        out[DOF] = t * tcp_from_frame7();
        out
    }

    /// World pose of the TCP. Limits are not checked here, so any
    /// configuration can be inspected; non-finite angles give a non-finite
    /// pose.
    pub fn fk(&self, q: &Joints) -> Rigid {
        self.frames(q)[DOF]
    }

    /// Geometric Jacobian of the TCP in the world frame: rows 0-2 linear,
    /// rows 3-5 angular velocity, one column per joint.
    pub fn jacobian(&self, q: &Joints) -> [[f64; DOF]; 6] {
        let f = self.frames(q);
        let p = f[DOF].translation;
        let mut j = [[0.0; DOF]; 6];
        for i in 0..DOF {
            let z = f[i].rotation.z_axis;
            let v = z.cross(p - f[i].translation);
            for (r, val) in [v.x, v.y, v.z, z.x, z.y, z.z].into_iter().enumerate() {
                j[r][i] = val;
            }
        }
        j
    }

    /// Whether every joint lies within its limits.
    pub fn within_limits(&self, q: &Joints) -> bool {
        q.iter()
            .zip(&self.limits)
            .all(|(v, (lo, hi))| *v >= *lo && *v <= *hi)
    }

    /// Clamps a configuration into the joint limits.
    pub fn clamp(&self, q: &Joints) -> Joints {
        // `max`/`min` rather than `f64::clamp`, which panics on inverted
        // limits; `ik` rejects those before relying on this.
        std::array::from_fn(|i| q[i].max(self.limits[i].0).min(self.limits[i].1))
    }

    /// Checks that the base pose is a finite rigid transform and every
    /// joint range is finite and non-empty.
    pub fn validate(&self) -> Result<(), IkError> {
        let b = &self.base;
        if !(b.rotation.is_finite() && b.translation.is_finite()) {
            return Err(IkError::InvalidRobot("base pose is not finite".into()));
        }
        check_rotation(&b.rotation)
            .map_err(|e| IkError::InvalidRobot(format!("base rotation: {e}")))?;
        for (i, &(lo, hi)) in self.limits.iter().enumerate() {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(IkError::InvalidRobot(format!(
                    "joint {} limits ({lo}, {hi}) must be finite with min < max",
                    i + 1
                )));
            }
        }
        Ok(())
    }

    /// Joint angles placing the TCP at the world pose `target`, by damped
    /// least squares (Levenberg-Marquardt with adaptive damping) on the 6-D
    /// pose error, projected onto the joint limits after every step, first
    /// from `seed` (clamped into the limits) and then from seeded random
    /// configurations. A pose no attempt reaches within the tolerances is an
    /// error, never a clipped result.
    pub fn ik(
        &self,
        target: &Rigid,
        seed: &Joints,
        options: &IkOptions,
    ) -> Result<IkSolution, IkError> {
        self.validate()?;
        let m = target.to_rows();
        if m.iter().flatten().any(|v| !v.is_finite()) {
            return Err(IkError::NonFiniteTarget);
        }
        check_rotation(&target.rotation).map_err(IkError::BadRotation)?;
        if let Some(i) = seed.iter().position(|v| !v.is_finite()) {
            return Err(IkError::NonFiniteSeed {
                joint: i + 1,
                value: seed[i],
            });
        }
        let tol_ok = |t: f64| t.is_finite() && t > 0.0;
        if !tol_ok(options.position_tolerance) || !tol_ok(options.orientation_tolerance) {
            return Err(IkError::InvalidOption(format!(
                "tolerances must be positive and finite, got {} m and {} rad",
                options.position_tolerance, options.orientation_tolerance
            )));
        }
        if options.max_iterations == 0 {
            return Err(IkError::InvalidOption(
                "max_iterations must be at least 1".into(),
            ));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
        let mut best: Option<(f64, f64, f64)> = None;
        for attempt in 0..=options.restarts {
            let start = if attempt == 0 {
                self.clamp(seed)
            } else {
                // Keep restarts off the limits, where the projected steps
                // make the slowest progress.
                std::array::from_fn(|i| {
                    let (lo, hi) = self.limits[i];
                    let m = 0.05 * (hi - lo);
                    rng.random_range(lo + m..=hi - m)
                })
            };
            let (q, iterations, pe, oe) = self.solve_from(target, start, options);
            if pe <= options.position_tolerance && oe <= options.orientation_tolerance {
                return Ok(IkSolution {
                    joints: q,
                    position_error: pe,
                    orientation_error: oe,
                    attempt,
                    iterations,
                });
            }
            let score = pe + oe;
            if best.is_none_or(|b| score < b.0) {
                best = Some((score, pe, oe));
            }
        }
        let (_, position_error, orientation_error) = best.unwrap_or((0.0, f64::NAN, f64::NAN));
        Err(IkError::Unreachable {
            attempts: options.restarts + 1,
            position_error,
            orientation_error,
        })
    }

    /// One damped least-squares descent; returns the configuration, the
    /// iterations used and its position and orientation errors.
    fn solve_from(
        &self,
        target: &Rigid,
        start: Joints,
        o: &IkOptions,
    ) -> (Joints, usize, f64, f64) {
        let mut q = start;
        let mut e = pose_error_vector(&self.fk(&q), target);
        let mut cost = norm2(&e);
        let mut lambda = 0.05;
        let mut it = 0;
        while it < o.max_iterations {
            let (pe, oe) = split_norms(&e);
            if pe <= o.position_tolerance && oe <= o.orientation_tolerance {
                break;
            }
            it += 1;
            let j = self.jacobian(&q);
            // Joints at a limit that the step would push further are frozen
            // and the step recomputed without them (a one-pass active set).
            let mut free = [true; DOF];
            let mut dq = dls_step(&j, &e, lambda, &free);
            for i in 0..DOF {
                let (lo, hi) = self.limits[i];
                if (q[i] <= lo && dq[i] < 0.0) || (q[i] >= hi && dq[i] > 0.0) {
                    free[i] = false;
                }
            }
            if free.iter().any(|f| !f) {
                dq = dls_step(&j, &e, lambda, &free);
            }
            let largest = dq.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            if largest > 0.4 {
                dq.iter_mut().for_each(|v| *v *= 0.4 / largest);
            }
            let trial = self.clamp(&std::array::from_fn(|i| q[i] + dq[i]));
            let e_trial = pose_error_vector(&self.fk(&trial), target);
            let c_trial = norm2(&e_trial);
            if c_trial < cost {
                q = trial;
                e = e_trial;
                cost = c_trial;
                lambda = (lambda * 0.5).max(1e-5);
            } else {
                lambda *= 4.0;
                if lambda > 1e2 {
                    // Stuck in a local minimum of the error: give up so a
                    // restart can try elsewhere.
                    break;
                }
            }
        }
        let (pe, oe) = split_norms(&e);
        (q, it, pe, oe)
    }
}

/// `dq = J^T (J J^T + lambda^2 I)^-1 e` over the free joints.
fn dls_step(j: &[[f64; DOF]; 6], e: &[f64; 6], lambda: f64, free: &[bool; DOF]) -> [f64; DOF] {
    let mut a = [0.0; 36];
    for r in 0..6 {
        for c in 0..6 {
            a[r * 6 + c] = (0..DOF)
                .filter(|&k| free[k])
                .map(|k| j[r][k] * j[c][k])
                .sum();
        }
        a[r * 6 + r] += lambda * lambda;
    }
    let mut y = *e;
    match crate::linalg::Cholesky::new(&a, 6) {
        Some(c) => c.solve(&mut y),
        None => return [0.0; DOF],
    }
    std::array::from_fn(|k| {
        if free[k] {
            (0..6).map(|r| j[r][k] * y[r]).sum()
        } else {
            0.0
        }
    })
}

fn norm2(e: &[f64; 6]) -> f64 {
    e.iter().map(|v| v * v).sum()
}

fn split_norms(e: &[f64; 6]) -> (f64, f64) {
    (
        (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt(),
        (e[3] * e[3] + e[4] * e[4] + e[5] * e[5]).sqrt(),
    )
}

/// The rotation vector of `r` (axis times angle, angle in `[0, pi]`).
pub fn rotation_vector(r: &DMat3) -> DVec3 {
    let q = DQuat::from_mat3(r).normalize();
    let q = if q.w < 0.0 { -q } else { q };
    let xyz = DVec3::new(q.x, q.y, q.z);
    let s = xyz.length();
    if s < 1e-15 {
        // Small angles: 2 asin(s) / s -> 2.
        return xyz * 2.0;
    }
    xyz * (2.0 * s.atan2(q.w) / s)
}

/// World-frame error from `current` to `target`: position difference, then
/// the rotation vector of `R_target R_current^T`.
fn pose_error_vector(current: &Rigid, target: &Rigid) -> [f64; 6] {
    let p = target.translation - current.translation;
    let w = rotation_vector(&(target.rotation * current.rotation.transpose()));
    [p.x, p.y, p.z, w.x, w.y, w.z]
}

/// Position (m) and orientation (rad) distance between two poses.
pub fn pose_distance(a: &Rigid, b: &Rigid) -> (f64, f64) {
    split_norms(&pose_error_vector(a, b))
}
