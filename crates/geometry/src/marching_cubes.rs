//! Marching cubes on a voxel grid's zero level set.
//!
//! The case table has the classic form: for each of the 256 inside/outside
//! patterns of a cell's 8 corners, the triangles between crossings on its
//! 12 edges. It is derived once, at first use, by walking the cell's six
//! faces rather than typed in, which makes every case agree with its
//! neighbours: on a face whose diagonal corners are both inside (the
//! ambiguous face of the classic table), the inside corners are always
//! joined. Since that choice depends only on the face's own corners, the
//! two cells sharing a face cut it the same way, so surfaces inside
//! observed regions are closed, with no cracks between cells.
//!
//! A corner is inside when its value is negative. Triangles wind
//! counter-clockwise seen from the positive side, which for a TSDF (positive
//! in front of surfaces) means outward.

use crate::error::{GeometryError, Result};
use crate::mesh::Mesh;
use crate::tsdf::TsdfGrid;
use rayon::prelude::*;
use std::collections::HashMap;
use std::sync::LazyLock;

/// Corner `c` of a cell sits at offset `(c & 1, (c >> 1) & 1, (c >> 2) & 1)`.
fn corner_offset(c: usize) -> [usize; 3] {
    [c & 1, (c >> 1) & 1, (c >> 2) & 1]
}

/// The 12 edges as (lower corner, upper corner), four along each axis.
const EDGES: [(usize, usize); 12] = [
    (0, 1),
    (2, 3),
    (4, 5),
    (6, 7),
    (0, 2),
    (1, 3),
    (4, 6),
    (5, 7),
    (0, 4),
    (1, 5),
    (2, 6),
    (3, 7),
];

/// The six faces, corners counter-clockwise seen from outside the cell.
const FACES: [[usize; 4]; 6] = [
    [0, 4, 6, 2], // x = 0
    [1, 3, 7, 5], // x = 1
    [0, 1, 5, 4], // y = 0
    [2, 6, 7, 3], // y = 1
    [0, 2, 3, 1], // z = 0
    [4, 5, 7, 6], // z = 1
];

fn edge_between(a: usize, b: usize) -> usize {
    let (lo, hi) = (a.min(b), a.max(b));
    EDGES
        .iter()
        .position(|&e| e == (lo, hi))
        .expect("face corners are adjacent")
}

/// Axis (0 = x, 1 = y, 2 = z) along which edge `e` runs.
fn edge_axis(e: usize) -> usize {
    let (a, b) = EDGES[e];
    (a ^ b).trailing_zeros() as usize
}

/// Triangles (as local edge indices) for every corner pattern; bit `c` of
/// the pattern is set when corner `c` is inside.
static CASES: LazyLock<Vec<Vec<[u8; 3]>>> =
    LazyLock::new(|| (0..256).map(case_triangles).collect());

fn case_triangles(case: usize) -> Vec<[u8; 3]> {
    let inside = |c: usize| case >> c & 1 == 1;
    // next[e] = the edge crossing that follows crossing `e` around its loop.
    let mut next = [usize::MAX; 12];
    for face in FACES {
        // Crossings in counter-clockwise order, each flagged when the walk
        // goes from outside to inside there.
        let mut crossings = Vec::with_capacity(4);
        for i in 0..4 {
            let (a, b) = (face[i], face[(i + 1) % 4]);
            if inside(a) != inside(b) {
                crossings.push((edge_between(a, b), inside(b)));
            }
        }
        let n = crossings.len();
        for (i, &(edge, enters)) in crossings.iter().enumerate() {
            if enters {
                // Going from where the walk enters the inside back to where
                // it last left keeps the outside on the segment's left, seen
                // from outside the cell, and joins diagonal inside corners
                // on ambiguous faces.
                next[edge] = crossings[(i + n - 1) % n].0;
            }
        }
    }
    let mut triangles = Vec::new();
    let mut seen = [false; 12];
    for start in 0..12 {
        if next[start] == usize::MAX || seen[start] {
            continue;
        }
        let mut polygon = Vec::new();
        let mut e = start;
        while !seen[e] {
            seen[e] = true;
            polygon.push(e as u8);
            e = next[e];
        }
        for k in 1..polygon.len().saturating_sub(1) {
            triangles.push([polygon[0], polygon[k], polygon[k + 1]]);
        }
    }
    triangles
}

/// Extracts the zero level set of `values` on `grid`.
///
/// `values` and `weights` are indexed like [`TsdfGrid::index`]; a voxel
/// with weight 0 is unobserved, and cells with an unobserved or non-finite
/// corner produce nothing, so the surface ends at the edge of what was seen
/// instead of closing along it. Vertices on shared cell edges are merged, so
/// the mesh is indexed with one vertex per crossed grid edge, placed by
/// linear interpolation. Cells are processed in parallel; the output is the
/// same for any thread count.
pub fn marching_cubes(grid: &TsdfGrid, values: &[f32], weights: &[f32]) -> Result<Mesh> {
    let n = grid.len();
    if values.len() != n || weights.len() != n {
        return Err(GeometryError::Grid(format!(
            "grid has {n} voxels but {} values and {} weights were given",
            values.len(),
            weights.len()
        )));
    }
    let [nx, ny, nz] = grid.dims();
    let usable = |i: usize| weights[i] > 0.0 && values[i].is_finite();
    let cases = &*CASES;
    // Per layer of cells, triangles as global edge ids:
    // 3 * (voxel index of the edge's lower corner) + axis.
    let layers: Vec<Vec<[u64; 3]>> = (0..nz.saturating_sub(1))
        .into_par_iter()
        .map(|z| {
            let mut out = Vec::new();
            for y in 0..ny.saturating_sub(1) {
                for x in 0..nx.saturating_sub(1) {
                    let mut corner_index = [0usize; 8];
                    let mut case = 0usize;
                    let mut ok = true;
                    for (c, slot) in corner_index.iter_mut().enumerate() {
                        let [dx, dy, dz] = corner_offset(c);
                        let i = grid.index(x + dx, y + dy, z + dz);
                        if !usable(i) {
                            ok = false;
                            break;
                        }
                        *slot = i;
                        if values[i] < 0.0 {
                            case |= 1 << c;
                        }
                    }
                    if !ok || case == 0 || case == 255 {
                        continue;
                    }
                    for t in &cases[case] {
                        out.push(t.map(|e| {
                            let e = e as usize;
                            3 * corner_index[EDGES[e].0] as u64 + edge_axis(e) as u64
                        }));
                    }
                }
            }
            out
        })
        .collect();

    let mut vertex_of: HashMap<u64, u32> = HashMap::new();
    let mut vertices = Vec::new();
    let mut triangles = Vec::with_capacity(layers.iter().map(Vec::len).sum());
    for t in layers.into_iter().flatten() {
        let mut tri = [0u32; 3];
        for (slot, edge) in tri.iter_mut().zip(t) {
            *slot = *vertex_of.entry(edge).or_insert_with(|| {
                vertices.push(edge_vertex(grid, values, edge));
                (vertices.len() - 1) as u32
            });
        }
        triangles.push(tri);
    }
    Ok(Mesh {
        vertices,
        triangles,
    })
}

/// Where the level set crosses global edge `edge`.
fn edge_vertex(grid: &TsdfGrid, values: &[f32], edge: u64) -> [f32; 3] {
    let i = (edge / 3) as usize;
    let axis = (edge % 3) as usize;
    let [x, y, z] = grid.coords(i);
    let mut step = [0usize; 3];
    step[axis] = 1;
    let j = grid.index(x + step[0], y + step[1], z + step[2]);
    let (a, b) = (values[i] as f64, values[j] as f64);
    // One end is negative and the other not, so a - b is never zero.
    let t = (a / (a - b)).clamp(0.0, 1.0);
    let mut p = grid.point(x, y, z);
    p[axis] += t * grid.voxel_size();
    p.as_vec3().to_array()
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    #[test]
    fn faces_wind_outward() {
        let centre = DVec3::splat(0.5);
        for face in FACES {
            let p = face.map(|c| DVec3::from_array(corner_offset(c).map(|v| v as f64)));
            let normal = (p[1] - p[0]).cross(p[2] - p[1]);
            assert!(normal.dot(p[0] - centre) > 0.0, "{face:?}");
        }
    }

    #[test]
    fn classic_case_counts() {
        let count = |c: usize| CASES[c].len();
        assert_eq!(count(0), 0);
        assert_eq!(count(255), 0);
        // One corner: one triangle; an edge's two corners: a quad.
        assert_eq!(count(0b0000_0001), 1);
        assert_eq!(count(0b0000_0011), 2);
        // Opposite corners of the cell: two separate triangles.
        assert_eq!(count(0b1000_0001), 2);
        // One face inside: a quad.
        assert_eq!(count(0b0000_1111), 2);
        for case in 0..256 {
            // Complementary patterns cross the same edges.
            let edges = |c: usize| {
                let mut v: Vec<u8> = CASES[c].iter().flatten().copied().collect();
                v.sort_unstable();
                v.dedup();
                v
            };
            assert_eq!(edges(case), edges(255 - case), "case {case}");
            // Every crossed edge, and only those, carries a vertex.
            let crossed: Vec<u8> = (0..12u8)
                .filter(|&e| {
                    let (a, b) = EDGES[e as usize];
                    (case >> a & 1) != (case >> b & 1)
                })
                .collect();
            assert_eq!(edges(case), crossed, "case {case}");
        }
    }

    fn check_closed(mesh: &Mesh) {
        let mut directed: HashMap<(u32, u32), i64> = HashMap::new();
        for t in &mesh.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                assert_ne!(a, b, "triangle with a repeated vertex");
                *directed.entry((a.min(b), a.max(b))).or_default() += if a < b { 1 } else { -1 };
            }
        }
        // Closed and consistently wound: every edge is walked as often one
        // way as the other.
        assert!(directed.values().all(|&v| v == 0));
    }

    #[test]
    fn random_fields_give_closed_outward_surfaces() {
        use rand::{Rng, SeedableRng};
        let grid = TsdfGrid::new(DVec3::ZERO, 1.0, [9, 8, 7]).unwrap();
        for seed in 0..20 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let values: Vec<f32> = (0..grid.len())
                .map(|i| {
                    let [x, y, z] = grid.coords(i);
                    let border = [x, y, z]
                        .iter()
                        .zip(grid.dims())
                        .any(|(&c, d)| c == 0 || c == d - 1);
                    if border {
                        1.0
                    } else {
                        rng.random_range(-1.0..1.0)
                    }
                })
                .collect();
            let mesh = marching_cubes(&grid, &values, &vec![1.0; grid.len()]).unwrap();
            mesh.validate().unwrap();
            check_closed(&mesh);
            if !mesh.is_empty() {
                assert!(mesh.signed_volume() > 0.0, "seed {seed}");
            }
        }
    }

    #[test]
    fn sphere_field_is_accurate_and_skips_unobserved() {
        let h = 0.02;
        let grid = TsdfGrid::new(DVec3::splat(-0.25), h, [26, 26, 26]).unwrap();
        let r = 0.15;
        let values: Vec<f32> = (0..grid.len())
            .map(|i| {
                let [x, y, z] = grid.coords(i);
                (grid.point(x, y, z).length() - r) as f32
            })
            .collect();
        let weights = vec![1.0; grid.len()];
        let mesh = marching_cubes(&grid, &values, &weights).unwrap();
        check_closed(&mesh);
        let worst = mesh
            .vertices
            .iter()
            .map(|v| (DVec3::from_array(v.map(f64::from)).length() - r).abs())
            .fold(0.0, f64::max);
        // Linear interpolation of an exact distance field errs by well
        // under a tenth of a voxel at this curvature.
        assert!(worst < 0.1 * h, "worst radial error {worst}");
        let volume = 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
        assert!((mesh.signed_volume() / volume - 1.0).abs() < 0.02);

        // Unobserve the upper half: only the lower cap remains.
        let mut half = weights.clone();
        for (i, w) in half.iter_mut().enumerate() {
            if grid.coords(i)[2] > 13 {
                *w = 0.0;
            }
        }
        let cap = marching_cubes(&grid, &values, &half).unwrap();
        assert!(!cap.is_empty() && cap.triangles.len() < mesh.triangles.len());
        assert!(cap.vertices.iter().all(|v| v[2] < 0.03));
    }

    #[test]
    fn refuses_mismatched_sizes() {
        let grid = TsdfGrid::new(DVec3::ZERO, 1.0, [2, 2, 2]).unwrap();
        assert!(matches!(
            marching_cubes(&grid, &[0.0; 7], &[1.0; 8]),
            Err(GeometryError::Grid(_))
        ));
    }
}
