//! Bidirectional Chamfer-L2 distance between point sets, as the ScrewSplat
//! and PARIS evaluations compute it.
//!
//! For point sets `A` and `B`,
//!
//! ```text
//! CD(A, B) = 1/|A| sum_{a in A} min_{b in B} |a - b|^2
//!          + 1/|B| sum_{b in B} min_{a in A} |a - b|^2
//! ```
//!
//! a sum of two means of squared nearest-neighbour distances (no square
//! root, no factor 1/2), in scene units squared. So identical sets give 0,
//! and a set against a copy of itself shifted by `d`, where `|d|` is below
//! half the spacing of the set so that each point's nearest neighbour is
//! its own copy, gives `|d|^2` for each direction and `2 |d|^2` in all.
//! The papers' tables report this number scaled (e.g. by 1000); this module
//! leaves units to the caller.

use crate::error::{GeometryError, Result};
use crate::point::{Point3, first_non_finite};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rayon::prelude::*;

/// The two directions of a Chamfer distance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chamfer {
    /// Mean over `A` of the squared distance to the nearest point of `B`.
    pub a_to_b: f64,
    /// Mean over `B` of the squared distance to the nearest point of `A`.
    pub b_to_a: f64,
}

impl Chamfer {
    /// The bidirectional Chamfer-L2 distance, `a_to_b + b_to_a`.
    pub fn total(&self) -> f64 {
        self.a_to_b + self.b_to_a
    }
}

/// Both directions of the Chamfer distance between `a` and `b` (see the
/// module documentation for the definition).
///
/// Nearest neighbours come from a k-d tree, queries run in parallel, and
/// the sums are taken in input order, so the result does not depend on the
/// thread count. Errors when a set is empty or has a non-finite coordinate.
pub fn chamfer<A, B>(a: &[A], b: &[B]) -> Result<Chamfer>
where
    A: Point3 + Sync,
    B: Point3 + Sync,
{
    let a = checked(a, "first point set")?;
    let b = checked(b, "second point set")?;
    Ok(Chamfer {
        a_to_b: mean(&nearest(&a, &b)?),
        b_to_a: mean(&nearest(&b, &a)?),
    })
}

/// The bidirectional Chamfer-L2 distance, [`Chamfer::total`] of
/// [`chamfer`].
pub fn chamfer_l2<A, B>(a: &[A], b: &[B]) -> Result<f64>
where
    A: Point3 + Sync,
    B: Point3 + Sync,
{
    chamfer(a, b).map(|c| c.total())
}

/// For each of `queries`, the squared distance to the nearest of `points`
/// (one direction of the Chamfer distance before its mean).
pub fn nearest_squared<Q, P>(queries: &[Q], points: &[P]) -> Result<Vec<f64>>
where
    Q: Point3 + Sync,
    P: Point3 + Sync,
{
    nearest(
        &checked(queries, "query points")?,
        &checked(points, "reference points")?,
    )
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// Squared nearest distances; both sets non-empty and finite.
fn nearest(queries: &[[f64; 3]], points: &[[f64; 3]]) -> Result<Vec<f64>> {
    let tree: ImmutableKdTree<f64, 3> = ImmutableKdTree::new_from_slice(points).map_err(|e| {
        GeometryError::Parameter(format!("cannot index {} points: {e}", points.len()))
    })?;
    Ok(queries
        .par_iter()
        .map(|q| {
            let hit = tree
                .query(q)
                .nearest_one::<SquaredEuclidean<f64>>()
                .execute();
            // Recomputed from the coordinates so the value is the same
            // whichever set was indexed, keeping CD(A, B) = CD(B, A) exact.
            let p = points[hit.item as usize];
            (0..3).map(|k| (q[k] - p[k]) * (q[k] - p[k])).sum::<f64>()
        })
        .collect())
}

fn checked<P: Point3>(points: &[P], what: &'static str) -> Result<Vec<[f64; 3]>> {
    if points.is_empty() {
        return Err(GeometryError::Empty { what });
    }
    if let Some(index) = first_non_finite(points) {
        return Err(GeometryError::NonFinite { what, index });
    }
    Ok(points.iter().map(Point3::xyz).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_brute_force() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut cloud = |n: usize| -> Vec<[f64; 3]> {
            (0..n)
                .map(|_| [rng.random(), rng.random(), rng.random::<f64>() * 0.1])
                .collect()
        };
        let a = cloud(700);
        let mut b = cloud(300);
        // Duplicates must not confuse the tree.
        b.extend_from_within(..50);
        let brute = |q: &[[f64; 3]], p: &[[f64; 3]]| {
            q.iter()
                .map(|x| {
                    p.iter()
                        .map(|y| (0..3).map(|k| (x[k] - y[k]).powi(2)).sum::<f64>())
                        .fold(f64::INFINITY, f64::min)
                })
                .sum::<f64>()
                / q.len() as f64
        };
        let c = chamfer(&a, &b).unwrap();
        assert!((c.a_to_b - brute(&a, &b)).abs() < 1e-15);
        assert!((c.b_to_a - brute(&b, &a)).abs() < 1e-15);
    }

    #[test]
    fn refuses_empty_and_non_finite_sets() {
        let p = [[0.0f32; 3]];
        let none: [[f32; 3]; 0] = [];
        assert!(matches!(
            chamfer(&none, &p),
            Err(GeometryError::Empty {
                what: "first point set"
            })
        ));
        assert!(matches!(
            chamfer(&p, &none),
            Err(GeometryError::Empty {
                what: "second point set"
            })
        ));
        let bad = [[0.0f32; 3], [0.0, f32::INFINITY, 0.0]];
        assert!(matches!(
            chamfer(&p, &bad),
            Err(GeometryError::NonFinite { index: 1, .. })
        ));
    }
}
