//! Exact GP regression: eqs. 9–12 of the paper, with d outputs that share one kernel.
//!
//! Zero prior mean (Section III-C). The training targets of all outputs share K_y = K + σ_n²I, so one Cholesky
//! factorisation serves every output; the multi-output teacher model of eqs. 13–14 ([`crate::MultiOutputGp`])
//! uses one such GP per action component (the paper) or one for all (shared mode).

use faer::linalg::solvers::{DenseSolveCore, Solve};
use faer::{Mat, Side};
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{GpError, Result, check_finite};
use crate::kernel::{Kernel, StationaryKernel, check_bounds, check_positive};
use crate::optimize::{self, FitReport};
use crate::points::Points;
use crate::simd;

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
    fn validate(&self) -> Result<()> {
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

/// Validated-on-fit parameters of an exact GP: a kernel, a noise model and fitting options.
#[derive(Clone, Debug)]
pub struct GpParams<K: Kernel = StationaryKernel> {
    /// The kernel, with its initial hyperparameters.
    pub kernel: K,
    /// σ_n²: fixed or fitted.
    pub noise: Noise,
    /// Optimiser options.
    pub fit: FitOptions,
}

impl<K: Kernel> GpParams<K> {
    /// A GP with this kernel, fixed noise 1e-10 (scikit-learn's default `alpha`) and default fitting options.
    pub fn new(kernel: K) -> Self {
        Self {
            kernel,
            noise: Noise::Fixed(1e-10),
            fit: FitOptions::default(),
        }
    }
    /// Sets the noise model.
    pub fn noise(mut self, noise: Noise) -> Self {
        self.noise = noise;
        self
    }
    /// Sets the fitting options.
    pub fn fit_options(mut self, fit: FitOptions) -> Self {
        self.fit = fit;
        self
    }

    /// Fits on `x` (n × dim, one state per row) and `y` (n × d, one output per column).
    pub fn fit(&self, x: &DMatrix<f64>, y: &DMatrix<f64>) -> Result<ExactGp<K>> {
        let pts = Points::from_matrix(x);
        let mut ycols = Vec::with_capacity(y.len());
        ycols.extend(y.iter()); // nalgebra is column-major: output c is contiguous.
        if y.nrows() != x.nrows() {
            return Err(GpError::DimensionMismatch {
                what: "rows of y vs rows of x",
                expected: x.nrows(),
                got: y.nrows(),
            });
        }
        self.fit_points(pts, ycols, y.ncols())
    }

    /// Fits on prepared points and targets stored output by output (`y[c * n + i]`).
    pub fn fit_points(&self, pts: Points, y: Vec<f64>, n_out: usize) -> Result<ExactGp<K>> {
        self.noise.validate()?;
        self.fit.validate()?;
        if pts.len() > MAX_EXACT_POINTS {
            return Err(GpError::TooManyPoints {
                n: pts.len(),
                max: MAX_EXACT_POINTS,
            });
        }
        validate_data(&pts, &y, n_out)?;
        self.kernel.check_input_dim(pts.dim())?;
        let mut kernel = self.kernel.clone();
        for (name, t) in kernel.theta_names().iter().zip(kernel.theta()) {
            check_positive(name, t.exp())?;
        }
        let mut noise = self.noise.value();
        let has_free = kernel.n_theta() > 0 || self.noise.is_fitted();
        let mut report = None;
        if self.fit.optimize && has_free {
            let (theta, log_noise, r) =
                optimize::maximise_lml(&kernel, &self.noise, &pts, &y, n_out, &self.fit)?;
            kernel.set_theta(&theta)?;
            if let Some(ln) = log_noise {
                noise = ln.exp();
            }
            report = Some(r);
        }
        let mut gp = ExactGp::from_parts(kernel, noise, self.noise, pts, y, n_out)?;
        gp.report = report;
        Ok(gp)
    }
}

fn validate_data(pts: &Points, y: &[f64], n_out: usize) -> Result<()> {
    if pts.is_empty() {
        return Err(GpError::EmptyData);
    }
    if pts.dim() == 0 {
        return Err(GpError::DimensionMismatch {
            what: "input dimension",
            expected: 1,
            got: 0,
        });
    }
    if n_out == 0 {
        return Err(GpError::DimensionMismatch {
            what: "number of outputs",
            expected: 1,
            got: 0,
        });
    }
    if y.len() != pts.len() * n_out {
        return Err(GpError::DimensionMismatch {
            what: "targets (n * outputs)",
            expected: pts.len() * n_out,
            got: y.len(),
        });
    }
    check_finite("x", pts.rows(), pts.dim())?;
    if let Some(i) = y.iter().position(|v| !v.is_finite()) {
        return Err(GpError::NonFinite {
            what: "y",
            row: i % pts.len(),
            col: i / pts.len(),
        });
    }
    Ok(())
}

/// What [`evaluate`] computes besides the LML.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Want {
    /// The LML and the factorisation (kept for predictions).
    Value,
    /// The LML and its gradient: the kernel's θ, and ln σ_n² too when `noise`.
    Gradient { noise: bool },
}

/// The result of evaluating eq. 12 at one θ.
pub(crate) struct Evaluation {
    pub lml: f64,
    /// ∂ lml / ∂θ: kernel components, then ln σ_n² if requested.
    pub grad: Vec<f64>,
    pub l: Mat<f64>,
    pub alpha: Vec<f64>,
    pub jitter: f64,
}

/// Buffers reused across the evaluations of one fit (the n × n Gram, weight and factorisation matrices),
/// so each evaluation does not zero and page in fresh memory.
pub(crate) struct Scratch {
    k: Vec<f64>,
    w: Vec<f64>,
    m: Mat<f64>,
}

impl Default for Scratch {
    fn default() -> Self {
        Self {
            k: Vec::new(),
            w: Vec::new(),
            m: Mat::new(),
        }
    }
}

/// Tries the Cholesky factorisation of K + σ_n²I, adding a growing jitter when it fails.
fn cholesky(
    k: &[f64],
    n: usize,
    noise: f64,
    m: &mut Mat<f64>,
) -> Result<(faer::linalg::solvers::Llt<f64>, f64)> {
    const TRIES: usize = 5;
    let mean_diag = (0..n).map(|i| k[i * n + i]).sum::<f64>() / n as f64;
    let mut jitter = 0.0;
    for attempt in 0..=TRIES {
        // Row j of the row-major lower triangle is column j of the upper triangle: copy it and factorise
        // from the upper side (faer reads only that triangle).
        if m.nrows() != n || m.ncols() != n {
            *m = Mat::zeros(n, n);
        }
        for j in 0..n {
            m.col_as_slice_mut(j)[..=j].copy_from_slice(&k[j * n..j * n + j + 1]);
            m[(j, j)] += noise + jitter;
        }
        if let Ok(llt) = m.llt(Side::Upper) {
            return Ok((llt, jitter));
        }
        if attempt < TRIES {
            jitter = if jitter == 0.0 {
                1e-10 * mean_diag.max(1e-300)
            } else {
                jitter * 10.0
            };
        }
    }
    Err(GpError::NotPositiveDefinite {
        noise,
        max_jitter: jitter,
        suggested: (noise + jitter) * 10.0,
    })
}

/// Log marginal likelihood (eq. 12, summed over outputs) and, if `with_grad`, its gradient (Rasmussen &
/// Williams eq. 5.9): ∂/∂θ_p = ½ tr((ααᵀ − d K_y⁻¹) ∂K_y/∂θ_p).
pub(crate) fn evaluate<K: Kernel>(
    kernel: &K,
    noise: f64,
    pts: &Points,
    y: &[f64],
    n_out: usize,
    want: Want,
    scratch: &mut Scratch,
) -> Result<Evaluation> {
    let with_grad = matches!(want, Want::Gradient { .. });
    let noise_grad = matches!(want, Want::Gradient { noise: true });
    let n = pts.len();
    // Every entry read below is written first: the lower triangle of k, all of w.
    scratch.k.resize(n * n, 0.0);
    scratch.w.resize(n * n, 0.0);
    let Scratch { k, w, m } = scratch;
    kernel.fill_gram_lower(pts, k);
    let (llt, jitter) = cholesky(k, n, noise, m)?;
    let mut alpha_m = Mat::from_fn(n, n_out, |i, c| y[c * n + i]);
    llt.solve_in_place(alpha_m.as_mut());
    let mut alpha = vec![0.0; n * n_out];
    for c in 0..n_out {
        for i in 0..n {
            alpha[c * n + i] = alpha_m[(i, c)];
        }
    }
    // The factor is kept only when it is needed for predictions (not inside the optimiser).
    let l = if with_grad {
        Mat::new()
    } else {
        llt.L().to_owned()
    };
    let half_log_det: f64 = (0..n).map(|i| llt.L()[(i, i)].ln()).sum();
    let data_fit: f64 = y.iter().zip(&alpha).map(|(a, b)| a * b).sum();
    let lml = -0.5 * data_fit
        - n_out as f64 * half_log_det
        - 0.5 * (n * n_out) as f64 * (2.0 * std::f64::consts::PI).ln();
    let mut grad = Vec::new();
    if with_grad {
        let kinv = llt.inverse();
        // W = Σ_c α_c α_cᵀ − d K_y⁻¹, row-major (symmetric).
        let d = n_out as f64;
        w.par_chunks_mut(n).enumerate().for_each(|(j, wc)| {
            let kc = kinv.col_as_slice(j);
            for (wi, ki) in wc.iter_mut().zip(kc) {
                *wi = -d * ki;
            }
            for c in 0..n_out {
                let ac = &alpha[c * n..(c + 1) * n];
                let aj = ac[j];
                for (wi, ai) in wc.iter_mut().zip(ac) {
                    *wi += ai * aj;
                }
            }
        });
        grad = kernel
            .gram_gradient_dot_with_gram(pts, w, k)
            .into_iter()
            .map(|g| 0.5 * g)
            .collect();
        if noise_grad {
            let tr: f64 = (0..n).map(|i| w[i * n + i]).sum();
            grad.push(0.5 * noise * tr);
        }
    }
    Ok(Evaluation {
        lml,
        grad,
        l,
        alpha,
        jitter,
    })
}

/// A fitted exact GP. Predictions follow eq. 9 (mean) and eqs. 10–11 (variance, covariance).
#[derive(Clone, Debug)]
pub struct ExactGp<K: Kernel = StationaryKernel> {
    kernel: K,
    noise: f64,
    noise_spec: Noise,
    pts: Points,
    /// Targets, output by output: y[c * n + i].
    y: Vec<f64>,
    n_out: usize,
    /// α = K_y⁻¹ y, output by output.
    alpha: Vec<f64>,
    /// Cholesky factor L of K_y (faer, for batch solves).
    l: Mat<f64>,
    /// The same L, lower triangle packed row by row (for single-query forward substitution).
    l_packed: Vec<f64>,
    lml: f64,
    jitter: f64,
    report: Option<FitReport>,
}

/// Scratch space for allocation-free single-state predictions.
#[derive(Debug, Default, Clone)]
pub struct Workspace {
    k: Vec<f64>,
}

impl<K: Kernel> ExactGp<K> {
    /// Builds the GP at fixed hyperparameters (no optimisation): factorises K + σ_n²I.
    pub fn from_parts(
        kernel: K,
        noise: f64,
        noise_spec: Noise,
        pts: Points,
        y: Vec<f64>,
        n_out: usize,
    ) -> Result<Self> {
        check_positive("noise", noise)?;
        validate_data(&pts, &y, n_out)?;
        kernel.check_input_dim(pts.dim())?;
        let ev = evaluate(
            &kernel,
            noise,
            &pts,
            &y,
            n_out,
            Want::Value,
            &mut Scratch::default(),
        )?;
        let n = pts.len();
        let mut l_packed = Vec::with_capacity(n * (n + 1) / 2);
        for i in 0..n {
            for j in 0..=i {
                l_packed.push(ev.l[(i, j)]);
            }
        }
        Ok(Self {
            kernel,
            noise,
            noise_spec,
            pts,
            y,
            n_out,
            alpha: ev.alpha,
            l: ev.l,
            l_packed,
            lml: ev.lml,
            jitter: ev.jitter,
            report: None,
        })
    }

    /// What the optimiser did, when this GP was fitted with `optimize = true` (not kept by save/load).
    pub fn fit_report(&self) -> Option<&FitReport> {
        self.report.as_ref()
    }

    /// The fitted kernel.
    pub fn kernel(&self) -> &K {
        &self.kernel
    }
    /// The fitted noise σ_n².
    pub fn noise(&self) -> f64 {
        self.noise
    }
    /// The jitter that had to be added to the diagonal for the Cholesky factorisation (0 if none).
    pub fn jitter(&self) -> f64 {
        self.jitter
    }
    /// The log marginal likelihood (eq. 12, summed over outputs) at the fitted hyperparameters.
    pub fn log_marginal_likelihood(&self) -> f64 {
        self.lml
    }
    /// Number of training points.
    pub fn n_train(&self) -> usize {
        self.pts.len()
    }
    /// Input dimension.
    pub fn dim(&self) -> usize {
        self.pts.dim()
    }
    /// Number of outputs.
    pub fn n_outputs(&self) -> usize {
        self.n_out
    }
    /// The training inputs.
    pub fn points(&self) -> &Points {
        &self.pts
    }

    /// The full hyperparameter vector in log space: the kernel's θ, then ln σ_n² if the noise is fitted.
    pub fn theta(&self) -> Vec<f64> {
        let mut t = self.kernel.theta();
        if self.noise_spec.is_fitted() {
            t.push(self.noise.ln());
        }
        t
    }

    /// LML (eq. 12) and its gradient at another θ (same layout as [`ExactGp::theta`]) on this GP's data.
    pub fn log_marginal_likelihood_at(&self, theta: &[f64]) -> Result<(f64, Vec<f64>)> {
        let nk = self.kernel.n_theta();
        let expected = nk + usize::from(self.noise_spec.is_fitted());
        if theta.len() != expected {
            return Err(GpError::DimensionMismatch {
                what: "theta",
                expected,
                got: theta.len(),
            });
        }
        let mut k = self.kernel.clone();
        k.set_theta(&theta[..nk])?;
        let noise = if self.noise_spec.is_fitted() {
            theta[nk].exp()
        } else {
            self.noise
        };
        let want = Want::Gradient {
            noise: self.noise_spec.is_fitted(),
        };
        let ev = evaluate(
            &k,
            noise,
            &self.pts,
            &self.y,
            self.n_out,
            want,
            &mut Scratch::default(),
        )?;
        Ok((ev.lml, ev.grad))
    }

    fn check_query(&self, q: &[f64]) -> Result<()> {
        if q.len() != self.dim() {
            return Err(GpError::DimensionMismatch {
                what: "query state",
                expected: self.dim(),
                got: q.len(),
            });
        }
        check_finite("query state", q, q.len())
    }

    /// Mean of every output (eq. 9) into `mean` and the variance (eq. 10) as the return value, for one state;
    /// allocation-free once `ws` has grown.
    pub fn predict_with(&self, q: &[f64], ws: &mut Workspace, mean: &mut [f64]) -> Result<f64> {
        self.check_query(q)?;
        if mean.len() != self.n_out {
            return Err(GpError::DimensionMismatch {
                what: "mean output buffer",
                expected: self.n_out,
                got: mean.len(),
            });
        }
        let n = self.n_train();
        ws.k.resize(n, 0.0);
        let k = &mut ws.k[..n];
        self.kernel.fill_cross(&self.pts, q, k);
        for (c, m) in mean.iter_mut().enumerate() {
            *m = simd::dot(k, &self.alpha[c * n..(c + 1) * n]);
        }
        simd::forward_sub(&self.l_packed, k);
        let v2 = simd::dot(k, k);
        Ok((self.kernel.diag(q) - v2).max(0.0))
    }

    /// Mean of every output and the variance for one state.
    pub fn predict(&self, q: &[f64]) -> Result<(Vec<f64>, f64)> {
        let mut mean = vec![0.0; self.n_out];
        let var = self.predict_with(q, &mut Workspace::default(), &mut mean)?;
        Ok((mean, var))
    }

    /// k(S, Q) for the rows of `q`, column j = k(s_*) of query j (column-major n × m, filled in parallel),
    /// the means k(S, Q)ᵀ α (m × d), and V = L⁻¹ k(S, Q) (in place of the cross-covariances).
    fn cross_solve(&self, q: &DMatrix<f64>) -> Result<(Points, Mat<f64>, Vec<f64>)> {
        if q.ncols() != self.dim() {
            return Err(GpError::DimensionMismatch {
                what: "query columns",
                expected: self.dim(),
                got: q.ncols(),
            });
        }
        let qp = Points::from_matrix(q);
        check_finite("query states", qp.rows(), qp.dim().max(1))?;
        let (n, m) = (self.n_train(), qp.len());
        let mut v = vec![0.0; n * m];
        v.par_chunks_mut(n.max(1))
            .enumerate()
            .for_each(|(j, col)| self.kernel.fill_cross(&self.pts, qp.row(j), col));
        let alpha = faer::MatRef::from_column_major_slice(&self.alpha, n, self.n_out);
        let mean = faer::MatRef::from_column_major_slice(&v, n, m).transpose() * alpha;
        faer::linalg::triangular_solve::solve_lower_triangular_in_place(
            self.l.as_ref(),
            faer::MatMut::from_column_major_slice_mut(&mut v, n, m),
            faer::get_global_parallelism(),
        );
        Ok((qp, mean, v))
    }

    /// Batch prediction: means (m × d) and variances (m) for the rows of `q`, with BLAS-3 solves.
    pub fn predict_batch(&self, q: &DMatrix<f64>) -> Result<(DMatrix<f64>, DVector<f64>)> {
        let (qp, mean, v) = self.cross_solve(q)?;
        let (n, m) = (self.n_train(), qp.len());
        let means = DMatrix::from_fn(m, self.n_out, |j, c| mean[(j, c)]);
        let vars = DVector::from_fn(m, |j, _| {
            let s = simd::dot(&v[j * n..(j + 1) * n], &v[j * n..(j + 1) * n]);
            (self.kernel.diag(qp.row(j)) - s).max(0.0)
        });
        Ok((means, vars))
    }

    /// Full predictive covariance (eq. 11) between the rows of `q`: k(Q, Q) − k(Q, S) K_y⁻¹ k(S, Q).
    pub fn predict_covariance(&self, q: &DMatrix<f64>) -> Result<DMatrix<f64>> {
        let (qp, _mean, v) = self.cross_solve(q)?;
        let (n, m) = (self.n_train(), qp.len());
        let v = faer::MatRef::from_column_major_slice(&v, n, m);
        let vtv = v.transpose() * v;
        Ok(DMatrix::from_fn(m, m, |a, b| {
            self.kernel.eval(qp.row(a), qp.row(b)) - vtv[(a, b)]
        }))
    }

    /// Serialises hyperparameters and training data (JSON); the factorisation is redone on load.
    pub fn to_json(&self) -> Result<String>
    where
        K: Serialize,
    {
        let saved = SavedGp {
            format: FORMAT.into(),
            kernel: self.kernel.clone(),
            noise: self.noise,
            noise_spec: self.noise_spec,
            dim: self.dim(),
            n_outputs: self.n_out,
            x: self.pts.rows().to_vec(),
            y: self.y.clone(),
        };
        serde_json::to_string(&saved).map_err(|e| GpError::Malformed(e.to_string()))
    }

    /// Loads a model written by [`ExactGp::to_json`], validating it and re-factorising K_y.
    pub fn from_json(s: &str) -> Result<Self>
    where
        K: for<'de> Deserialize<'de>,
    {
        let saved: SavedGp<K> =
            serde_json::from_str(s).map_err(|e| GpError::Malformed(e.to_string()))?;
        if saved.format != FORMAT {
            return Err(GpError::Malformed(format!(
                "unknown format {:?}, expected {FORMAT:?}",
                saved.format
            )));
        }
        if saved.dim == 0 || !saved.x.len().is_multiple_of(saved.dim) {
            return Err(GpError::Malformed(format!(
                "{} inputs do not split into rows of dimension {}",
                saved.x.len(),
                saved.dim
            )));
        }
        saved.noise_spec.validate()?;
        let pts = Points::from_rows(saved.x, saved.dim);
        Self::from_parts(
            saved.kernel,
            saved.noise,
            saved.noise_spec,
            pts,
            saved.y,
            saved.n_outputs,
        )
    }

    /// Writes [`ExactGp::to_json`] to a file atomically (temporary file, then rename).
    pub fn save(&self, path: &std::path::Path) -> Result<()>
    where
        K: Serialize,
    {
        crate::io::write_atomic(path, &self.to_json()?)
    }

    /// Reads a file written by [`ExactGp::save`].
    pub fn load(path: &std::path::Path) -> Result<Self>
    where
        K: for<'de> Deserialize<'de>,
    {
        Self::from_json(&crate::io::read(path)?)
    }
}

const FORMAT: &str = "tag-gp/exact/1";

#[derive(Serialize, Deserialize)]
struct SavedGp<K> {
    format: String,
    kernel: K,
    noise: f64,
    noise_spec: Noise,
    dim: usize,
    n_outputs: usize,
    /// Row-major n × dim.
    x: Vec<f64>,
    /// Output by output, n each.
    y: Vec<f64>,
}
