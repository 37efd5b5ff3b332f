//! Rigid transforms `x' = R x + t` in f64.

use glam::{DMat3, DMat4, DQuat, DVec3, DVec4};
use serde::{Deserialize, Serialize};

/// Why a matrix is not accepted as a rigid transform.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RigidError {
    /// Some entry is NaN or infinite.
    #[error("matrix contains a non-finite value at row {row}, column {col}")]
    NonFinite {
        /// Row of the first bad entry.
        row: usize,
        /// Column of the first bad entry.
        col: usize,
    },
    /// The bottom row is not `[0 0 0 1]`.
    #[error("bottom row is {0:?}, expected [0, 0, 0, 1]")]
    BadBottomRow([f64; 4]),
    /// The 3x3 block is not orthonormal with determinant +1.
    #[error(
        "rotation block is not orthonormal (max |R^T R - I| = {orthogonality:.2e}, det = {det:.4})"
    )]
    NotRotation {
        /// Largest deviation of `R^T R` from the identity.
        orthogonality: f64,
        /// Determinant of the block.
        det: f64,
    },
}

/// Tolerance on orthonormality of rotations read from files: files often hold
/// single-precision matrices, so a loose but still meaningful bound.
pub const ROTATION_TOLERANCE: f64 = 1e-4;

/// A rigid transform `x' = rotation * x + translation`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Rigid {
    /// Rotation matrix (orthonormal, det +1).
    pub rotation: DMat3,
    /// Translation.
    pub translation: DVec3,
}

impl Default for Rigid {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Rigid {
    /// The identity transform.
    pub const IDENTITY: Rigid = Rigid {
        rotation: DMat3::IDENTITY,
        translation: DVec3::ZERO,
    };

    /// Builds a transform from rotation and translation without checks.
    pub fn new(rotation: DMat3, translation: DVec3) -> Self {
        Self {
            rotation,
            translation,
        }
    }

    /// A pure translation.
    pub fn from_translation(t: DVec3) -> Self {
        Self::new(DMat3::IDENTITY, t)
    }

    /// URDF `<origin xyz rpy>`: rotation `Rz(yaw) Ry(pitch) Rx(roll)`.
    pub fn from_xyz_rpy(xyz: DVec3, rpy: DVec3) -> Self {
        let r = DMat3::from_rotation_z(rpy.z)
            * DMat3::from_rotation_y(rpy.y)
            * DMat3::from_rotation_x(rpy.x);
        Self::new(r, xyz)
    }

    /// Rotation by `angle` radians about the line through `point` with unit
    /// direction `axis`.
    pub fn rotation_about(axis: DVec3, point: DVec3, angle: f64) -> Self {
        let r = DMat3::from_axis_angle(axis.normalize(), angle);
        Self::new(r, point - r * point)
    }

    /// Validates a row-major 4x4 matrix and converts it.
    pub fn from_rows(m: [[f64; 4]; 4]) -> Result<Self, RigidError> {
        for (row, r) in m.iter().enumerate() {
            for (col, v) in r.iter().enumerate() {
                if !v.is_finite() {
                    return Err(RigidError::NonFinite { row, col });
                }
            }
        }
        let bottom = m[3];
        if (bottom[0].abs() + bottom[1].abs() + bottom[2].abs() + (bottom[3] - 1.0).abs()) > 1e-6 {
            return Err(RigidError::BadBottomRow(bottom));
        }
        let rotation = DMat3::from_cols(
            DVec3::new(m[0][0], m[1][0], m[2][0]),
            DVec3::new(m[0][1], m[1][1], m[2][1]),
            DVec3::new(m[0][2], m[1][2], m[2][2]),
        );
        check_rotation(&rotation)?;
        Ok(Self::new(rotation, DVec3::new(m[0][3], m[1][3], m[2][3])))
    }

    /// Row-major 4x4 matrix.
    pub fn to_rows(&self) -> [[f64; 4]; 4] {
        let r = self.rotation;
        let t = self.translation;
        [
            [r.x_axis.x, r.y_axis.x, r.z_axis.x, t.x],
            [r.x_axis.y, r.y_axis.y, r.z_axis.y, t.y],
            [r.x_axis.z, r.y_axis.z, r.z_axis.z, t.z],
            [0.0, 0.0, 0.0, 1.0],
        ]
    }

    /// As a glam 4x4 matrix.
    pub fn to_mat4(&self) -> DMat4 {
        DMat4::from_cols(
            self.rotation.x_axis.extend(0.0),
            self.rotation.y_axis.extend(0.0),
            self.rotation.z_axis.extend(0.0),
            DVec4::new(
                self.translation.x,
                self.translation.y,
                self.translation.z,
                1.0,
            ),
        )
    }

    /// Applies the transform to a point.
    pub fn transform_point(&self, p: DVec3) -> DVec3 {
        self.rotation * p + self.translation
    }

    /// Applies the rotation only.
    pub fn transform_vector(&self, v: DVec3) -> DVec3 {
        self.rotation * v
    }

    /// The inverse transform.
    pub fn inverse(&self) -> Self {
        let rt = self.rotation.transpose();
        Self::new(rt, -(rt * self.translation))
    }

    /// `self * other`: apply `other` first.
    pub fn compose(&self, other: &Rigid) -> Self {
        Self::new(
            self.rotation * other.rotation,
            self.rotation * other.translation + self.translation,
        )
    }

    /// Rotation as a unit quaternion.
    pub fn quaternion(&self) -> DQuat {
        DQuat::from_mat3(&self.rotation).normalize()
    }
}

impl std::ops::Mul for Rigid {
    type Output = Rigid;
    fn mul(self, rhs: Rigid) -> Rigid {
        self.compose(&rhs)
    }
}

/// Checks that `r` is a rotation within [`ROTATION_TOLERANCE`].
pub fn check_rotation(r: &DMat3) -> Result<(), RigidError> {
    let d = r.transpose() * *r - DMat3::IDENTITY;
    let orthogonality = d.to_cols_array().iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let det = r.determinant();
    if !(orthogonality <= ROTATION_TOLERANCE && (det - 1.0).abs() <= ROTATION_TOLERANCE * 3.0) {
        return Err(RigidError::NotRotation { orthogonality, det });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_round_trip() {
        let t = Rigid::from_xyz_rpy(DVec3::new(1.0, -2.0, 0.5), DVec3::new(0.3, -0.2, 1.1));
        let back = Rigid::from_rows(t.to_rows()).unwrap();
        assert!((back.rotation - t.rotation).abs_diff_eq(DMat3::ZERO, 1e-12));
        assert!(back.translation.abs_diff_eq(t.translation, 1e-12));
    }

    #[test]
    fn inverse_composes_to_identity() {
        let t = Rigid::from_xyz_rpy(DVec3::new(1.0, -2.0, 0.5), DVec3::new(0.3, -0.2, 1.1));
        let i = t * t.inverse();
        assert!(i.rotation.abs_diff_eq(DMat3::IDENTITY, 1e-12));
        assert!(i.translation.abs_diff_eq(DVec3::ZERO, 1e-12));
    }

    #[test]
    fn rejects_bad_matrices() {
        let mut m = Rigid::IDENTITY.to_rows();
        m[1][2] = f64::NAN;
        assert_eq!(
            Rigid::from_rows(m),
            Err(RigidError::NonFinite { row: 1, col: 2 })
        );
        let mut m = Rigid::IDENTITY.to_rows();
        m[0][0] = 2.0;
        assert!(matches!(
            Rigid::from_rows(m),
            Err(RigidError::NotRotation { .. })
        ));
        let mut m = Rigid::IDENTITY.to_rows();
        m[0][0] = -1.0; // reflection
        assert!(matches!(
            Rigid::from_rows(m),
            Err(RigidError::NotRotation { .. })
        ));
        let mut m = Rigid::IDENTITY.to_rows();
        m[3][0] = 0.5;
        assert!(matches!(
            Rigid::from_rows(m),
            Err(RigidError::BadBottomRow(_))
        ));
    }

    #[test]
    fn rotation_about_fixes_axis_points() {
        let axis = DVec3::new(0.0, 1.0, 0.0);
        let p = DVec3::new(0.3, 0.0, -0.1);
        let t = Rigid::rotation_about(axis, p, 0.7);
        let q = p + 2.5 * axis;
        assert!(t.transform_point(q).abs_diff_eq(q, 1e-12));
    }
}
