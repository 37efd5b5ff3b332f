//! The similarity a reader applies to bring a capture (COLMAP's arbitrary
//! frame and scale) into the frame every fit assumes, and its inverse for
//! outputs.

use crate::Rigid;
use glam::{DMat3, DVec3};

/// The similarity a reader applied to a capture's coordinates:
/// `p_scene = scale * rotation * (p_capture - centre)`. Directions turn by
/// `rotation`, lengths (and prismatic joint values) scale by `scale`,
/// angles stay.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CaptureFrame {
    /// Scene units per capture unit.
    pub scale: f64,
    /// Rotation from capture to scene axes.
    pub rotation: DMat3,
    /// The capture point that becomes the scene origin.
    pub centre: DVec3,
}

impl CaptureFrame {
    /// A capture point in the scene frame.
    pub fn point_into(&self, p: DVec3) -> DVec3 {
        self.scale * (self.rotation * (p - self.centre))
    }

    /// A scene point in the capture frame.
    pub fn point_from(&self, p: DVec3) -> DVec3 {
        self.rotation.transpose() * (p / self.scale) + self.centre
    }

    /// A scene direction in the capture frame.
    pub fn direction_from(&self, d: DVec3) -> DVec3 {
        self.rotation.transpose() * d
    }

    /// A scene length (or prismatic value) in capture units.
    pub fn length_from(&self, v: f64) -> f64 {
        v / self.scale
    }

    /// A capture world-to-camera pose as a scene one. The camera frame is
    /// scaled with the scene, which leaves every projection as it was.
    pub fn pose_into(&self, w2c: &Rigid) -> Rigid {
        let r = w2c.rotation * self.rotation.transpose();
        let t = self.scale * (w2c.rotation * self.centre + w2c.translation);
        Rigid::new(r, t)
    }

    /// A scene world-to-camera pose as a capture one: the inverse of
    /// [`CaptureFrame::pose_into`].
    pub fn pose_from(&self, w2c: &Rigid) -> Rigid {
        let r = w2c.rotation * self.rotation;
        let t = w2c.translation / self.scale - r * self.centre;
        Rigid::new(r, t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_directions_and_poses_go_and_come_back() {
        let f = CaptureFrame {
            scale: 0.25,
            rotation: DMat3::from_rotation_x(0.7) * DMat3::from_rotation_z(-1.1),
            centre: DVec3::new(1.0, -2.0, 0.5),
        };
        let p = DVec3::new(0.3, 4.0, -1.0);
        assert!((f.point_from(f.point_into(p)) - p).length() < 1e-12);
        assert!((f.direction_from(f.rotation * DVec3::Y) - DVec3::Y).length() < 1e-12);
        assert_eq!(f.length_from(0.5), 2.0);
        let pose = Rigid::new(DMat3::from_rotation_z(0.3), DVec3::new(-0.2, 0.5, 1.5));
        let back = f.pose_into(&f.pose_from(&pose));
        assert!(
            (back.rotation - pose.rotation)
                .abs()
                .to_cols_array()
                .iter()
                .all(|d| *d < 1e-12)
        );
        assert!((back.translation - pose.translation).length() < 1e-12);
        // A camera sees a capture point where its scene pose sees the
        // scene point, a quarter as far away.
        let w2c = Rigid::new(DMat3::from_rotation_y(0.4), DVec3::new(0.1, 0.2, 3.0));
        let cam = w2c.transform_point(p);
        let scene = f.pose_into(&w2c).transform_point(f.point_into(p));
        assert!((scene - 0.25 * cam).length() < 1e-12);
    }
}
