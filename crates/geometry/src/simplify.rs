//! Meshes for simulators: fewer triangles for drawing, a convex hull for
//! collision, and the mass properties of a closed mesh.

use crate::error::{GeometryError, Result};
use crate::mesh::Mesh;
use glam::{DMat3, DVec3};
use std::collections::HashMap;

/// `mesh` with at most `max_triangles` triangles, by vertex clustering: the
/// vertices in each cell of a grid merge into their mean, and triangles
/// that collapse (or repeat) are dropped. The cell is the smallest (found by
/// bisection) that keeps the count within `max_triangles`. A mesh already
/// within it comes back as it is; `max_triangles` 0 gives an empty mesh.
pub fn simplify(mesh: &Mesh, max_triangles: usize) -> Mesh {
    if mesh.triangles.len() <= max_triangles {
        return mesh.clone();
    }
    let Some((lo, hi)) = mesh.bounds() else {
        return mesh.clone();
    };
    let diag = (hi - lo).length().max(1e-12);
    // The coarsest cell leaves a handful of triangles; the finest is far
    // below any vertex spacing that matters.
    let (mut fine, mut coarse) = (diag * 1e-5, diag);
    let mut best = cluster(mesh, lo, coarse);
    if best.triangles.len() > max_triangles {
        return Mesh::default();
    }
    for _ in 0..30 {
        let mid = (fine * coarse).sqrt();
        let m = cluster(mesh, lo, mid);
        if m.triangles.len() <= max_triangles {
            coarse = mid;
            best = m;
        } else {
            fine = mid;
        }
        if coarse / fine < 1.01 {
            break;
        }
    }
    best
}

/// One pass of vertex clustering with cells of `cell` from `origin`.
fn cluster(mesh: &Mesh, origin: DVec3, cell: f64) -> Mesh {
    let mut cells: HashMap<[i64; 3], u32> = HashMap::new();
    let mut sums: Vec<(DVec3, f64)> = Vec::new();
    let remap: Vec<u32> = mesh
        .vertices
        .iter()
        .map(|v| {
            let p = DVec3::from_array(v.map(f64::from));
            let q = ((p - origin) / cell).floor();
            let key = [q.x as i64, q.y as i64, q.z as i64];
            let id = *cells.entry(key).or_insert_with(|| {
                sums.push((DVec3::ZERO, 0.0));
                (sums.len() - 1) as u32
            });
            sums[id as usize].0 += p;
            sums[id as usize].1 += 1.0;
            id
        })
        .collect();
    let vertices = sums
        .iter()
        .map(|(s, n)| (*s / *n).as_vec3().to_array())
        .collect();
    let mut seen = std::collections::HashSet::new();
    let triangles = mesh
        .triangles
        .iter()
        .map(|t| t.map(|i| remap[i as usize]))
        .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
        .filter(|t| {
            // The same triangle in either winding counts once.
            let mut k = *t;
            k.sort_unstable();
            seen.insert(k)
        })
        .collect();
    Mesh {
        vertices,
        triangles,
    }
    .compacted()
}

impl Mesh {
    /// The mesh without the vertices no triangle uses.
    fn compacted(self) -> Mesh {
        let mut new_index = vec![u32::MAX; self.vertices.len()];
        let mut vertices = Vec::new();
        let triangles = self
            .triangles
            .iter()
            .map(|t| {
                t.map(|i| {
                    let slot = &mut new_index[i as usize];
                    if *slot == u32::MAX {
                        *slot = vertices.len() as u32;
                        vertices.push(self.vertices[i as usize]);
                    }
                    *slot
                })
            })
            .collect();
        Mesh {
            vertices,
            triangles,
        }
    }
}

/// The convex hull of `points`, wound outwards; an error for fewer than
/// four points not in one plane.
pub fn convex_hull(points: &[[f32; 3]]) -> Result<Mesh> {
    if let Some(index) = crate::point::first_non_finite(points) {
        return Err(GeometryError::NonFinite {
            what: "hull points",
            index,
        });
    }
    let pts: Vec<parry3d_f64::math::Vector3> = points
        .iter()
        .map(|p| parry3d_f64::math::Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64))
        .collect();
    let (v, t) = parry3d_f64::transformation::try_convex_hull(&pts).map_err(|e| {
        GeometryError::Degenerate(format!("no convex hull of {} points: {e}", points.len()))
    })?;
    let mesh = Mesh::new(
        v.iter()
            .map(|p| [p.x as f32, p.y as f32, p.z as f32])
            .collect(),
        t,
    )?;
    let size = mesh
        .bounds()
        .map_or(0.0, |(lo, hi)| (hi - lo).max_element());
    if mesh.signed_volume().abs() <= 1e-9 * size.powi(3) {
        return Err(GeometryError::Degenerate(format!(
            "the {} points are flat: their hull has no volume",
            points.len()
        )));
    }
    // Outward winding: a positive volume.
    if mesh.signed_volume() < 0.0 {
        let triangles = mesh.triangles.iter().map(|t| [t[0], t[2], t[1]]).collect();
        return Mesh::new(mesh.vertices, triangles);
    }
    Ok(mesh)
}

/// Mass, centre of mass and inertia tensor about it of a solid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MassProperties {
    /// Mass (density times volume).
    pub mass: f64,
    /// Centre of mass.
    pub centre: DVec3,
    /// Inertia tensor about the centre of mass, in the mesh's axes.
    pub inertia: DMat3,
}

/// The mass properties of the solid a closed, outward-wound mesh bounds,
/// at `density` (mass per cubic unit), from the signed tetrahedra each
/// triangle makes with the origin. An error when the volume is not
/// positive.
pub fn mass_properties(mesh: &Mesh, density: f64) -> Result<MassProperties> {
    // Second moments sum(x x^T) dV over the solid, and first moments.
    let mut volume = 0.0;
    let mut first = DVec3::ZERO;
    let mut second = DMat3::ZERO;
    let canonical = DMat3::from_cols_array(&[2.0, 1.0, 1.0, 1.0, 2.0, 1.0, 1.0, 1.0, 2.0]);
    for t in 0..mesh.triangles.len() {
        let Some([a, b, c]) = mesh.triangle(t) else {
            continue;
        };
        let m = DMat3::from_cols(a, b, c);
        let det = m.determinant();
        volume += det / 6.0;
        first += det / 24.0 * (a + b + c);
        second += (m * canonical * m.transpose()) * (det / 120.0);
    }
    if !(volume.is_finite() && volume > 0.0) {
        return Err(GeometryError::Degenerate(format!(
            "the mesh bounds no positive volume ({volume:e}): not closed or wound inwards"
        )));
    }
    let centre = first / volume;
    let about_centre =
        second - volume * DMat3::from_cols(centre * centre.x, centre * centre.y, centre * centre.z);
    let c = about_centre * density;
    let trace = c.x_axis.x + c.y_axis.y + c.z_axis.z;
    Ok(MassProperties {
        mass: volume * density,
        centre,
        inertia: DMat3::from_diagonal(DVec3::splat(trace)) - c,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A UV sphere of radius `r` with `n` rings and `2n` segments.
    fn sphere(r: f32, n: u32) -> Mesh {
        let mut v = vec![[0.0, 0.0, r]];
        for i in 1..n {
            let th = std::f32::consts::PI * i as f32 / n as f32;
            for j in 0..2 * n {
                let ph = std::f32::consts::PI * j as f32 / n as f32;
                v.push([
                    r * th.sin() * ph.cos(),
                    r * th.sin() * ph.sin(),
                    r * th.cos(),
                ]);
            }
        }
        v.push([0.0, 0.0, -r]);
        let ring = |i: u32, j: u32| 1 + (i - 1) * 2 * n + j % (2 * n);
        let last = v.len() as u32 - 1;
        let mut t = Vec::new();
        for j in 0..2 * n {
            t.push([0, ring(1, j), ring(1, j + 1)]);
            t.push([last, ring(n - 1, j + 1), ring(n - 1, j)]);
        }
        for i in 1..n - 1 {
            for j in 0..2 * n {
                t.push([ring(i, j), ring(i + 1, j), ring(i + 1, j + 1)]);
                t.push([ring(i, j), ring(i + 1, j + 1), ring(i, j + 1)]);
            }
        }
        Mesh::new(v, t).unwrap()
    }

    #[test]
    fn a_dense_sphere_is_simplified_within_the_budget_and_stays_on_its_surface() {
        let s = sphere(1.0, 100);
        assert!(s.triangles.len() > 39_000);
        for budget in [20_000, 2_000, 200] {
            let m = simplify(&s, budget);
            assert!(
                m.triangles.len() <= budget,
                "{} > {budget}",
                m.triangles.len()
            );
            assert!(
                m.triangles.len() > budget / 4,
                "{} for {budget}",
                m.triangles.len()
            );
            m.validate().unwrap();
            // Cluster means lie just inside the sphere.
            for v in &m.vertices {
                let r = DVec3::from_array(v.map(f64::from)).length();
                assert!((0.9..=1.0 + 1e-6).contains(&r), "radius {r}");
            }
            let vol = m.signed_volume();
            // The volume holds within 2 % at 2,000 triangles and more, and
            // within 15 % at 200 (measured: -0.05 %, -1.1 %, -10.6 %).
            let v0 = s.signed_volume();
            let tol = if budget >= 2_000 { 0.02 } else { 0.15 };
            assert!((vol - v0).abs() < tol * v0, "volume {vol} vs {v0}");
        }
        assert_eq!(simplify(&s, 1_000_000), s);
        assert!(simplify(&s, 0).triangles.is_empty());
    }

    #[test]
    fn the_hull_of_a_cube_and_its_inertia_are_the_textbook_ones() {
        let mut pts = Vec::new();
        for x in [-1.0f32, 1.0] {
            for y in [-0.5f32, 0.5] {
                for z in [-0.25f32, 0.25] {
                    pts.push([x + 3.0, y, z]);
                }
            }
        }
        // Interior points do not change the hull.
        pts.push([3.0, 0.0, 0.0]);
        pts.push([3.5, 0.1, -0.1]);
        let hull = convex_hull(&pts).unwrap();
        assert_eq!(hull.vertices.len(), 8);
        assert_eq!(hull.triangles.len(), 12);
        let (a, b, c) = (2.0, 1.0, 0.5);
        assert!((hull.signed_volume() - a * b * c).abs() < 1e-6);
        let p = mass_properties(&hull, 3.0).unwrap();
        let m = 3.0 * a * b * c;
        assert!((p.mass - m).abs() < 1e-5);
        assert!((p.centre - DVec3::new(3.0, 0.0, 0.0)).length() < 1e-6);
        let want = DVec3::new(b * b + c * c, a * a + c * c, a * a + b * b) * (m / 12.0);
        let got = DVec3::new(p.inertia.x_axis.x, p.inertia.y_axis.y, p.inertia.z_axis.z);
        assert!((got - want).length() < 1e-5, "{got} vs {want}");
        assert!(p.inertia.x_axis.y.abs() < 1e-6 && p.inertia.x_axis.z.abs() < 1e-6);
        // A sphere's inertia: 2/5 m r^2.
        let s = sphere(1.0, 60);
        let q = mass_properties(&s, 1.0).unwrap();
        assert!((q.inertia.x_axis.x - 0.4 * q.mass).abs() < 0.01 * q.mass);
        assert!(
            convex_hull(&[[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0]]).is_err()
        );
        assert!(convex_hull(&[[f32::NAN, 0.0, 0.0]]).is_err());
        let inward = Mesh::new(
            hull.vertices.clone(),
            hull.triangles.iter().map(|t| [t[0], t[2], t[1]]).collect(),
        )
        .unwrap();
        assert!(mass_properties(&inward, 1.0).is_err());
    }
}
