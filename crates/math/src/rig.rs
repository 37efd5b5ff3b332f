//! The paper's camera rig: 48 cameras on a hemisphere of radius 1 around the
//! origin (4 elevations from 10 to 60 degrees, 12 azimuths 30 degrees apart),
//! 640x480 with fx = fy = 605.70. The order matches the official data: ring by
//! ring from low elevation, within a ring azimuth 0, 30, ..., 330 degrees
//! measured from +x towards +y, z up.

use crate::camera::{Camera, Intrinsics};
use glam::DVec3;

/// Parameters of a hemispherical rig.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigSpec {
    /// Distance of every camera from the origin.
    pub radius: f64,
    /// Lowest elevation in degrees.
    pub min_elevation_deg: f64,
    /// Highest elevation in degrees.
    pub max_elevation_deg: f64,
    /// Number of elevation rings.
    pub rings: usize,
    /// Cameras per ring.
    pub per_ring: usize,
    /// Intrinsics at the rig's native resolution.
    pub intrinsics: Intrinsics,
}

impl RigSpec {
    /// The paper's rig at its native 640x480.
    pub const PAPER: RigSpec = RigSpec {
        radius: 1.0,
        min_elevation_deg: 10.0,
        max_elevation_deg: 60.0,
        rings: 4,
        per_ring: 12,
        intrinsics: Intrinsics {
            fx: 605.70,
            fy: 605.70,
            cx: 320.0,
            cy: 240.0,
            width: 640,
            height: 480,
        },
    };

    /// Cameras of this rig with intrinsics scaled to `width` x `height`.
    pub fn cameras(&self, width: u32, height: u32) -> Vec<Camera> {
        let k = self.intrinsics.scaled_to(width, height);
        let mut out = Vec::with_capacity(self.rings * self.per_ring);
        for ring in 0..self.rings {
            let el = if self.rings == 1 {
                self.min_elevation_deg
            } else {
                self.min_elevation_deg
                    + (self.max_elevation_deg - self.min_elevation_deg) * ring as f64
                        / (self.rings - 1) as f64
            }
            .to_radians();
            for i in 0..self.per_ring {
                let az = (360.0 * i as f64 / self.per_ring as f64).to_radians();
                let eye =
                    self.radius * DVec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
                out.push(Camera::look_at(k, eye, DVec3::ZERO, DVec3::Z));
            }
        }
        out
    }
}

/// Cameras in the paper's rig.
pub const PAPER_RIG_VIEWS: usize = 48;

/// The paper's 48 cameras at `width` x `height`.
pub fn paper_rig(width: u32, height: u32) -> Vec<Camera> {
    RigSpec::PAPER.cameras(width, height)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_official_camera_zero_and_thirteen() {
        let cams = paper_rig(160, 120);
        assert_eq!(cams.len(), PAPER_RIG_VIEWS);
        assert_eq!(cams.len(), 48);
        let r = cams[0].world_to_camera.rotation.transpose(); // rows as columns
        // Values read from the official sample's extrinsics/image_000.npy.
        assert!(r.x_axis.abs_diff_eq(DVec3::new(0.0, 1.0, 0.0), 1e-9));
        assert!(
            r.y_axis
                .abs_diff_eq(DVec3::new(0.173648, 0.0, -0.984808), 1e-6)
        );
        let c13 = cams[13].center();
        assert!(c13.abs_diff_eq(DVec3::new(0.774, 0.447, 0.449), 1e-3));
        assert!((cams[0].intrinsics.fx - 151.425).abs() < 1e-9);
    }
}
