//! Pinhole cameras. Internally world-to-camera in the OpenCV convention
//! (x right, y down, z forward); pixel `(i, j)` covers `[i, i+1) x [j, j+1)`,
//! so its centre is at `(i + 0.5, j + 0.5)`.

use crate::rigid::{Rigid, RigidError};
use glam::{DMat3, DVec2, DVec3};
use serde::{Deserialize, Serialize};

/// Pinhole intrinsics with the image size they belong to.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Focal length in pixels along x.
    pub fx: f64,
    /// Focal length in pixels along y.
    pub fy: f64,
    /// Principal point x in pixels.
    pub cx: f64,
    /// Principal point y in pixels.
    pub cy: f64,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
}

impl Intrinsics {
    /// Checks that every value is finite and positive where it must be.
    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in [
            ("fx", self.fx),
            ("fy", self.fy),
            ("cx", self.cx),
            ("cy", self.cy),
        ] {
            if !v.is_finite() {
                return Err(format!("intrinsic {name} is not finite ({v})"));
            }
        }
        if self.fx <= 0.0 || self.fy <= 0.0 {
            return Err(format!(
                "focal lengths must be positive (fx = {}, fy = {})",
                self.fx, self.fy
            ));
        }
        if self.width == 0 || self.height == 0 {
            return Err(format!(
                "image size {}x{} is empty",
                self.width, self.height
            ));
        }
        Ok(())
    }

    /// Intrinsics for the same field of view at another resolution.
    pub fn scaled_to(&self, width: u32, height: u32) -> Self {
        let sx = width as f64 / self.width as f64;
        let sy = height as f64 / self.height as f64;
        Self {
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: self.cx * sx,
            cy: self.cy * sy,
            width,
            height,
        }
    }

    /// The 3x3 matrix `K`, row-major.
    pub fn matrix_rows(&self) -> [[f64; 3]; 3] {
        [
            [self.fx, 0.0, self.cx],
            [0.0, self.fy, self.cy],
            [0.0, 0.0, 1.0],
        ]
    }

    /// Reads a row-major 3x3 `K` (skew must be zero, last row `[0 0 1]`).
    pub fn from_matrix_rows(k: [[f64; 3]; 3], width: u32, height: u32) -> Result<Self, String> {
        if k.iter().flatten().any(|v| !v.is_finite()) {
            return Err("intrinsic matrix contains a non-finite value".into());
        }
        if k[0][1].abs() > 1e-9 || k[1][0].abs() > 1e-9 || k[2] != [0.0, 0.0, 1.0] {
            return Err(format!(
                "intrinsic matrix {k:?} is not a pinhole matrix [[fx,0,cx],[0,fy,cy],[0,0,1]]"
            ));
        }
        let i = Self {
            fx: k[0][0],
            fy: k[1][1],
            cx: k[0][2],
            cy: k[1][2],
            width,
            height,
        };
        i.validate()?;
        Ok(i)
    }

    /// Horizontal field of view in radians.
    pub fn fov_x(&self) -> f64 {
        2.0 * (0.5 * self.width as f64 / self.fx).atan()
    }
}

/// Flips y and z: converts between OpenCV and OpenGL camera axes.
const GL_FLIP: DMat3 = DMat3::from_cols(
    DVec3::new(1.0, 0.0, 0.0),
    DVec3::new(0.0, -1.0, 0.0),
    DVec3::new(0.0, 0.0, -1.0),
);

/// A pinhole camera: intrinsics and world-to-camera pose (OpenCV axes).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// Intrinsics and image size.
    pub intrinsics: Intrinsics,
    /// World-to-camera transform, OpenCV axes.
    pub world_to_camera: Rigid,
}

impl Camera {
    /// Builds a camera from intrinsics and a world-to-camera pose.
    pub fn new(intrinsics: Intrinsics, world_to_camera: Rigid) -> Self {
        Self {
            intrinsics,
            world_to_camera,
        }
    }

    /// A camera at `eye` looking at `target`, with `up` pointing up in the image.
    pub fn look_at(intrinsics: Intrinsics, eye: DVec3, target: DVec3, up: DVec3) -> Self {
        let z = (target - eye).normalize();
        let mut x = z.cross(up);
        if x.length_squared() < 1e-18 {
            // Looking along `up`: any perpendicular right vector will do.
            x = z.any_orthonormal_vector();
        }
        let x = x.normalize();
        let y = z.cross(x);
        // Rows of R are the camera axes in world coordinates.
        let r = DMat3::from_cols(x, y, z).transpose();
        Self::new(intrinsics, Rigid::new(r, -(r * eye)))
    }

    /// Camera centre in world coordinates.
    pub fn center(&self) -> DVec3 {
        self.world_to_camera.inverse().translation
    }

    /// Camera-to-world pose in the OpenCV convention.
    pub fn camera_to_world(&self) -> Rigid {
        self.world_to_camera.inverse()
    }

    /// Camera-to-world pose in the OpenGL/Blender convention (y up, z back),
    /// as nerfstudio's `transform_matrix` stores it.
    pub fn to_opengl_c2w(&self) -> Rigid {
        let c2w = self.camera_to_world();
        Rigid::new(c2w.rotation * GL_FLIP, c2w.translation)
    }

    /// Builds a camera from a row-major OpenGL camera-to-world matrix.
    pub fn from_opengl_c2w(intrinsics: Intrinsics, m: [[f64; 4]; 4]) -> Result<Self, RigidError> {
        let c2w_gl = Rigid::from_rows(m)?;
        let c2w = Rigid::new(c2w_gl.rotation * GL_FLIP, c2w_gl.translation);
        Ok(Self::new(intrinsics, c2w.inverse()))
    }

    /// Point in camera coordinates.
    pub fn to_camera(&self, p: DVec3) -> DVec3 {
        self.world_to_camera.transform_point(p)
    }

    /// Projects a world point to continuous pixel coordinates and depth, or
    /// `None` when it is not in front of the camera.
    pub fn project(&self, p: DVec3) -> Option<(DVec2, f64)> {
        let c = self.to_camera(p);
        if c.z <= 1e-9 {
            return None;
        }
        let k = &self.intrinsics;
        Some((
            DVec2::new(k.fx * c.x / c.z + k.cx, k.fy * c.y / c.z + k.cy),
            c.z,
        ))
    }

    /// Integer pixel containing a world point, if it lies inside the image.
    pub fn project_to_pixel(&self, p: DVec3) -> Option<(u32, u32)> {
        let (uv, _) = self.project(p)?;
        let k = &self.intrinsics;
        if uv.x < 0.0 || uv.y < 0.0 || uv.x >= k.width as f64 || uv.y >= k.height as f64 {
            return None;
        }
        Some((uv.x as u32, uv.y as u32))
    }

    /// World-space ray direction (unit) through continuous pixel coordinates.
    pub fn ray_direction(&self, uv: DVec2) -> DVec3 {
        let k = &self.intrinsics;
        let d = DVec3::new((uv.x - k.cx) / k.fx, (uv.y - k.cy) / k.fy, 1.0);
        (self.world_to_camera.rotation.transpose() * d).normalize()
    }

    /// The same camera at another resolution.
    pub fn scaled_to(&self, width: u32, height: u32) -> Self {
        Self::new(
            self.intrinsics.scaled_to(width, height),
            self.world_to_camera,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn k() -> Intrinsics {
        Intrinsics {
            fx: 100.0,
            fy: 100.0,
            cx: 32.0,
            cy: 24.0,
            width: 64,
            height: 48,
        }
    }

    #[test]
    fn look_at_projects_target_to_principal_point() {
        let cam = Camera::look_at(k(), DVec3::new(1.0, 0.5, 0.7), DVec3::ZERO, DVec3::Z);
        let (uv, d) = cam.project(DVec3::ZERO).unwrap();
        assert!((uv - DVec2::new(32.0, 24.0)).length() < 1e-9);
        assert!((d - DVec3::new(1.0, 0.5, 0.7).length()).abs() < 1e-9);
        // World up appears above the centre: smaller v.
        let (up, _) = cam.project(DVec3::new(0.0, 0.0, 0.1)).unwrap();
        assert!(up.y < 24.0);
    }

    #[test]
    fn opengl_round_trip() {
        let cam = Camera::look_at(k(), DVec3::new(-0.3, 0.9, 0.4), DVec3::ZERO, DVec3::Z);
        let gl = cam.to_opengl_c2w();
        let back = Camera::from_opengl_c2w(k(), gl.to_rows()).unwrap();
        assert!(
            back.world_to_camera
                .rotation
                .abs_diff_eq(cam.world_to_camera.rotation, 1e-12)
        );
        assert!(
            back.world_to_camera
                .translation
                .abs_diff_eq(cam.world_to_camera.translation, 1e-12)
        );
        // OpenGL cameras look down -z.
        let fwd = gl.rotation * DVec3::new(0.0, 0.0, -1.0);
        assert!(fwd.dot(-cam.center().normalize()) > 0.999);
    }

    #[test]
    fn ray_through_projection_hits_point() {
        let cam = Camera::look_at(k(), DVec3::new(1.0, 0.2, 0.3), DVec3::ZERO, DVec3::Z);
        let p = DVec3::new(0.05, -0.1, 0.02);
        let (uv, depth) = cam.project(p).unwrap();
        let dir = cam.ray_direction(uv);
        let c = cam.center();
        let t = (p - c).length();
        assert!((c + dir * t - p).length() < 1e-9);
        assert!(depth > 0.0);
    }

    #[test]
    fn rejects_skewed_intrinsics() {
        let mut m = k().matrix_rows();
        m[0][1] = 0.5;
        assert!(Intrinsics::from_matrix_rows(m, 64, 48).is_err());
        assert!(Intrinsics::from_matrix_rows(k().matrix_rows(), 64, 48).is_ok());
    }
}
