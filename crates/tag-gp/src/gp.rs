//! Exact GP regression: eqs. 9–12 of the paper, with d outputs that share one kernel.
//!
//! Zero prior mean (Section III-C). The training targets of all outputs share K_y = K + σ_n²I, so one Cholesky
//! factorisation serves every output; the multi-output teacher model of eqs. 13–14 ([`crate::MultiOutputGp`])
//! uses one such GP per action component (the paper) or one for all (shared mode).

use faer::Mat;
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{GpError, Result, check_finite};
use crate::kernel::{Kernel, StationaryKernel, check_positive};
use crate::lml::{Scratch, Want, evaluate};
use crate::optimize::{self, FitReport};
use crate::options::{FitOptions, MAX_EXACT_POINTS, Noise};
use crate::points::Points;
use crate::simd;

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
