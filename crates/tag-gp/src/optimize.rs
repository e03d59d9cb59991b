//! Hyperparameter fitting: maximise the log marginal likelihood of eq. 12 with its analytic gradient.
//!
//! The optimiser is a projected L-BFGS written here (bounds handled as L-BFGS-B does in spirit): a variable
//! on a bound whose gradient points outwards is held there, the quasi-Newton direction is computed on the
//! free variables with the two-loop recursion, and a backtracking (Armijo) line search runs along the
//! projected path. We first used argmin's unconstrained L-BFGS with a logistic change of variables for the
//! bounds; it stopped falsely when a line search jumped into the flat tail of the logistic (gradient ≈ 0
//! there), e.g. on the sparse-reach demonstrations (see `docs/gp.md`), so bounds are now handled directly.
//! Restarts are drawn uniformly in log space within the bounds from a seeded RNG.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{GpError, Result};
use crate::kernel::Kernel;
use crate::lml::{Scratch, Want, evaluate};
use crate::options::{FitOptions, Noise};
use crate::points::Points;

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

/// Relative decrease of the objective below which the optimiser stops (SciPy's L-BFGS-B `factr` = 1e7).
const FTOL: f64 = 1e7 * f64::EPSILON;
/// Memory of the L-BFGS approximation.
const MEMORY: usize = 10;

/// The minimiser's result: x, f(x), iterations, evaluations.
struct Minimum {
    x: Vec<f64>,
    f: f64,
    iterations: u64,
    evaluations: usize,
}

fn project(x: &mut [f64], bounds: &[(f64, f64)]) {
    for (v, &(lo, hi)) in x.iter_mut().zip(bounds) {
        *v = v.clamp(lo, hi);
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Minimises `f` within `bounds` from `x0` by projected L-BFGS.
fn minimise<F>(
    mut f: F,
    x0: &[f64],
    bounds: &[(f64, f64)],
    max_iters: u64,
    pgtol: f64,
) -> Result<Minimum>
where
    F: FnMut(&[f64]) -> Result<(f64, Vec<f64>)>,
{
    let p = x0.len();
    let mut x = x0.to_vec();
    project(&mut x, bounds);
    let (mut fx, mut g) = f(&x)?;
    let mut evaluations = 1;
    let (mut s_hist, mut y_hist): (Vec<Vec<f64>>, Vec<Vec<f64>>) = (Vec::new(), Vec::new());
    let mut iterations = 0;
    // A variable is held when it sits on a bound and the gradient pushes it outwards.
    let held = |x: &[f64], g: &[f64], i: usize| {
        (x[i] <= bounds[i].0 && g[i] > 0.0) || (x[i] >= bounds[i].1 && g[i] < 0.0)
    };
    while iterations < max_iters {
        let pg = (0..p)
            .map(|i| if held(&x, &g, i) { 0.0 } else { g[i].abs() })
            .fold(0.0, f64::max);
        if pg <= pgtol {
            break;
        }
        iterations += 1;
        // Two-loop recursion on the free variables.
        let free: Vec<bool> = (0..p).map(|i| !held(&x, &g, i)).collect();
        let mut q: Vec<f64> = (0..p).map(|i| if free[i] { g[i] } else { 0.0 }).collect();
        let mut alphas = vec![0.0; s_hist.len()];
        for k in (0..s_hist.len()).rev() {
            let rho = 1.0 / dot(&y_hist[k], &s_hist[k]);
            alphas[k] = rho * dot(&s_hist[k], &q);
            for i in 0..p {
                q[i] -= alphas[k] * y_hist[k][i];
            }
        }
        let gamma = match (s_hist.last(), y_hist.last()) {
            (Some(s), Some(y)) => dot(s, y) / dot(y, y),
            _ => 1.0 / g.iter().map(|v| v * v).sum::<f64>().sqrt().max(1.0),
        };
        for v in &mut q {
            *v *= gamma;
        }
        for k in 0..s_hist.len() {
            let rho = 1.0 / dot(&y_hist[k], &s_hist[k]);
            let beta = rho * dot(&y_hist[k], &q);
            for i in 0..p {
                q[i] += s_hist[k][i] * (alphas[k] - beta);
            }
        }
        let mut d: Vec<f64> = (0..p).map(|i| if free[i] { -q[i] } else { 0.0 }).collect();
        if dot(&d, &g) >= 0.0 {
            // Not a descent direction: restart from steepest descent.
            s_hist.clear();
            y_hist.clear();
            d = (0..p)
                .map(|i| if free[i] { -g[i] * gamma.abs() } else { 0.0 })
                .collect();
        }
        // Backtracking line search along the projected path.
        let mut t = 1.0;
        let mut accepted = None;
        for _ in 0..40 {
            let mut xn: Vec<f64> = x.iter().zip(&d).map(|(a, b)| a + t * b).collect();
            project(&mut xn, bounds);
            let step: Vec<f64> = xn.iter().zip(&x).map(|(a, b)| a - b).collect();
            if step.iter().all(|v| *v == 0.0) {
                break;
            }
            let slope = dot(&g, &step);
            let mut shrink = 0.5;
            match f(&xn) {
                Ok((fnew, gnew)) => {
                    evaluations += 1;
                    if fnew.is_finite() && fnew <= fx + 1e-4 * slope {
                        accepted = Some((xn, fnew, gnew, step));
                        break;
                    }
                    // Minimiser of the quadratic through f(0), f'(0) and f(step), kept in [0.1, 0.5].
                    let curv = fnew - fx - slope;
                    if fnew.is_finite() && curv > 0.0 {
                        shrink = (-slope / (2.0 * curv)).clamp(0.1, 0.5);
                    }
                }
                // A failed factorisation far out: shorten the step.
                Err(GpError::NotPositiveDefinite { .. }) => evaluations += 1,
                Err(e) => return Err(e),
            }
            t *= shrink;
        }
        let Some((xn, fnew, gnew, step)) = accepted else {
            break;
        };
        let yk: Vec<f64> = gnew.iter().zip(&g).map(|(a, b)| a - b).collect();
        if dot(&step, &yk) > 1e-10 * dot(&yk, &yk).max(1e-300) {
            if s_hist.len() == MEMORY {
                s_hist.remove(0);
                y_hist.remove(0);
            }
            s_hist.push(step);
            y_hist.push(yk);
        }
        let decrease = fx - fnew;
        x = xn;
        g = gnew;
        let converged = decrease <= FTOL * fx.abs().max(fnew.abs()).max(1.0);
        fx = fnew;
        if converged {
            break;
        }
    }
    Ok(Minimum {
        x,
        f: fx,
        iterations,
        evaluations,
    })
}

/// The full log-space bounds: the kernel's, then ln σ_n²'s if the noise is fitted.
fn all_bounds<K: Kernel>(kernel: &K, noise: &Noise) -> Vec<(f64, f64)> {
    let mut b = kernel.bounds();
    if let Noise::Fitted { bounds, .. } = noise {
        b.push((bounds.0.ln(), bounds.1.ln()));
    }
    b
}

/// Maximises eq. 12 from the kernel's θ and `fit.n_restarts` random starts; returns the best kernel θ,
/// ln σ_n² if the noise is fitted, and a report.
pub(crate) fn maximise_lml<K: Kernel>(
    kernel: &K,
    noise: &Noise,
    pts: &Points,
    y: &[f64],
    n_out: usize,
    fit: &FitOptions,
) -> Result<(Vec<f64>, Option<f64>, FitReport)> {
    let bounds = all_bounds(kernel, noise);
    let nk = kernel.n_theta();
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
    let mut scratch = Scratch::default();
    let mut objective = |theta: &[f64]| -> Result<(f64, Vec<f64>)> {
        let mut k = kernel.clone();
        k.set_theta(&theta[..nk])?;
        let sn2 = if noise.is_fitted() {
            theta[nk].exp()
        } else {
            noise.value()
        };
        let ev = evaluate(
            &k,
            sn2,
            pts,
            y,
            n_out,
            Want::Gradient {
                noise: noise.is_fitted(),
            },
            &mut scratch,
        )?;
        Ok((-ev.lml, ev.grad.iter().map(|g| -g).collect()))
    };
    let mut best: Option<(Vec<f64>, f64)> = None;
    let mut report = FitReport {
        starts: starts.len(),
        ..FitReport::default()
    };
    let mut last_err = String::new();
    for start in &starts {
        match minimise(&mut objective, start, &bounds, fit.max_iters, fit.tol_grad) {
            Ok(m) => {
                report.iterations += m.iterations;
                report.evaluations += m.evaluations;
                let lml = -m.f;
                if lml.is_finite() && best.as_ref().is_none_or(|(_, b)| lml > *b) {
                    best = Some((m.x, lml));
                }
            }
            Err(e) => last_err = e.to_string(),
        }
    }
    let (theta, lml) = best.ok_or(GpError::OptimisationFailed {
        starts: starts.len(),
        last: last_err,
    })?;
    report.lml = lml;
    Ok((
        theta[..nk].to_vec(),
        noise.is_fitted().then(|| theta[nk]),
        report,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn minimises_a_bounded_rosenbrock() {
        let rosen = |x: &[f64]| -> Result<(f64, Vec<f64>)> {
            let (a, b) = (x[0], x[1]);
            let f = (1.0 - a).powi(2) + 100.0 * (b - a * a).powi(2);
            Ok((
                f,
                vec![
                    -2.0 * (1.0 - a) - 400.0 * a * (b - a * a),
                    200.0 * (b - a * a),
                ],
            ))
        };
        let m = minimise(rosen, &[-1.2, 1.0], &[(-5.0, 5.0), (-5.0, 5.0)], 500, 1e-8).unwrap();
        assert!(
            (m.x[0] - 1.0).abs() < 1e-4 && (m.x[1] - 1.0).abs() < 1e-4,
            "{:?}",
            m.x
        );
        // With the optimum cut off by a bound, the answer is on the bound.
        let m = minimise(rosen, &[-1.2, 1.0], &[(-5.0, 0.5), (-5.0, 5.0)], 500, 1e-8).unwrap();
        assert!(
            (m.x[0] - 0.5).abs() < 1e-9 && (m.x[1] - 0.25).abs() < 1e-4,
            "{:?}",
            m.x
        );
    }
}
