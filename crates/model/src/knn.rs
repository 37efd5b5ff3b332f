//! Nearest-neighbour scales for initialising Gaussians, as 3DGS does.

use rayon::prelude::*;

/// Smallest mean squared distance accepted, as in 3DGS (`clamp_min(1e-7)`),
/// so coincident points still get a finite log-scale.
const MIN_DIST2: f32 = 1e-7;

/// Per point, `ln(sqrt(mean squared distance to its 3 nearest neighbours))`:
/// the isotropic initial log-scale of 3DGS (`distCUDA2`). Points with fewer
/// than 3 others use the neighbours there are; a lone point gets the 3DGS
/// floor.
///
/// Uses a uniform grid with about two points per cell and searches rings of
/// cells outwards until no closer neighbour can remain, so near-uniform
/// clouds cost O(n); the result does not depend on the thread count.
pub fn nearest_neighbour_log_scales(points: &[[f32; 3]]) -> Vec<f32> {
    let n = points.len();
    if n == 0 {
        return Vec::new();
    }
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in points {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    let side = (0..3).map(|a| hi[a] - lo[a]).fold(0.0f32, f32::max);
    let per_axis = ((n as f64 / 2.0).cbrt().ceil() as usize).clamp(1, 1024);
    let cell = if side > 0.0 {
        side / per_axis as f32
    } else {
        1.0
    };
    let dims: [usize; 3] =
        std::array::from_fn(|a| (((hi[a] - lo[a]) / cell) as usize + 1).min(per_axis));
    let cell_of = |p: &[f32; 3]| -> [usize; 3] {
        std::array::from_fn(|a| (((p[a] - lo[a]) / cell) as usize).min(dims[a] - 1))
    };
    let flat = |c: [usize; 3]| (c[2] * dims[1] + c[1]) * dims[0] + c[0];

    // Counting sort of the points by cell.
    let ncells = dims[0] * dims[1] * dims[2];
    let mut start = vec![0u32; ncells + 1];
    let cells: Vec<usize> = points.iter().map(|p| flat(cell_of(p))).collect();
    for &c in &cells {
        start[c + 1] += 1;
    }
    for c in 0..ncells {
        start[c + 1] += start[c];
    }
    let mut fill = start.clone();
    let mut order = vec![0u32; n];
    for (i, &c) in cells.iter().enumerate() {
        order[fill[c] as usize] = i as u32;
        fill[c] += 1;
    }
    let max_ring = dims.iter().copied().max().unwrap_or(1);

    points
        .par_iter()
        .enumerate()
        .with_min_len(256)
        .map(|(i, p)| {
            let home = cell_of(p);
            // The three smallest squared distances, ascending.
            let mut best = [f32::INFINITY; 3];
            let mut found = 0usize;
            for r in 0..=max_ring {
                let r_i = r as isize;
                let range = |a: usize| {
                    let c = home[a] as isize;
                    (c - r_i).max(0)..=(c + r_i).min(dims[a] as isize - 1)
                };
                for z in range(2) {
                    for y in range(1) {
                        for x in range(0) {
                            let d = [x, y, z];
                            let ring = (0..3)
                                .map(|a| (d[a] - home[a] as isize).abs())
                                .max()
                                .unwrap_or(0);
                            if ring != r_i {
                                continue;
                            }
                            let c = flat([x as usize, y as usize, z as usize]);
                            for &j in &order[start[c] as usize..start[c + 1] as usize] {
                                if j as usize == i {
                                    continue;
                                }
                                let q = &points[j as usize];
                                let d2 = (0..3).map(|a| (q[a] - p[a]) * (q[a] - p[a])).sum::<f32>();
                                found += 1;
                                if d2 < best[2] {
                                    best[2] = d2;
                                    if best[2] < best[1] {
                                        best.swap(1, 2);
                                        if best[1] < best[0] {
                                            best.swap(0, 1);
                                        }
                                    }
                                }
                            }
                        }
                    }
                }
                // Any point in ring r + 1 or beyond is at least r cells away.
                let reach = r as f32 * cell;
                if found >= 3 && best[2] <= reach * reach {
                    break;
                }
            }
            let k = found.min(3);
            let mean = if k == 0 {
                MIN_DIST2
            } else {
                (best[..k].iter().sum::<f32>() / k as f32).max(MIN_DIST2)
            };
            0.5 * mean.ln()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn brute(points: &[[f32; 3]]) -> Vec<f32> {
        points
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let mut d: Vec<f32> = points
                    .iter()
                    .enumerate()
                    .filter(|&(j, _)| j != i)
                    .map(|(_, q)| (0..3).map(|a| (q[a] - p[a]) * (q[a] - p[a])).sum())
                    .collect();
                d.sort_by(f32::total_cmp);
                let k = d.len().min(3);
                let m = if k == 0 {
                    MIN_DIST2
                } else {
                    (d[..k].iter().sum::<f32>() / k as f32).max(MIN_DIST2)
                };
                0.5 * m.ln()
            })
            .collect()
    }

    #[test]
    fn matches_brute_force() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for n in [1usize, 2, 3, 4, 17, 600] {
            let mut pts: Vec<[f32; 3]> = (0..n)
                .map(|_| [0, 1, 2].map(|_| rng.random_range(-0.5..0.5)))
                .collect();
            // A tight cluster and a duplicate stress the grid and the floor.
            if n > 10 {
                for p in pts.iter_mut().take(5) {
                    *p = [0.3, 0.3, 0.3].map(|v: f32| v + rng.random_range(0.0..1e-3));
                }
                pts[6] = pts[7];
            }
            let fast = nearest_neighbour_log_scales(&pts);
            let slow = brute(&pts);
            for (a, b) in fast.iter().zip(&slow) {
                assert!((a - b).abs() < 1e-5, "n {n}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn planar_cloud() {
        let pts: Vec<[f32; 3]> = (0..400)
            .map(|i| [(i % 20) as f32 * 0.05, (i / 20) as f32 * 0.05, 0.0])
            .collect();
        let fast = nearest_neighbour_log_scales(&pts);
        let slow = brute(&pts);
        for (a, b) in fast.iter().zip(&slow) {
            assert!((a - b).abs() < 1e-5);
        }
    }
}
