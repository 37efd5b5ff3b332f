//! Analytic shapes, ray-cast into depth maps, and exact samples of them.

use glam::{DMat3, DVec2, DVec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use screwsplat_math::Camera;

/// A shape that rays can hit.
pub trait Shape: Sync {
    /// Ray parameter of the first hit of `origin + t * dir` (`dir` unit)
    /// with `t > 0`.
    fn hit(&self, origin: DVec3, dir: DVec3) -> Option<f64>;
    /// Outward unit normal at surface point `p`.
    fn normal(&self, p: DVec3) -> DVec3;
}

/// Points of `samples` that some camera sees unobstructed within
/// `max_angle` radians of the surface normal: the part a fusion of those
/// views can be expected to recover.
pub fn well_seen(
    shape: &dyn Shape,
    samples: &[DVec3],
    cameras: &[Camera],
    max_angle: f64,
) -> Vec<DVec3> {
    samples
        .iter()
        .copied()
        .filter(|&p| {
            cameras.iter().any(|c| {
                let o = c.center();
                let to_p = p - o;
                let d = to_p.normalize();
                (-d).dot(shape.normal(p)) > max_angle.cos()
                    && shape
                        .hit(o, d)
                        .is_some_and(|t| (t - to_p.length()).abs() < 1e-9)
            })
        })
        .collect()
}

/// A sphere centred at the origin.
pub struct Sphere {
    pub radius: f64,
}

impl Shape for Sphere {
    fn hit(&self, o: DVec3, d: DVec3) -> Option<f64> {
        let b = o.dot(d);
        let disc = b * b - (o.length_squared() - self.radius * self.radius);
        if disc < 0.0 {
            return None;
        }
        let t = -b - disc.sqrt();
        (t > 0.0).then_some(t)
    }

    fn normal(&self, p: DVec3) -> DVec3 {
        p.normalize()
    }
}

impl Sphere {
    /// `n` exactly uniform points on the sphere.
    pub fn samples(&self, n: usize, seed: u64) -> Vec<DVec3> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                let z: f64 = rng.random_range(-1.0..1.0);
                let phi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                let s = (1.0 - z * z).sqrt();
                self.radius * DVec3::new(s * phi.cos(), s * phi.sin(), z)
            })
            .collect()
    }
}

/// A cube of half side `half` centred at the origin, turned by `rotation`
/// (its axes are the columns).
pub struct Cube {
    pub half: f64,
    pub rotation: DMat3,
}

impl Shape for Cube {
    fn hit(&self, o: DVec3, d: DVec3) -> Option<f64> {
        // Slab test in the cube's own frame.
        let rt = self.rotation.transpose();
        let (o, d) = (rt * o, rt * d);
        let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
        for k in 0..3 {
            let (a, b) = ((-self.half - o[k]) / d[k], (self.half - o[k]) / d[k]);
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
        (t0 <= t1 && t0 > 0.0).then_some(t0)
    }

    fn normal(&self, p: DVec3) -> DVec3 {
        // The face is the axis along which the local point is farthest out.
        let local = self.rotation.transpose() * p;
        let axis = local.abs().max_position();
        let mut n = DVec3::ZERO;
        n[axis] = local[axis].signum();
        self.rotation * n
    }
}

impl Cube {
    /// `n` exactly uniform points on the cube's surface.
    pub fn samples(&self, n: usize, seed: u64) -> Vec<DVec3> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                let face = rng.random_range(0..6usize);
                let mut p = DVec3::ZERO;
                let axis = face / 2;
                p[axis] = if face % 2 == 0 { -self.half } else { self.half };
                p[(axis + 1) % 3] = rng.random_range(-self.half..self.half);
                p[(axis + 2) % 3] = rng.random_range(-self.half..self.half);
                self.rotation * p
            })
            .collect()
    }
}

/// Depth (camera-space z) of `shape` at every pixel centre; 0 on misses.
pub fn depth_map(shape: &dyn Shape, camera: &Camera) -> Vec<f32> {
    let k = camera.intrinsics;
    let c = camera.center();
    let mut out = vec![0.0f32; (k.width * k.height) as usize];
    for y in 0..k.height {
        for x in 0..k.width {
            let uv = DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
            let dir = camera.ray_direction(uv);
            if let Some(t) = shape.hit(c, dir) {
                out[(y * k.width + x) as usize] = camera.to_camera(c + t * dir).z as f32;
            }
        }
    }
    out
}
