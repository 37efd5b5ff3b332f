//! The Chamfer distance's definition on sets with known answers.

use proptest::prelude::*;
use screwsplat_geometry::{chamfer, chamfer_l2};

/// A 10 x 10 x 10 lattice with spacing 0.1.
fn lattice() -> Vec<[f64; 3]> {
    let mut v = Vec::new();
    for i in 0..10 {
        for j in 0..10 {
            for k in 0..10 {
                v.push([i as f64 * 0.1, j as f64 * 0.1, k as f64 * 0.1]);
            }
        }
    }
    v
}

#[test]
fn identical_sets_are_at_zero() {
    let a = lattice();
    let c = chamfer(&a, &a).unwrap();
    assert_eq!((c.a_to_b, c.b_to_a, c.total()), (0.0, 0.0, 0.0));
}

#[test]
fn offset_copy_costs_its_square_each_way() {
    // Each point's nearest neighbour in the shifted copy is its own image,
    // since |d| = 0.03 is below half the spacing.
    let a = lattice();
    let d = [0.01, -0.02, 0.02];
    let b: Vec<[f64; 3]> = a
        .iter()
        .map(|p| [p[0] + d[0], p[1] + d[1], p[2] + d[2]])
        .collect();
    let d2 = d.iter().map(|x| x * x).sum::<f64>();
    let c = chamfer(&a, &b).unwrap();
    assert!((c.a_to_b - d2).abs() < 1e-15, "{c:?}");
    assert!((c.b_to_a - d2).abs() < 1e-15, "{c:?}");
    assert!((chamfer_l2(&a, &b).unwrap() - 2.0 * d2).abs() < 1e-15);
}

#[test]
fn unequal_sizes_weigh_each_direction_by_its_own_count() {
    // A = {0}, B = {0, 1} on a line: A -> B is 0; B -> A is (0 + 1) / 2.
    let a = [[0.0f32, 0.0, 0.0]];
    let b = [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0]];
    let c = chamfer(&a, &b).unwrap();
    assert_eq!((c.a_to_b, c.b_to_a), (0.0, 0.5));
}

#[test]
fn many_duplicates_are_fine() {
    // k-d trees split on coordinates; heavy ties must not break them.
    let same = vec![[0.5f32, 0.5, 0.5]; 10_000];
    let plane: Vec<[f32; 3]> = (0..10_000)
        .map(|i| [0.0, (i % 100) as f32, (i / 100) as f32])
        .collect();
    assert_eq!(chamfer_l2(&same, &same).unwrap(), 0.0);
    assert_eq!(chamfer_l2(&plane, &plane).unwrap(), 0.0);
    let c = chamfer(&same, &plane).unwrap();
    // Nearest lattice point to (0.5, 0.5, 0.5) is a corner at squared
    // distance 0.75; the lattice's mean squared distance to it is larger.
    assert_eq!(c.a_to_b, 0.75);
    assert!(c.b_to_a > 0.75);
}

fn cloud() -> impl Strategy<Value = Vec<[f32; 3]>> {
    prop::collection::vec(prop::array::uniform3(-1.0f32..1.0), 1..200)
}

proptest! {
    #[test]
    fn symmetric_and_non_negative(a in cloud(), b in cloud()) {
        let ab = chamfer(&a, &b).unwrap();
        let ba = chamfer(&b, &a).unwrap();
        prop_assert!(ab.a_to_b >= 0.0 && ab.b_to_a >= 0.0);
        prop_assert_eq!(ab.a_to_b, ba.b_to_a);
        prop_assert_eq!(ab.b_to_a, ba.a_to_b);
        prop_assert_eq!(ab.total(), ba.total());
    }

    #[test]
    fn zero_against_a_shuffled_copy(mut a in cloud(), seed in any::<u64>()) {
        let b = a.clone();
        // Reverse and rotate: order must not matter.
        a.reverse();
        let k = (seed as usize) % a.len();
        a.rotate_left(k);
        prop_assert_eq!(chamfer_l2(&a, &b).unwrap(), 0.0);
    }
}
