//! Rigid registration of two point sets that sample the same shape in two
//! poses: iterative closest points started from every proper alignment of
//! the sets' principal axes, so that turns up to a half turn are found
//! without an initial guess.
//!
//! A flat part (a lid, a door) has four such alignments that fit equally
//! well, one per symmetry of its box; all of them are returned, best first,
//! and the caller decides between them on other evidence.

use crate::error::{GeometryError, Result};
use glam::{DMat3, DQuat, DVec3};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use screwsplat_math::Rigid;

/// Iterations of closest points per start.
pub const ICP_ITERATIONS: usize = 40;

/// One registration: the motion taking the source onto the target and how
/// well it fits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Registration {
    /// Source to target.
    pub motion: Rigid,
    /// Root mean square of the nearest distances, each set to the other
    /// under `motion`, averaged over both directions.
    pub rms: f64,
    /// Root mean square of the nearest distances from the moved source to
    /// the target alone: the fit of a source that covers only part of the
    /// target.
    pub forward_rms: f64,
}

/// Registrations of `source` onto `target` from the four proper
/// alignments of their principal axes, each refined by closest points,
/// best (lowest [`Registration::rms`]) first.
///
/// Errors when a set has fewer than 4 points or a non-finite coordinate.
pub fn register(source: &[DVec3], target: &[DVec3]) -> Result<Vec<Registration>> {
    for (what, s) in [("source points", source), ("target points", target)] {
        if s.len() < 4 {
            return Err(GeometryError::Parameter(format!(
                "{what}: {} points, at least 4 are needed to register",
                s.len()
            )));
        }
        if let Some(index) = s.iter().position(|p| !p.is_finite()) {
            return Err(GeometryError::NonFinite { what, index });
        }
    }
    let (cs, es) = principal_axes(source);
    let (ct, et) = principal_axes(target);
    let src_tree = tree(source)?;
    let dst_tree = tree(target)?;
    let mut out = Vec::with_capacity(4);
    for signs in [
        [1.0, 1.0, 1.0],
        [1.0, -1.0, -1.0],
        [-1.0, 1.0, -1.0],
        [-1.0, -1.0, 1.0],
    ] {
        let flip = DMat3::from_diagonal(DVec3::from_array(signs));
        let r = et * flip * es.transpose();
        let start = Rigid::new(r, ct - r * cs);
        let motion = icp(source, target, &dst_tree, start);
        let (fwd, back) = mean_squared_distances(source, target, &src_tree, &dst_tree, &motion);
        out.push(Registration {
            motion,
            rms: (0.5 * (fwd + back)).sqrt(),
            forward_rms: fwd.sqrt(),
        });
    }
    out.sort_by(|a, b| a.rms.total_cmp(&b.rms));
    Ok(out)
}

fn tree(points: &[DVec3]) -> Result<ImmutableKdTree<f64, 3>> {
    let p: Vec<[f64; 3]> = points.iter().map(|p| p.to_array()).collect();
    ImmutableKdTree::new_from_slice(&p)
        .map_err(|e| GeometryError::Parameter(format!("cannot index {} points: {e}", p.len())))
}

fn nearest(tree: &ImmutableKdTree<f64, 3>, q: DVec3) -> (usize, f64) {
    let hit = tree
        .query(&q.to_array())
        .nearest_one::<SquaredEuclidean<f64>>()
        .execute();
    (hit.item as usize, hit.distance)
}

/// Point-to-point closest points with the worst tenth of the pairs left
/// out at each iteration (the two sets rarely cover exactly the same
/// surface).
fn icp(source: &[DVec3], target: &[DVec3], dst: &ImmutableKdTree<f64, 3>, start: Rigid) -> Rigid {
    let mut m = start;
    let mut pairs: Vec<(f64, DVec3, DVec3)> = Vec::with_capacity(source.len());
    for _ in 0..ICP_ITERATIONS {
        pairs.clear();
        for &p in source {
            let q = m.transform_point(p);
            let (i, d) = nearest(dst, q);
            pairs.push((d, p, target[i]));
        }
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        let keep = (pairs.len() * 9 / 10).max(3);
        let next = kabsch(&pairs[..keep]);
        let change = (next.translation - m.translation).length()
            + (next.rotation - m.rotation)
                .to_cols_array()
                .iter()
                .map(|v| v.abs())
                .sum::<f64>();
        m = next;
        if change < 1e-9 {
            break;
        }
    }
    m
}

/// The rigid motion minimising the squared distances of the pairs (Horn's
/// quaternion method).
fn kabsch(pairs: &[(f64, DVec3, DVec3)]) -> Rigid {
    let n = pairs.len() as f64;
    let (mut cp, mut cq) = (DVec3::ZERO, DVec3::ZERO);
    for (_, p, q) in pairs {
        cp += *p;
        cq += *q;
    }
    cp /= n;
    cq /= n;
    let mut s = [[0.0f64; 3]; 3];
    for (_, p, q) in pairs {
        let (a, b) = (*p - cp, *q - cq);
        let (a, b) = (a.to_array(), b.to_array());
        for (i, row) in s.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v += a[i] * b[j];
            }
        }
    }
    let [[sxx, sxy, sxz], [syx, syy, syz], [szx, szy, szz]] = s;
    let nmat = [
        [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
        [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
        [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
        [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz],
    ];
    let (vals, vecs) = jacobi(nmat);
    let best = (0..4)
        .max_by(|&a, &b| vals[a].total_cmp(&vals[b]))
        .unwrap_or(0);
    let q = DQuat::from_xyzw(vecs[1][best], vecs[2][best], vecs[3][best], vecs[0][best]);
    let q = if q.length_squared() > 0.0 {
        q.normalize()
    } else {
        DQuat::IDENTITY
    };
    let r = DMat3::from_quat(q);
    Rigid::new(r, cq - r * cp)
}

/// Centroid and principal axes (columns, largest variance first, a proper
/// rotation).
fn principal_axes(points: &[DVec3]) -> (DVec3, DMat3) {
    let n = points.len() as f64;
    let c = points.iter().copied().sum::<DVec3>() / n;
    let mut m = [[0.0f64; 3]; 3];
    for p in points {
        let d = (*p - c).to_array();
        for (i, row) in m.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v += d[i] * d[j] / n;
            }
        }
    }
    let (vals, vecs) = jacobi(m);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| vals[b].total_cmp(&vals[a]));
    let col = |k: usize| DVec3::new(vecs[0][k], vecs[1][k], vecs[2][k]);
    let (x, y) = (col(order[0]), col(order[1]));
    // The third axis from the first two, so the frame is a rotation.
    (c, DMat3::from_cols(x, y, x.cross(y)))
}

/// Eigenvalues and eigenvectors (columns of the second result) of a small
/// symmetric matrix by cyclic Jacobi rotations.
fn jacobi<const N: usize>(mut a: [[f64; N]; N]) -> ([f64; N], [[f64; N]; N]) {
    let mut v = [[0.0f64; N]; N];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for _ in 0..64 {
        let mut off = 0.0;
        for (i, row) in a.iter().enumerate() {
            for (j, x) in row.iter().enumerate() {
                if i != j {
                    off += x * x;
                }
            }
        }
        if off < 1e-30 {
            break;
        }
        for p in 0..N {
            for q in p + 1..N {
                if a[p][q].abs() < 1e-300 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for row in a.iter_mut() {
                    let (akp, akq) = (row[p], row[q]);
                    row[p] = c * akp - s * akq;
                    row[q] = s * akp + c * akq;
                }
                let (rp, rq) = (a[p], a[q]);
                for k in 0..N {
                    a[p][k] = c * rp[k] - s * rq[k];
                    a[q][k] = s * rp[k] + c * rq[k];
                }
                for row in v.iter_mut() {
                    let (vkp, vkq) = (row[p], row[q]);
                    row[p] = c * vkp - s * vkq;
                    row[q] = s * vkp + c * vkq;
                }
            }
        }
    }
    let mut vals = [0.0; N];
    for (i, v) in vals.iter_mut().enumerate() {
        *v = a[i][i];
    }
    (vals, v)
}

/// Mean squared nearest distances of the moved source to the target and
/// of the target to the moved source.
fn mean_squared_distances(
    source: &[DVec3],
    target: &[DVec3],
    src: &ImmutableKdTree<f64, 3>,
    dst: &ImmutableKdTree<f64, 3>,
    m: &Rigid,
) -> (f64, f64) {
    let fwd: f64 = source
        .iter()
        .map(|p| nearest(dst, m.transform_point(*p)).1)
        .sum::<f64>()
        / source.len() as f64;
    let inv = m.inverse();
    let back: f64 = target
        .iter()
        .map(|q| nearest(src, inv.transform_point(*q)).1)
        .sum::<f64>()
        / target.len() as f64;
    (fwd, back)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Points filling a box with sides 0.3, 0.2 and 0.02 (a lid), with a
    /// notch at one corner so that only one alignment fits exactly.
    fn lid(rng: &mut impl Rng, n: usize) -> Vec<DVec3> {
        let mut out = Vec::with_capacity(n);
        while out.len() < n {
            let p = DVec3::new(
                rng.random_range(0.0..0.3),
                rng.random_range(0.0..0.2),
                rng.random_range(0.0..0.02),
            );
            if p.x > 0.22 && p.y > 0.12 {
                continue;
            }
            out.push(p);
        }
        out
    }

    #[test]
    fn a_half_turn_of_a_lid_is_recovered() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let src = lid(&mut rng, 1500);
        let truth = Rigid::rotation_about(DVec3::X, DVec3::new(0.0, 0.2, 0.0), 2.9);
        // Resampled, not the same points moved: the sets only share a shape.
        let dst: Vec<DVec3> = lid(&mut rng, 1500)
            .into_iter()
            .map(|p| truth.transform_point(p))
            .collect();
        let regs = register(&src, &dst).unwrap();
        assert_eq!(regs.len(), 4);
        let best = regs[0];
        assert!(best.rms < 0.01, "rms {}", best.rms);
        for p in [
            DVec3::ZERO,
            DVec3::new(0.3, 0.2, 0.02),
            DVec3::new(0.1, 0.05, 0.0),
        ] {
            let err = (best.motion.transform_point(p) - truth.transform_point(p)).length();
            assert!(
                err < 0.01,
                "point {p} is {err} from where the truth puts it"
            );
        }
        assert!(regs.windows(2).all(|w| w[0].rms <= w[1].rms));
    }

    #[test]
    fn eigen_decomposition_reconstructs_the_matrix() {
        let a = [[4.0, 1.0, 0.5], [1.0, 3.0, -0.2], [0.5, -0.2, 1.0]];
        let (vals, vecs) = jacobi(a);
        for i in 0..3 {
            for j in 0..3 {
                let r: f64 = (0..3).map(|k| vecs[i][k] * vals[k] * vecs[j][k]).sum();
                assert!((r - a[i][j]).abs() < 1e-10);
            }
        }
    }

    #[test]
    fn too_few_or_broken_points_are_refused() {
        let p = vec![DVec3::ZERO; 3];
        assert!(register(&p, &p).is_err());
        let mut q = vec![DVec3::ONE; 5];
        q[2].x = f64::NAN;
        assert!(register(&q, &[DVec3::ONE; 5]).is_err());
    }
}
