//! Bayesian optimisation on functions with known minima, determinism, bad
//! boxes and failed evaluations.

use screwsplat_manip::bo::{BoError, BoOptions, InitialDesign, minimize};
use std::time::Instant;

fn branin(x: &[f64]) -> f64 {
    use std::f64::consts::PI;
    let (a, b, c) = (1.0, 5.1 / (4.0 * PI * PI), 5.0 / PI);
    let (r, s, t) = (6.0, 10.0, 1.0 / (8.0 * PI));
    a * (x[1] - b * x[0] * x[0] + c * x[0] - r).powi(2) + s * (1.0 - t) * x[0].cos() + s
}

/// Branin's global minimum value, reached at (-pi, 12.275), (pi, 2.275) and
/// (9.42478, 2.475).
const BRANIN_MIN: f64 = 0.397_887_357_729_738;

#[test]
fn finds_the_minimum_of_a_1d_quadratic() {
    let t = Instant::now();
    let r = minimize(
        |x| (x[0] - 0.3).powi(2) + 1.0,
        &[(-1.0, 2.0)],
        &BoOptions::default(),
    )
    .unwrap();
    eprintln!(
        "1-D quadratic: x = {:.5} (true 0.3), f - f* = {:.2e}, {:.2} s",
        r.best_x[0],
        r.best_value - 1.0,
        t.elapsed().as_secs_f64()
    );
    assert_eq!(r.history.len(), 50);
    assert!((r.best_x[0] - 0.3).abs() < 0.01, "{:?}", r.best_x);
    assert!(r.best_value - 1.0 < 1e-4);
}

#[test]
fn finds_the_minimum_of_branin() {
    let t = Instant::now();
    let r = minimize(branin, &[(-5.0, 10.0), (0.0, 15.0)], &BoOptions::default()).unwrap();
    eprintln!(
        "Branin: x = {:?}, f - f* = {:.2e}, {:.2} s",
        r.best_x,
        r.best_value - BRANIN_MIN,
        t.elapsed().as_secs_f64()
    );
    assert!(r.best_value - BRANIN_MIN < 0.05, "{}", r.best_value);
}

#[test]
fn finds_the_minimum_of_a_shifted_3d_quadratic() {
    // Three joint values, the most the paper optimises.
    let c = [0.4, -1.1, 0.05];
    let f = |x: &[f64]| x.iter().zip(c).map(|(a, b)| (a - b).powi(2)).sum::<f64>();
    let t = Instant::now();
    let bounds = [(-1.57, 1.57), (-1.57, 1.57), (-0.3, 0.3)];
    let r = minimize(f, &bounds, &BoOptions::default()).unwrap();
    let dist = f(&r.best_x).sqrt();
    eprintln!(
        "3-D quadratic: x = {:?}, distance to the minimum {:.4}, {:.2} s",
        r.best_x,
        dist,
        t.elapsed().as_secs_f64()
    );
    assert!(dist < 0.05);
}

#[test]
fn same_seed_same_history() {
    let o = BoOptions {
        n_calls: 20,
        ..BoOptions::default()
    };
    let a = minimize(branin, &[(-5.0, 10.0), (0.0, 15.0)], &o).unwrap();
    let b = minimize(branin, &[(-5.0, 10.0), (0.0, 15.0)], &o).unwrap();
    assert_eq!(a, b);
    let c = minimize(
        branin,
        &[(-5.0, 10.0), (0.0, 15.0)],
        &BoOptions { seed: 1, ..o },
    )
    .unwrap();
    assert_ne!(a.history, c.history);
}

#[test]
fn initial_points_are_random_and_cover_the_box() {
    for design in [InitialDesign::LatinHypercube, InitialDesign::Uniform] {
        let o = BoOptions {
            n_calls: 12,
            initial_design: design,
            ..BoOptions::default()
        };
        let r = minimize(|x| x[0], &[(2.0, 4.0)], &o).unwrap();
        assert!(r.history.iter().all(|e| (2.0..=4.0).contains(&e.x[0])));
        if design == InitialDesign::LatinHypercube {
            let mut strata: Vec<usize> = r.history[..10]
                .iter()
                .map(|e| ((e.x[0] - 2.0) / 0.2) as usize)
                .collect();
            strata.sort();
            assert_eq!(strata, (0..10).collect::<Vec<_>>());
        }
    }
}

#[test]
fn bad_boxes_and_options_are_errors() {
    let f = |x: &[f64]| x[0];
    let o = BoOptions::default();
    assert_eq!(minimize(f, &[], &o), Err(BoError::EmptyBox));
    assert!(matches!(
        minimize(f, &[(0.0, 1.0), (1.0, 1.0)], &o),
        Err(BoError::EmptyInterval { index: 1, .. })
    ));
    assert!(matches!(
        minimize(f, &[(2.0, 1.0)], &o),
        Err(BoError::EmptyInterval { index: 0, .. })
    ));
    assert!(matches!(
        minimize(f, &[(f64::NAN, 1.0)], &o),
        Err(BoError::NonFiniteBound { index: 0, .. })
    ));
    assert!(matches!(
        minimize(f, &[(0.0, f64::INFINITY)], &o),
        Err(BoError::NonFiniteBound { .. })
    ));
    for bad in [
        BoOptions {
            n_calls: 0,
            ..o.clone()
        },
        BoOptions {
            n_initial_points: 0,
            ..o.clone()
        },
        BoOptions {
            n_initial_points: 60,
            ..o.clone()
        },
        BoOptions {
            n_candidates: 0,
            ..o.clone()
        },
        BoOptions {
            xi: f64::NAN,
            ..o.clone()
        },
    ] {
        let e = minimize(f, &[(0.0, 1.0)], &bad).unwrap_err();
        assert!(matches!(e, BoError::InvalidOption(_)), "{e}");
    }
}

#[test]
fn nan_values_are_failed_evaluations() {
    // Undefined left of 0; the minimum at 0.5 must still be found.
    let f = |x: &[f64]| {
        if x[0] < 0.0 {
            f64::NAN
        } else {
            (x[0] - 0.5).powi(2)
        }
    };
    let r = minimize(f, &[(-1.0, 1.0)], &BoOptions::default()).unwrap();
    let failed = r.history.iter().filter(|e| e.value.is_none()).count();
    eprintln!(
        "NaN half: {failed} failed evaluations, best x = {:.4}",
        r.best_x[0]
    );
    assert!(failed > 0);
    assert!(
        r.history
            .iter()
            .all(|e| e.value.is_none() == (e.x[0] < 0.0))
    );
    assert!((r.best_x[0] - 0.5).abs() < 0.02, "{:?}", r.best_x);
    // Infinity also counts as a failure, and never as the best.
    let g = |x: &[f64]| if x[0] > 0.9 { f64::NEG_INFINITY } else { x[0] };
    let r = minimize(
        g,
        &[(0.0, 1.0)],
        &BoOptions {
            n_calls: 15,
            ..BoOptions::default()
        },
    )
    .unwrap();
    assert!(r.best_value.is_finite());
    // Nothing but failures is an error.
    assert_eq!(
        minimize(
            |_| f64::NAN,
            &[(0.0, 1.0)],
            &BoOptions {
                n_calls: 12,
                ..BoOptions::default()
            }
        ),
        Err(BoError::AllEvaluationsFailed(12))
    );
}

#[test]
fn history_serialises() {
    let f = |x: &[f64]| if x[0] < 0.5 { f64::NAN } else { x[0] };
    let r = minimize(
        f,
        &[(0.0, 1.0)],
        &BoOptions {
            n_calls: 12,
            ..BoOptions::default()
        },
    )
    .unwrap();
    let json = serde_json::to_string(&r).unwrap();
    assert!(json.contains("\"value\":null"));
    let back: screwsplat_manip::BoResult = serde_json::from_str(&json).unwrap();
    // serde_json's default float parsing may differ in the last bit.
    assert_eq!(back.history.len(), r.history.len());
    for (a, b) in back.history.iter().zip(&r.history) {
        assert_eq!(a.value.is_none(), b.value.is_none());
        assert!((a.x[0] - b.x[0]).abs() < 1e-15);
    }
}
