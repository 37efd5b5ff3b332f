//! One trait over the point types the workspace passes around, so metrics
//! take mesh samples (`[f32; 3]`) and ground truth (`DVec3`) alike.

use glam::{DVec3, Vec3};

/// A 3D point readable in f64.
pub trait Point3: Copy {
    /// The coordinates in f64.
    fn xyz(&self) -> [f64; 3];
}

impl Point3 for [f32; 3] {
    fn xyz(&self) -> [f64; 3] {
        self.map(f64::from)
    }
}

impl Point3 for [f64; 3] {
    fn xyz(&self) -> [f64; 3] {
        *self
    }
}

impl Point3 for Vec3 {
    fn xyz(&self) -> [f64; 3] {
        self.as_dvec3().to_array()
    }
}

impl Point3 for DVec3 {
    fn xyz(&self) -> [f64; 3] {
        self.to_array()
    }
}

/// Index of the first point with a NaN or infinite coordinate.
pub(crate) fn first_non_finite<P: Point3>(points: &[P]) -> Option<usize> {
    points
        .iter()
        .position(|p| p.xyz().iter().any(|v| !v.is_finite()))
}

/// Axis-aligned bounds `(min, max)` of `points`; `None` when empty.
pub fn bounds_of<P: Point3>(points: &[P]) -> Option<(DVec3, DVec3)> {
    let first = DVec3::from_array(points.first()?.xyz());
    Some(points.iter().fold((first, first), |(lo, hi), p| {
        let p = DVec3::from_array(p.xyz());
        (lo.min(p), hi.max(p))
    }))
}
