//! Bayesian optimisation of a black-box objective over a box, the way the
//! paper chooses joint values (scikit-optimize's `gp_minimize` with Expected
//! Improvement, 50 evaluations of which the first 10 are random).
//!
//! The surrogate is a Gaussian process with an anisotropic Matern 5/2 kernel
//! on inputs normalised to the unit box and outputs standardised to zero mean
//! and unit variance. Its hyperparameters (one length scale per dimension,
//! signal variance, noise variance) maximise the log marginal likelihood:
//! a log grid of isotropic starting points is scored, and the best two grid
//! points plus the previous iteration's optimum are refined by box-bounded
//! Nelder-Mead in log space. The next point maximises Expected Improvement
//! over dense uniform candidates, the best few refined by Nelder-Mead.
//!
//! An evaluation whose value is NaN or infinite counts as failed: it stays in
//! the history with `value: None`, never becomes the best, and is shown to
//! the surrogate with the worst finite value seen so far, so the search is
//! steered away from it rather than asked to repeat it.

use crate::linalg::Cholesky;
use crate::nelder_mead;
use rand::{Rng, SeedableRng, seq::SliceRandom};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Why an optimisation or a Gaussian-process fit cannot run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BoError {
    /// No dimensions were given.
    #[error("the search box has no dimensions")]
    EmptyBox,
    /// A bound is NaN or infinite.
    #[error("bound {index} is ({lo}, {hi}); both ends must be finite")]
    NonFiniteBound {
        /// Dimension of the bad bound.
        index: usize,
        /// Its lower end.
        lo: f64,
        /// Its upper end.
        hi: f64,
    },
    /// A bound's lower end is not below its upper end.
    #[error("bound {index} is ({lo}, {hi}); the lower end must be below the upper end")]
    EmptyInterval {
        /// Dimension of the bad bound.
        index: usize,
        /// Its lower end.
        lo: f64,
        /// Its upper end.
        hi: f64,
    },
    /// An option is out of range.
    #[error("invalid option: {0}")]
    InvalidOption(String),
    /// Every evaluation of the objective returned a non-finite value.
    #[error("all {0} evaluations of the objective returned NaN or infinity")]
    AllEvaluationsFailed(usize),
    /// Gaussian-process training data are unusable.
    #[error("invalid training data: {0}")]
    InvalidData(String),
    /// The kernel matrix could not be factored even with jitter.
    #[error("the kernel matrix is not positive definite for the given hyperparameters")]
    NotPositiveDefinite,
}

/// How the first, random evaluations are placed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InitialDesign {
    /// One point per stratum in every dimension (better coverage than
    /// independent draws for the same count).
    LatinHypercube,
    /// Independent uniform draws.
    Uniform,
}

/// Settings of [`minimize`]; the defaults are the paper's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BoOptions {
    /// Total number of objective evaluations (50).
    pub n_calls: usize,
    /// How many of them are random before the surrogate is used (10).
    pub n_initial_points: usize,
    /// Placement of the random evaluations.
    pub initial_design: InitialDesign,
    /// Fixes every random choice.
    pub seed: u64,
    /// Expected Improvement's exploration margin in standardised output
    /// units (0.01, as scikit-optimize).
    pub xi: f64,
    /// Uniform candidates scored per step (2000).
    pub n_candidates: usize,
    /// Best candidates refined by Nelder-Mead per step (5).
    pub n_refine: usize,
}

impl Default for BoOptions {
    fn default() -> Self {
        Self {
            n_calls: 50,
            n_initial_points: 10,
            initial_design: InitialDesign::LatinHypercube,
            seed: 0,
            xi: 0.01,
            n_candidates: 2000,
            n_refine: 5,
        }
    }
}

/// One objective evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// The point, in the caller's units.
    pub x: Vec<f64>,
    /// The value, `None` when the objective returned NaN or infinity.
    pub value: Option<f64>,
}

/// Outcome of [`minimize`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BoResult {
    /// The evaluated point with the lowest value.
    pub best_x: Vec<f64>,
    /// Its value.
    pub best_value: f64,
    /// Every evaluation in order.
    pub history: Vec<Evaluation>,
}

/// Minimises `objective` over `bounds` (`(lo, hi)` per dimension) with
/// Bayesian optimisation; see the module notes for the method.
pub fn minimize<F: FnMut(&[f64]) -> f64>(
    mut objective: F,
    bounds: &[(f64, f64)],
    options: &BoOptions,
) -> Result<BoResult, BoError> {
    check_bounds(bounds)?;
    check_options(options)?;
    let d = bounds.len();
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let to_user = |u: &[f64]| -> Vec<f64> {
        u.iter()
            .zip(bounds)
            .map(|(&u, &(lo, hi))| (lo + u * (hi - lo)).clamp(lo, hi))
            .collect()
    };

    let initial = initial_design(
        options.initial_design,
        options.n_initial_points,
        d,
        &mut rng,
    );
    let mut unit_x: Vec<Vec<f64>> = Vec::with_capacity(options.n_calls);
    let mut values: Vec<Option<f64>> = Vec::with_capacity(options.n_calls);
    let mut history = Vec::with_capacity(options.n_calls);
    let mut hyper: Option<GpHyperparameters> = None;

    for call in 0..options.n_calls {
        let any_success = values.iter().any(Option::is_some);
        let u = if call < initial.len() {
            initial[call].clone()
        } else if !any_success {
            // Without one finite value there is nothing to model yet.
            (0..d).map(|_| rng.random::<f64>()).collect()
        } else {
            let worst = values
                .iter()
                .flatten()
                .fold(f64::NEG_INFINITY, |a, &b| a.max(b));
            let y: Vec<f64> = values.iter().map(|v| v.unwrap_or(worst)).collect();
            let gp = GaussianProcess::fit_from(&unit_x, &y, hyper.as_ref())?;
            hyper = Some(gp.hyper.clone());
            let best = values
                .iter()
                .flatten()
                .fold(f64::INFINITY, |a, &b| a.min(b));
            next_point(&gp, best, options, d, &mut rng)
        };
        let x = to_user(&u);
        let v = objective(&x);
        let value = v.is_finite().then_some(v);
        unit_x.push(u);
        values.push(value);
        history.push(Evaluation { x, value });
    }

    let (best_i, best_value) = values
        .iter()
        .enumerate()
        .filter_map(|(i, v)| v.map(|v| (i, v)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .ok_or(BoError::AllEvaluationsFailed(options.n_calls))?;
    Ok(BoResult {
        best_x: history[best_i].x.clone(),
        best_value,
        history,
    })
}

fn check_bounds(bounds: &[(f64, f64)]) -> Result<(), BoError> {
    if bounds.is_empty() {
        return Err(BoError::EmptyBox);
    }
    for (index, &(lo, hi)) in bounds.iter().enumerate() {
        if !(lo.is_finite() && hi.is_finite()) {
            return Err(BoError::NonFiniteBound { index, lo, hi });
        }
        if lo >= hi {
            return Err(BoError::EmptyInterval { index, lo, hi });
        }
    }
    Ok(())
}

fn check_options(o: &BoOptions) -> Result<(), BoError> {
    let bad = |m: String| Err(BoError::InvalidOption(m));
    if o.n_calls == 0 {
        return bad("n_calls must be at least 1".into());
    }
    if o.n_initial_points == 0 {
        return bad("n_initial_points must be at least 1 (the surrogate needs data)".into());
    }
    if o.n_initial_points > o.n_calls {
        return bad(format!(
            "n_initial_points ({}) exceeds n_calls ({})",
            o.n_initial_points, o.n_calls
        ));
    }
    if o.n_candidates == 0 {
        return bad("n_candidates must be at least 1".into());
    }
    if !(o.xi.is_finite() && o.xi >= 0.0) {
        return bad(format!("xi must be finite and non-negative, got {}", o.xi));
    }
    Ok(())
}

/// `n` points in the unit box `[0, 1]^d`.
fn initial_design(kind: InitialDesign, n: usize, d: usize, rng: &mut ChaCha8Rng) -> Vec<Vec<f64>> {
    match kind {
        InitialDesign::Uniform => (0..n)
            .map(|_| (0..d).map(|_| rng.random::<f64>()).collect())
            .collect(),
        InitialDesign::LatinHypercube => {
            let mut pts = vec![vec![0.0; d]; n];
            for k in 0..d {
                let mut strata: Vec<usize> = (0..n).collect();
                strata.shuffle(rng);
                for (p, s) in pts.iter_mut().zip(strata) {
                    p[k] = (s as f64 + rng.random::<f64>()) / n as f64;
                }
            }
            pts
        }
    }
}

/// The unit-box point maximising Expected Improvement.
fn next_point(
    gp: &GaussianProcess,
    best: f64,
    o: &BoOptions,
    d: usize,
    rng: &mut ChaCha8Rng,
) -> Vec<f64> {
    let xi = o.xi * gp.y_std;
    let mut scored: Vec<(f64, f64, Vec<f64>)> = (0..o.n_candidates)
        .map(|_| {
            let u: Vec<f64> = (0..d).map(|_| rng.random::<f64>()).collect();
            let (m, s) = gp.predict(&u);
            (expected_improvement(m, s, best, xi), m - 2.0 * s, u)
        })
        .collect();
    scored.sort_by(|a, b| b.0.total_cmp(&a.0));
    if scored[0].0 <= 0.0 {
        // EI underflows to zero everywhere once the surrogate is confident;
        // the lower confidence bound still ranks the candidates.
        return scored
            .into_iter()
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|c| c.2)
            .unwrap_or_else(|| vec![0.5; d]);
    }
    let lo = vec![0.0; d];
    let hi = vec![1.0; d];
    let step = vec![0.05; d];
    let mut best_u = scored[0].2.clone();
    let mut best_ei = scored[0].0;
    for (_, _, u0) in scored.iter().take(o.n_refine) {
        let neg_ei = |u: &[f64]| {
            let (m, s) = gp.predict(u);
            -expected_improvement(m, s, best, xi)
        };
        let (u, v) = nelder_mead::minimize(neg_ei, u0, &step, &lo, &hi, 60 + 40 * d, 1e-10);
        if -v > best_ei {
            best_ei = -v;
            best_u = u;
        }
    }
    best_u
}

/// Expected Improvement below `best` for a prediction `N(mean, std^2)`.
fn expected_improvement(mean: f64, std: f64, best: f64, xi: f64) -> f64 {
    let imp = best - mean - xi;
    if std <= 0.0 {
        return imp.max(0.0);
    }
    let z = imp / std;
    (imp * normal_cdf(z) + std * normal_pdf(z)).max(0.0)
}

fn normal_pdf(z: f64) -> f64 {
    (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt()
}

fn normal_cdf(z: f64) -> f64 {
    0.5 * erfc(-z / std::f64::consts::SQRT_2)
}

/// Complementary error function, Chebyshev fit with fractional error below
/// 1.2e-7 everywhere (Numerical Recipes `erfcc`), ample for ranking EI.
fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -z * z - 1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98
                                + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let r = t * poly.exp();
    if x >= 0.0 { r } else { 2.0 - r }
}

/// Hyperparameters of the Matern 5/2 Gaussian process, in the units of its
/// (normalised) inputs and standardised outputs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GpHyperparameters {
    /// One length scale per input dimension.
    pub length_scales: Vec<f64>,
    /// Prior variance of the latent function.
    pub signal_variance: f64,
    /// Observation noise variance.
    pub noise_variance: f64,
}

/// Search ranges of the hyperparameters (natural log of each bound is used).
/// Length scales span 1 % to 100x the unit box, as scikit-optimize's.
const LENGTH_RANGE: (f64, f64) = (1e-2, 1e2);
const SIGNAL_RANGE: (f64, f64) = (1e-2, 1e3);
/// A floor of 1e-6 keeps deterministic objectives well conditioned.
const NOISE_RANGE: (f64, f64) = (1e-6, 1.0);
/// Added to the kernel diagonal so near-duplicate inputs still factor.
const JITTER: f64 = 1e-10;

/// A Gaussian process regression with a Matern 5/2 kernel
/// `s2 (1 + sqrt5 r + 5 r^2 / 3) exp(-sqrt5 r)`, `r` the length-scaled
/// distance, plus white noise. Outputs are standardised internally;
/// predictions are returned in the caller's output units.
#[derive(Debug, Clone)]
pub struct GaussianProcess {
    x: Vec<Vec<f64>>,
    y_mean: f64,
    y_std: f64,
    hyper: GpHyperparameters,
    chol: Cholesky,
    alpha: Vec<f64>,
    lml: f64,
}

impl GaussianProcess {
    /// Fits to inputs `x` (best scaled to the unit box) and outputs `y`,
    /// choosing the hyperparameters by maximum marginal likelihood.
    pub fn fit(x: &[Vec<f64>], y: &[f64]) -> Result<Self, BoError> {
        Self::fit_from(x, y, None)
    }

    /// Fits with fixed hyperparameters.
    pub fn fit_with(x: &[Vec<f64>], y: &[f64], hyper: &GpHyperparameters) -> Result<Self, BoError> {
        let (ys, mean, std) = standardise(x, y)?;
        let d = x[0].len();
        let ok = hyper.length_scales.len() == d
            && hyper
                .length_scales
                .iter()
                .all(|l| l.is_finite() && *l > 0.0)
            && hyper.signal_variance.is_finite()
            && hyper.signal_variance > 0.0
            && hyper.noise_variance.is_finite()
            && hyper.noise_variance >= 0.0;
        if !ok {
            return Err(BoError::InvalidData(format!(
                "hyperparameters need {d} positive finite length scales, positive signal and non-negative noise variance, got {hyper:?}"
            )));
        }
        Self::build(x, &ys, mean, std, hyper.clone()).ok_or(BoError::NotPositiveDefinite)
    }

    fn fit_from(
        x: &[Vec<f64>],
        y: &[f64],
        warm: Option<&GpHyperparameters>,
    ) -> Result<Self, BoError> {
        let (ys, mean, std) = standardise(x, y)?;
        let d = x[0].len();
        let lml_of = |p: &[f64]| -> f64 {
            let h = unpack(p, d);
            match kernel_cholesky(x, &h) {
                Some(c) => log_marginal(&c, &ys).0,
                None => f64::NEG_INFINITY,
            }
        };
        // Grid of isotropic starting points in log space.
        let mut grid: Vec<(f64, Vec<f64>)> = Vec::new();
        for &l in &[0.05, 0.15, 0.5, 1.5] {
            for &s in &[0.5, 1.0, 2.0] {
                for &n in &[1e-6, 1e-3, 1e-1] {
                    let mut p = vec![f64::ln(l); d];
                    p.push(f64::ln(s));
                    p.push(f64::ln(n));
                    grid.push((lml_of(&p), p));
                }
            }
        }
        grid.sort_by(|a, b| b.0.total_cmp(&a.0));
        let mut starts: Vec<Vec<f64>> = grid.into_iter().take(2).map(|g| g.1).collect();
        if let Some(w) = warm.filter(|w| w.length_scales.len() == d) {
            starts.push(pack(w));
        }
        let mut lo = vec![LENGTH_RANGE.0.ln(); d];
        lo.extend([SIGNAL_RANGE.0.ln(), NOISE_RANGE.0.ln()]);
        let mut hi = vec![LENGTH_RANGE.1.ln(); d];
        hi.extend([SIGNAL_RANGE.1.ln(), NOISE_RANGE.1.ln()]);
        let step = vec![0.5; d + 2];
        let mut best: Option<(f64, Vec<f64>)> = None;
        for s in starts {
            let (p, v) =
                nelder_mead::minimize(|p| -lml_of(p), &s, &step, &lo, &hi, 150 + 50 * d, 1e-9);
            if best.as_ref().is_none_or(|b| -v > b.0) {
                best = Some((-v, p));
            }
        }
        let hyper = best
            .filter(|b| b.0.is_finite())
            .map(|b| unpack(&b.1, d))
            // Every candidate failed to factor: the largest noise always
            // factors unless the data are degenerate.
            .unwrap_or(GpHyperparameters {
                length_scales: vec![0.5; d],
                signal_variance: 1.0,
                noise_variance: NOISE_RANGE.1,
            });
        Self::build(x, &ys, mean, std, hyper).ok_or(BoError::NotPositiveDefinite)
    }

    fn build(
        x: &[Vec<f64>],
        ys: &[f64],
        y_mean: f64,
        y_std: f64,
        hyper: GpHyperparameters,
    ) -> Option<Self> {
        let chol = kernel_cholesky(x, &hyper)?;
        let (lml, alpha) = log_marginal(&chol, ys);
        Some(Self {
            x: x.to_vec(),
            y_mean,
            y_std,
            hyper,
            chol,
            alpha,
            lml,
        })
    }

    /// Posterior mean and standard deviation of the latent function at `x`
    /// (noise excluded), in output units. A point of the wrong dimension or
    /// with non-finite coordinates predicts the prior.
    pub fn predict(&self, x: &[f64]) -> (f64, f64) {
        let prior_std = self.hyper.signal_variance.sqrt() * self.y_std;
        if x.len() != self.hyper.length_scales.len() || x.iter().any(|v| !v.is_finite()) {
            return (self.y_mean, prior_std);
        }
        let mut k: Vec<f64> = self.x.iter().map(|xi| kernel(xi, x, &self.hyper)).collect();
        let mean: f64 = k.iter().zip(&self.alpha).map(|(a, b)| a * b).sum();
        self.chol.solve_lower(&mut k);
        let var = (self.hyper.signal_variance - k.iter().map(|v| v * v).sum::<f64>()).max(0.0);
        (self.y_mean + mean * self.y_std, var.sqrt() * self.y_std)
    }

    /// The hyperparameters in use.
    pub fn hyperparameters(&self) -> &GpHyperparameters {
        &self.hyper
    }

    /// Log marginal likelihood of the standardised outputs.
    pub fn log_marginal_likelihood(&self) -> f64 {
        self.lml
    }
}

fn standardise(x: &[Vec<f64>], y: &[f64]) -> Result<(Vec<f64>, f64, f64), BoError> {
    if x.is_empty() {
        return Err(BoError::InvalidData("no training points".into()));
    }
    if x.len() != y.len() {
        return Err(BoError::InvalidData(format!(
            "{} inputs but {} outputs",
            x.len(),
            y.len()
        )));
    }
    let d = x[0].len();
    if d == 0 {
        return Err(BoError::InvalidData("inputs have no dimensions".into()));
    }
    for (i, xi) in x.iter().enumerate() {
        if xi.len() != d {
            return Err(BoError::InvalidData(format!(
                "input {i} has {} dimensions, expected {d}",
                xi.len()
            )));
        }
        if xi.iter().any(|v| !v.is_finite()) || !y[i].is_finite() {
            return Err(BoError::InvalidData(format!(
                "training point {i} is not finite"
            )));
        }
    }
    let n = y.len() as f64;
    let mean = y.iter().sum::<f64>() / n;
    let var = y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    // Constant outputs carry no scale; keep them as they are.
    let std = if var.sqrt() > 1e-12 * (1.0 + mean.abs()) {
        var.sqrt()
    } else {
        1.0
    };
    Ok((y.iter().map(|v| (v - mean) / std).collect(), mean, std))
}

fn pack(h: &GpHyperparameters) -> Vec<f64> {
    let mut p: Vec<f64> = h.length_scales.iter().map(|l| l.ln()).collect();
    p.push(h.signal_variance.ln());
    p.push(h.noise_variance.max(NOISE_RANGE.0).ln());
    p
}

fn unpack(p: &[f64], d: usize) -> GpHyperparameters {
    GpHyperparameters {
        length_scales: p[..d].iter().map(|v| v.exp()).collect(),
        signal_variance: p[d].exp(),
        noise_variance: p[d + 1].exp(),
    }
}

fn kernel(a: &[f64], b: &[f64], h: &GpHyperparameters) -> f64 {
    let r2: f64 = a
        .iter()
        .zip(b)
        .zip(&h.length_scales)
        .map(|((a, b), l)| ((a - b) / l).powi(2))
        .sum();
    let sr = (5.0 * r2).sqrt();
    h.signal_variance * (1.0 + sr + 5.0 * r2 / 3.0) * (-sr).exp()
}

fn kernel_cholesky(x: &[Vec<f64>], h: &GpHyperparameters) -> Option<Cholesky> {
    let n = x.len();
    let mut k = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..i {
            let v = kernel(&x[i], &x[j], h);
            k[i * n + j] = v;
            k[j * n + i] = v;
        }
        k[i * n + i] = h.signal_variance + h.noise_variance + JITTER;
    }
    Cholesky::new(&k, n)
}

/// Log marginal likelihood and `alpha = K^-1 y`.
fn log_marginal(c: &Cholesky, y: &[f64]) -> (f64, Vec<f64>) {
    let mut alpha = y.to_vec();
    c.solve(&mut alpha);
    let fit: f64 = y.iter().zip(&alpha).map(|(a, b)| a * b).sum();
    let n = y.len() as f64;
    let lml = -0.5 * fit - 0.5 * c.log_det() - 0.5 * n * (2.0 * std::f64::consts::PI).ln();
    (lml, alpha)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn erfc_matches_known_values() {
        // erfc(0) = 1, erfc(1) = 0.157299207, erfc(-0.5) = 1.520499878.
        assert!((erfc(0.0) - 1.0).abs() < 1e-7);
        assert!((erfc(1.0) - 0.157_299_207).abs() < 1e-7);
        assert!((erfc(-0.5) - 1.520_499_878).abs() < 1e-7);
    }

    #[test]
    fn gp_interpolates_and_is_uncertain_far_away() {
        let x: Vec<Vec<f64>> = (0..8).map(|i| vec![i as f64 / 7.0]).collect();
        let y: Vec<f64> = x.iter().map(|v| (6.0 * v[0]).sin()).collect();
        let gp = GaussianProcess::fit(&x, &y).unwrap();
        for (xi, yi) in x.iter().zip(&y) {
            let (m, _) = gp.predict(xi);
            assert!((m - yi).abs() < 1e-2, "{m} vs {yi}");
        }
        let (m, s_mid) = gp.predict(&[0.5 / 7.0]);
        assert!((m - (6.0f64 * 0.5 / 7.0).sin()).abs() < 0.05);
        let (_, s_far) = gp.predict(&[3.0]);
        assert!(s_far > 5.0 * s_mid);
    }

    #[test]
    fn gp_rejects_bad_data() {
        assert!(GaussianProcess::fit(&[], &[]).is_err());
        assert!(GaussianProcess::fit(&[vec![0.0], vec![1.0]], &[1.0]).is_err());
        assert!(GaussianProcess::fit(&[vec![0.0], vec![0.0, 1.0]], &[1.0, 2.0]).is_err());
        assert!(GaussianProcess::fit(&[vec![f64::NAN]], &[1.0]).is_err());
        let h = GpHyperparameters {
            length_scales: vec![-1.0],
            signal_variance: 1.0,
            noise_variance: 0.0,
        };
        assert!(GaussianProcess::fit_with(&[vec![0.0]], &[1.0], &h).is_err());
    }

    #[test]
    fn latin_hypercube_fills_every_stratum() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let pts = initial_design(InitialDesign::LatinHypercube, 10, 2, &mut rng);
        for k in 0..2 {
            let mut strata: Vec<usize> = pts.iter().map(|p| (p[k] * 10.0) as usize).collect();
            strata.sort();
            assert_eq!(strata, (0..10).collect::<Vec<_>>());
        }
    }
}
