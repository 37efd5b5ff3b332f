//! Box-constrained Nelder-Mead, used where the objective is cheap but has no
//! gradient we want to derive: Gaussian-process hyperparameters and the
//! acquisition function. Bounds are enforced by projecting every trial point
//! onto the box, which keeps the simplex feasible without penalty terms.

/// Minimises `f` from `x0` with initial simplex edge `step[i]` along axis
/// `i`, within `[lo, hi]`. Non-finite values count as `+inf` so a failed
/// evaluation is simply never preferred. Returns the best point and value.
pub(crate) fn minimize<F: FnMut(&[f64]) -> f64>(
    mut f: F,
    x0: &[f64],
    step: &[f64],
    lo: &[f64],
    hi: &[f64],
    max_evals: usize,
    ftol: f64,
) -> (Vec<f64>, f64) {
    let d = x0.len();
    let clamp = |x: &mut Vec<f64>| {
        for i in 0..d {
            x[i] = x[i].clamp(lo[i], hi[i]);
        }
    };
    let mut eval = |x: &[f64]| {
        let v = f(x);
        if v.is_finite() { v } else { f64::INFINITY }
    };
    let mut simplex: Vec<(Vec<f64>, f64)> = Vec::with_capacity(d + 1);
    let mut start = x0.to_vec();
    clamp(&mut start);
    let f0 = eval(&start);
    simplex.push((start.clone(), f0));
    for i in 0..d {
        let mut v = start.clone();
        // Step inwards when the start sits on the upper bound, so the simplex
        // never collapses onto a face.
        v[i] = if v[i] + step[i] <= hi[i] {
            v[i] + step[i]
        } else {
            v[i] - step[i]
        };
        clamp(&mut v);
        let fv = eval(&v);
        simplex.push((v, fv));
    }
    let mut evals = d + 1;
    while evals < max_evals {
        simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
        let best = simplex[0].1;
        let worst = simplex[d].1;
        if worst.is_finite() && (worst - best).abs() <= ftol * (1.0 + best.abs()) {
            break;
        }
        let mut centroid = vec![0.0; d];
        for (v, _) in &simplex[..d] {
            for i in 0..d {
                centroid[i] += v[i] / d as f64;
            }
        }
        let along = |t: f64| -> Vec<f64> {
            let mut p: Vec<f64> = (0..d)
                .map(|i| centroid[i] + t * (simplex[d].0[i] - centroid[i]))
                .collect();
            clamp(&mut p);
            p
        };
        let xr = along(-1.0);
        let fr = eval(&xr);
        evals += 1;
        if fr < simplex[0].1 {
            let xe = along(-2.0);
            let fe = eval(&xe);
            evals += 1;
            simplex[d] = if fe < fr { (xe, fe) } else { (xr, fr) };
        } else if fr < simplex[d - 1].1 {
            simplex[d] = (xr, fr);
        } else {
            let (xc, fc) = if fr < simplex[d].1 {
                let xc = along(-0.5);
                let fc = eval(&xc);
                (xc, fc)
            } else {
                let xc = along(0.5);
                let fc = eval(&xc);
                (xc, fc)
            };
            evals += 1;
            if fc < simplex[d].1.min(fr) {
                simplex[d] = (xc, fc);
            } else {
                // Shrink towards the best vertex.
                let b = simplex[0].0.clone();
                for (v, fv) in simplex.iter_mut().skip(1) {
                    for i in 0..d {
                        v[i] = b[i] + 0.5 * (v[i] - b[i]);
                    }
                    *fv = eval(v);
                }
                evals += d;
            }
        }
    }
    simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
    simplex.swap_remove(0)
}

#[cfg(test)]
mod tests {
    #[test]
    fn finds_a_bounded_minimum() {
        // Rosenbrock's minimum (1, 1) lies inside the box.
        let f = |x: &[f64]| (1.0 - x[0]).powi(2) + 100.0 * (x[1] - x[0] * x[0]).powi(2);
        let (x, v) = super::minimize(
            f,
            &[-1.0, 1.5],
            &[0.3, 0.3],
            &[-2.0, -2.0],
            &[2.0, 2.0],
            4000,
            1e-14,
        );
        assert!(v < 1e-8, "{x:?} {v}");
        // A minimum outside the box ends on its face.
        let g = |x: &[f64]| (x[0] - 3.0).powi(2) + x[1] * x[1];
        let (x, _) = super::minimize(
            g,
            &[0.0, 0.5],
            &[0.2, 0.2],
            &[-1.0, -1.0],
            &[1.0, 1.0],
            2000,
            1e-14,
        );
        assert!((x[0] - 1.0).abs() < 1e-6 && x[1].abs() < 1e-4, "{x:?}");
    }
}
