//! The options of an exact GP that are not the kernel: the observation noise σ_n² of eq. 9, how the
//! hyperparameters are fitted (eq. 12), and the size limits checked before a fit starts.

use serde::{Deserialize, Serialize};

use crate::error::{GpError, Result};
use crate::kernel::{check_bounds, check_positive};

/// The observation noise σ_n² of eq. 9 (linear space).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Noise {
    /// σ_n² is held at this value (scikit-learn's `alpha`).
    Fixed(f64),
    /// σ_n² starts at `init` and is fitted by maximising eq. 12 within `bounds` (scikit-learn's `WhiteKernel`).
    Fitted {
        /// Initial value.
        init: f64,
        /// Bounds, linear space.
        bounds: (f64, f64),
    },
}

impl Noise {
    pub(crate) fn validate(&self) -> Result<()> {
        match *self {
            Noise::Fixed(v) => check_positive("noise", v),
            Noise::Fitted { init, bounds } => {
                check_positive("noise", init)?;
                check_bounds("noise", bounds)
            }
        }
    }
    pub(crate) fn value(&self) -> f64 {
        match *self {
            Noise::Fixed(v) => v,
            Noise::Fitted { init, .. } => init,
        }
    }
    pub(crate) fn is_fitted(&self) -> bool {
        matches!(self, Noise::Fitted { .. })
    }
}

/// The most training points an exact GP takes. Its n × n matrices (K_y, its Cholesky factor, K_y⁻¹ for
/// eq. 12's gradient) take 3 × 8n² bytes, 400 MB at this n, and each L-BFGS iteration factorises K_y (n³/3
/// flops, seconds per iteration at this n on one core; a 1000-pair fit took 1.5–5 min on a 2-core machine).
/// More demonstrations go to the local GP ([`crate::LocalGp`], `docs/gp.md`), whose advice costs O(leaf) per
/// query at any n.
pub const MAX_EXACT_POINTS: usize = 4096;
/// The most extra starts of a fit ([`FitOptions::n_restarts`]): each is a whole L-BFGS run; scikit-learn's
/// examples use 0–10.
pub const MAX_N_RESTARTS: usize = 1000;
/// The most L-BFGS iterations per start ([`FitOptions::max_iters`]); the fits here converge in tens to hundreds.
pub const MAX_ITERS: u64 = 100_000;

/// How hyperparameters are fitted. Omitted fields take the defaults when read (a spec's or a Python caller's
/// partial table); a misspelt one is an error.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FitOptions {
    /// Maximise the log marginal likelihood (eq. 12); `false` keeps the kernel's θ as given.
    pub optimize: bool,
    /// L-BFGS iteration budget per start.
    pub max_iters: u64,
    /// Extra starts, drawn uniformly in log space within the bounds (scikit-learn's `n_restarts_optimizer`).
    pub n_restarts: usize,
    /// Seed of the restart draws: same seed, same fit.
    pub seed: u64,
    /// Stop when the gradient norm (in the optimiser's coordinates) falls below this.
    pub tol_grad: f64,
}

impl FitOptions {
    /// Checks the fields against what a fit can afford ([`MAX_N_RESTARTS`], [`MAX_ITERS`]) and `tol_grad`
    /// (finite, ≥ 0): what a fit would refuse, for a caller that wants to refuse it before any work starts.
    pub fn validate(&self) -> Result<()> {
        if self.n_restarts > MAX_N_RESTARTS {
            return Err(GpError::InvalidHyperparameter {
                name: "n_restarts".into(),
                value: self.n_restarts as f64,
                hint: "at most 1000 extra starts (each is a whole L-BFGS run; 0-10 is usual)",
            });
        }
        if self.optimize && !(1..=MAX_ITERS).contains(&self.max_iters) {
            return Err(GpError::InvalidHyperparameter {
                name: "max_iters".into(),
                value: self.max_iters as f64,
                hint: "give the optimiser 1 to 100000 iterations per start, or set optimize = false",
            });
        }
        if !(self.tol_grad.is_finite() && self.tol_grad >= 0.0) {
            return Err(GpError::InvalidHyperparameter {
                name: "tol_grad".into(),
                value: self.tol_grad,
                hint: "a finite gradient tolerance >= 0 (the default is 1e-9)",
            });
        }
        Ok(())
    }
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            optimize: true,
            max_iters: 200,
            n_restarts: 0,
            seed: 0,
            tol_grad: 1e-9,
        }
    }
}
