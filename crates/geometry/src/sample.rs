//! Area-weighted uniform sampling of mesh surfaces.

use crate::error::{GeometryError, Result};
use crate::mesh::Mesh;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// `n` points drawn uniformly (by area) from the surface of `mesh`.
///
/// Each point picks a triangle with probability proportional to its area,
/// then uniform barycentric coordinates in it. The result depends only on
/// the mesh, `n` and `seed` (ChaCha8), so evaluations are reproducible.
/// Degenerate triangles are never picked.
///
/// Errors when the mesh is invalid or has no area (and `n > 0`).
pub fn sample_surface(mesh: &Mesh, n: usize, seed: u64) -> Result<Vec<[f32; 3]>> {
    mesh.validate()?;
    if n == 0 {
        return Ok(Vec::new());
    }
    let mut cdf = Vec::with_capacity(mesh.triangles.len());
    let mut total = 0.0f64;
    let mut last = None;
    for t in 0..mesh.triangles.len() {
        let a = mesh.triangle_area(t);
        // Overflowed areas would poison every weight; skip them like
        // degenerate ones.
        if a.is_finite() && a > 0.0 {
            total += a;
            last = Some(t);
        }
        cdf.push(total);
    }
    let (Some(last), true) = (last, total.is_finite()) else {
        return Err(GeometryError::Empty {
            what: "mesh surface (total area)",
        });
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let points = (0..n)
        .map(|_| {
            let u = rng.random::<f64>() * total;
            // First triangle whose cumulative area passes `u`, which skips
            // zero-area triangles; clamped since rounding can make `u` reach
            // the total.
            let t = cdf.partition_point(|&c| c <= u).min(last);
            // The square root makes the density uniform in area.
            let s = rng.random::<f64>().sqrt();
            let r = rng.random::<f64>();
            let [a, b, c] = mesh.triangle(t).expect("validated above");
            let p = a + (b - a) * (s * (1.0 - r)) + (c - a) * (s * r);
            p.as_vec3().to_array()
        })
        .collect();
    Ok(points)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_squares() -> Mesh {
        // A unit square at z = 0 and a 2x2 square at z = 1: the second has
        // four times the area and so should get four times the points.
        Mesh::new(
            vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [1.0, 1.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.0, 0.0, 1.0],
                [2.0, 0.0, 1.0],
                [2.0, 2.0, 1.0],
                [0.0, 2.0, 1.0],
                [5.0, 5.0, 5.0],
            ],
            // The last triangle is degenerate and must never be sampled.
            vec![[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7], [8, 8, 8]],
        )
        .unwrap()
    }

    #[test]
    fn deterministic_and_area_weighted() {
        let m = two_squares();
        let a = sample_surface(&m, 20_000, 7).unwrap();
        assert_eq!(a, sample_surface(&m, 20_000, 7).unwrap());
        assert_ne!(a, sample_surface(&m, 20_000, 8).unwrap());
        let upper = a.iter().filter(|p| p[2] > 0.5).count() as f64 / a.len() as f64;
        assert!((upper - 0.8).abs() < 0.01, "upper fraction {upper}");
        // Uniform within a square: mean x of the upper one is 1.
        let mean_x: f64 = a
            .iter()
            .filter(|p| p[2] > 0.5)
            .map(|p| p[0] as f64)
            .sum::<f64>()
            / (upper * a.len() as f64);
        assert!((mean_x - 1.0).abs() < 0.02, "mean x {mean_x}");
        assert!(a.iter().all(|p| p[2] != 5.0));
    }

    #[test]
    fn refuses_meshes_without_area() {
        let m = Mesh::new(vec![[0.0; 3]; 3], vec![[0, 1, 2]]).unwrap();
        assert!(matches!(
            sample_surface(&m, 5, 0),
            Err(GeometryError::Empty { .. })
        ));
        assert!(sample_surface(&Mesh::default(), 0, 0).unwrap().is_empty());
        let bad = Mesh {
            vertices: vec![[0.0; 3]],
            triangles: vec![[0, 1, 2]],
        };
        assert!(matches!(
            sample_surface(&bad, 5, 0),
            Err(GeometryError::BadIndex { .. })
        ));
    }
}
