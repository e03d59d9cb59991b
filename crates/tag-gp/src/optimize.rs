//! Hyperparameter fitting: maximise the log marginal likelihood of eq. 12 with its analytic gradient.
//!
//! The optimiser is argmin's L-BFGS (More–Thuente line search). It is unconstrained, so the bounds are kept by
//! a smooth change of variables in each log-space coordinate: θ = lo + (hi − lo)·σ(u), with σ the logistic
//! function. The optimum inside the bounds is the same as scikit-learn's L-BFGS-B finds; an optimum on a bound
//! is approached asymptotically. Restarts are drawn uniformly in log space within the bounds from a seeded RNG.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use argmin::core::{CostFunction, Error as ArgminError, Executor, Gradient, State};
use argmin::solver::linesearch::MoreThuenteLineSearch;
use argmin::solver::quasinewton::LBFGS;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{GpError, Result};
use crate::gp::{FitOptions, Noise, evaluate};
use crate::kernel::Kernel;
use crate::points::Points;

/// The negative LML as a function of the unconstrained coordinates u.
struct Objective<'a, K: Kernel> {
    kernel: K,
    noise: &'a Noise,
    pts: &'a Points,
    y: &'a [f64],
    n_out: usize,
    bounds: Vec<(f64, f64)>,
    /// Last (u, cost, gradient): argmin asks for cost and gradient separately at the same point.
    cache: Mutex<Option<(Vec<f64>, f64, Vec<f64>)>>,
    /// Number of LML evaluations (each with its gradient).
    evals: AtomicUsize,
}

/// What the hyperparameter optimiser did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FitReport {
    /// Starts run (1 + restarts).
    pub starts: usize,
    /// L-BFGS iterations, summed over starts.
    pub iterations: u64,
    /// LML evaluations (each with its gradient), summed over starts.
    pub evaluations: usize,
    /// The best LML found.
    pub lml: f64,
}

fn sigmoid(u: f64) -> f64 {
    1.0 / (1.0 + (-u).exp())
}

/// Maps a log-space θ inside the bounds to u.
pub(crate) fn to_u(theta: &[f64], bounds: &[(f64, f64)]) -> Vec<f64> {
    theta
        .iter()
        .zip(bounds)
        .map(|(&t, &(lo, hi))| {
            let f = ((t - lo) / (hi - lo)).clamp(1e-12, 1.0 - 1e-12);
            (f / (1.0 - f)).ln()
        })
        .collect()
}

/// Maps u to log-space θ.
pub(crate) fn to_theta(u: &[f64], bounds: &[(f64, f64)]) -> Vec<f64> {
    u.iter()
        .zip(bounds)
        .map(|(&u, &(lo, hi))| lo + (hi - lo) * sigmoid(u))
        .collect()
}

impl<K: Kernel> Objective<'_, K> {
    fn cost_and_grad(&self, u: &[f64]) -> std::result::Result<(f64, Vec<f64>), ArgminError> {
        if let Some((cu, c, g)) = self.cache.lock().expect("cache lock").as_ref()
            && cu.as_slice() == u
        {
            return Ok((*c, g.clone()));
        }
        self.evals.fetch_add(1, Ordering::Relaxed);
        let theta = to_theta(u, &self.bounds);
        let nk = self.kernel.n_theta();
        let mut kernel = self.kernel.clone();
        kernel.set_theta(&theta[..nk])?;
        let noise = if self.noise.is_fitted() {
            theta[nk].exp()
        } else {
            self.noise.value()
        };
        let ev = evaluate(
            &kernel,
            noise,
            self.noise.is_fitted(),
            self.pts,
            self.y,
            self.n_out,
            true,
        )?;
        let grad: Vec<f64> = ev
            .grad
            .iter()
            .zip(u)
            .zip(&self.bounds)
            .map(|((g, &u), &(lo, hi))| {
                let s = sigmoid(u);
                -g * (hi - lo) * s * (1.0 - s)
            })
            .collect();
        let cost = -ev.lml;
        *self.cache.lock().expect("cache lock") = Some((u.to_vec(), cost, grad.clone()));
        Ok((cost, grad))
    }
}

impl<K: Kernel> CostFunction for Objective<'_, K> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, u: &Vec<f64>) -> std::result::Result<f64, ArgminError> {
        Ok(self.cost_and_grad(u)?.0)
    }
}

impl<K: Kernel> Gradient for Objective<'_, K> {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;
    fn gradient(&self, u: &Vec<f64>) -> std::result::Result<Vec<f64>, ArgminError> {
        Ok(self.cost_and_grad(u)?.1)
    }
}

/// The full log-space bounds: the kernel's, then ln σ_n²'s if the noise is fitted.
fn all_bounds<K: Kernel>(kernel: &K, noise: &Noise) -> Vec<(f64, f64)> {
    let mut b = kernel.bounds();
    if let Noise::Fitted { bounds, .. } = noise {
        b.push((bounds.0.ln(), bounds.1.ln()));
    }
    b
}

/// One L-BFGS run from log-space θ₀; returns (θ, LML).
fn run_once<K: Kernel>(
    obj: Objective<'_, K>,
    theta0: &[f64],
    fit: &FitOptions,
) -> Result<(Vec<f64>, f64, u64, usize)> {
    let bounds = obj.bounds.clone();
    let u0 = to_u(theta0, &bounds);
    let solver = LBFGS::new(MoreThuenteLineSearch::new(), 10)
        .with_tolerance_grad(fit.tol_grad)
        .and_then(|s| s.with_tolerance_cost(1e-12))
        .map_err(|e| GpError::OptimisationFailed {
            starts: 1,
            last: e.to_string(),
        })?;
    let res = Executor::new(obj, solver)
        .configure(|s| s.param(u0).max_iters(fit.max_iters))
        .run()
        .map_err(|e| GpError::OptimisationFailed {
            starts: 1,
            last: e.to_string(),
        })?;
    let evals = res
        .problem()
        .problem
        .as_ref()
        .map_or(0, |p| p.evals.load(Ordering::Relaxed));
    let state = res.state();
    let u = state
        .get_best_param()
        .cloned()
        .ok_or_else(|| GpError::OptimisationFailed {
            starts: 1,
            last: "no parameter returned".into(),
        })?;
    Ok((
        to_theta(&u, &bounds),
        -state.get_best_cost(),
        state.get_iter(),
        evals,
    ))
}

/// Maximises eq. 12 from the kernel's θ and `fit.n_restarts` random starts; returns the best kernel θ and,
/// if the noise is fitted, ln σ_n².
pub(crate) fn maximise_lml<K: Kernel>(
    kernel: &K,
    noise: &Noise,
    pts: &Points,
    y: &[f64],
    n_out: usize,
    fit: &FitOptions,
) -> Result<(Vec<f64>, Option<f64>, FitReport)> {
    let bounds = all_bounds(kernel, noise);
    let mut theta0 = kernel.theta();
    if noise.is_fitted() {
        theta0.push(noise.value().ln());
    }
    let mut starts = vec![theta0];
    let mut rng = ChaCha8Rng::seed_from_u64(fit.seed);
    for _ in 0..fit.n_restarts {
        starts.push(
            bounds
                .iter()
                .map(|&(lo, hi)| rng.random_range(lo..hi))
                .collect(),
        );
    }
    let mut best: Option<(Vec<f64>, f64)> = None;
    let mut report = FitReport {
        starts: starts.len(),
        ..FitReport::default()
    };
    let mut last_err = String::new();
    for start in &starts {
        let obj = Objective {
            kernel: kernel.clone(),
            noise,
            pts,
            y,
            n_out,
            bounds: bounds.clone(),
            cache: Mutex::new(None),
            evals: AtomicUsize::new(0),
        };
        match run_once(obj, start, fit) {
            Ok((theta, lml, iters, evals)) if lml.is_finite() => {
                report.iterations += iters;
                report.evaluations += evals;
                if best.as_ref().is_none_or(|(_, b)| lml > *b) {
                    best = Some((theta, lml));
                }
            }
            Ok((_, lml, _, _)) => last_err = format!("non-finite LML {lml}"),
            Err(e) => last_err = e.to_string(),
        }
    }
    let (theta, lml) = best.ok_or(GpError::OptimisationFailed {
        starts: starts.len(),
        last: last_err,
    })?;
    report.lml = lml;
    let nk = kernel.n_theta();
    Ok((
        theta[..nk].to_vec(),
        noise.is_fitted().then(|| theta[nk]),
        report,
    ))
}
