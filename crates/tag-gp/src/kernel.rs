//! Covariance functions: the squared exponential of eq. 7 and the Matérn family of eq. 8.
//!
//! Hyperparameters follow scikit-learn's convention: one flat vector `theta` of natural logarithms of the
//! positive hyperparameters, with bounds in the same log space. Gradients are taken with respect to `theta`.

use nalgebra::DMatrix;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{GpError, Result};
use crate::points::Points;

/// A covariance function k(s, s') with hyperparameters in log space.
///
/// Only [`Kernel::eval`], [`Kernel::eval_gradient`], the `theta` accessors and [`Kernel::bounds`] are required;
/// the matrix methods have generic defaults that a kernel may override with faster code.
pub trait Kernel: Clone + std::fmt::Debug + Send + Sync {
    /// The hyperparameters as natural logarithms, e.g. `[ln l]` for an isotropic squared exponential.
    fn theta(&self) -> Vec<f64>;
    /// Sets the hyperparameters from log space; errors on a wrong length or a non-finite value.
    fn set_theta(&mut self, theta: &[f64]) -> Result<()>;
    /// Bounds of each `theta` component, in log space (`(ln low, ln high)`).
    fn bounds(&self) -> Vec<(f64, f64)>;
    /// Human-readable names of the `theta` components (`"length_scale"`, ...).
    fn theta_names(&self) -> Vec<String>;
    /// k(a, b).
    fn eval(&self, a: &[f64], b: &[f64]) -> f64;
    /// k(a, a).
    fn diag(&self, a: &[f64]) -> f64 {
        self.eval(a, a)
    }
    /// k(a, b) and ∂k(a, b)/∂θ_p for every `theta` component p, written into `grad`.
    fn eval_gradient(&self, a: &[f64], b: &[f64], grad: &mut [f64]) -> f64;

    /// Checks that the kernel can act on inputs of dimension `dim` (e.g. the number of ARD length-scales).
    fn check_input_dim(&self, dim: usize) -> Result<()> {
        let _ = dim;
        Ok(())
    }

    /// Number of hyperparameters.
    fn n_theta(&self) -> usize {
        self.theta().len()
    }

    /// Fills `out` (row-major n × n) with the Gram matrix K_ij = k(x_i, x_j) of the points.
    fn fill_gram(&self, pts: &Points, out: &mut [f64]) {
        let n = pts.len();
        for i in 0..n {
            for j in 0..=i {
                let v = self.eval(pts.row(i), pts.row(j));
                out[i * n + j] = v;
                out[j * n + i] = v;
            }
        }
    }

    /// Fills at least the lower triangle (j ≤ i) of the row-major n × n buffer `out` with K_ij; entries
    /// above the diagonal are unspecified. This is all the factorisation and the gradient read.
    fn fill_gram_lower(&self, pts: &Points, out: &mut [f64]) {
        self.fill_gram(pts, out)
    }

    /// Σ_ij W_ij ∂K_ij/∂θ_p for every p, for a symmetric row-major n × n weight matrix W (only its lower
    /// triangle is read).
    ///
    /// This is the contraction the LML gradient of eq. 12 needs; computing it without materialising the
    /// n × n × p gradient tensor is what makes fitting fast.
    fn gram_gradient_dot(&self, pts: &Points, w: &[f64]) -> Vec<f64> {
        let n = pts.len();
        let p = self.n_theta();
        let mut acc = vec![0.0; p];
        let mut g = vec![0.0; p];
        for i in 0..n {
            for j in 0..=i {
                self.eval_gradient(pts.row(i), pts.row(j), &mut g);
                let wij = if i == j {
                    w[i * n + j]
                } else {
                    2.0 * w[i * n + j]
                };
                for (a, gv) in acc.iter_mut().zip(&g) {
                    *a += wij * gv;
                }
            }
        }
        acc
    }

    /// Like [`Kernel::gram_gradient_dot`], given the Gram matrix `gram` (row-major n × n) at the same θ, which
    /// lets a kernel reuse its values instead of recomputing them.
    fn gram_gradient_dot_with_gram(&self, pts: &Points, w: &[f64], gram: &[f64]) -> Vec<f64> {
        let _ = gram;
        self.gram_gradient_dot(pts, w)
    }

    /// Fills `out[i] = k(x_i, q)` for every training point x_i (the vector k(s_*) of eq. 9).
    fn fill_cross(&self, pts: &Points, q: &[f64], out: &mut [f64]) {
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.eval(pts.row(i), q);
        }
    }

    /// The Gram matrix of the rows of `x` (n × dim, one point per row).
    fn gram(&self, x: &DMatrix<f64>) -> DMatrix<f64> {
        let pts = Points::from_matrix(x);
        let n = pts.len();
        let mut out = vec![0.0; n * n];
        self.fill_gram(&pts, &mut out);
        DMatrix::from_row_slice(n, n, &out)
    }

    /// ∂K/∂θ_p for every p: one n × n matrix per hyperparameter (log space).
    fn gram_gradient(&self, x: &DMatrix<f64>) -> Vec<DMatrix<f64>> {
        let pts = Points::from_matrix(x);
        let n = pts.len();
        let p = self.n_theta();
        let mut out = vec![DMatrix::zeros(n, n); p];
        let mut g = vec![0.0; p];
        for i in 0..n {
            for j in 0..=i {
                self.eval_gradient(pts.row(i), pts.row(j), &mut g);
                for (m, gv) in out.iter_mut().zip(&g) {
                    m[(i, j)] = *gv;
                    m[(j, i)] = *gv;
                }
            }
        }
        out
    }

    /// The cross-covariance matrix k(a_i, b_j) of the rows of `a` and `b`.
    fn cross(&self, a: &DMatrix<f64>, b: &DMatrix<f64>) -> DMatrix<f64> {
        let (pa, pb) = (Points::from_matrix(a), Points::from_matrix(b));
        DMatrix::from_fn(pa.len(), pb.len(), |i, j| self.eval(pa.row(i), pb.row(j)))
    }
}

/// The shape of a stationary kernel as a function of the scaled distance r = d(s, s')/l.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Family {
    /// Eq. 7: exp(−r²/2).
    SquaredExponential,
    /// Eq. 8 with ν = ½: exp(−r).
    Matern12,
    /// Eq. 8 with ν = 3⁄2: (1 + √3 r) exp(−√3 r).
    Matern32,
    /// Eq. 8 with ν = 5⁄2: (1 + √5 r + 5r²/3) exp(−√5 r).
    Matern52,
}

impl Family {
    /// g(r²) = k / σ_f² as a function of the squared scaled distance.
    #[inline(always)]
    pub fn value(self, r2: f64) -> f64 {
        match self {
            Family::SquaredExponential => (-0.5 * r2).exp(),
            Family::Matern12 => (-r2.sqrt()).exp(),
            Family::Matern32 => {
                let s = (3.0 * r2).sqrt();
                (1.0 + s) * (-s).exp()
            }
            Family::Matern52 => {
                let s = (5.0 * r2).sqrt();
                (1.0 + s + 5.0 * r2 / 3.0) * (-s).exp()
            }
        }
    }

    /// g(r²) and h(r) = −g'(r)/r, so that ∂k/∂ln l_d = σ_f² h(r) (Δ_d/l_d)² (and σ_f² h(r) r² isotropic).
    #[inline(always)]
    pub fn value_and_h(self, r2: f64) -> (f64, f64) {
        match self {
            Family::SquaredExponential => {
                let e = (-0.5 * r2).exp();
                (e, e)
            }
            Family::Matern12 => {
                let r = r2.sqrt();
                let e = (-r).exp();
                // h = e^{-r}/r; at r = 0 the factor (Δ/l)² is 0 too and the gradient is 0.
                (e, if r > 0.0 { e / r } else { 0.0 })
            }
            Family::Matern32 => {
                let s = (3.0 * r2).sqrt();
                let e = (-s).exp();
                ((1.0 + s) * e, 3.0 * e)
            }
            Family::Matern52 => {
                let s = (5.0 * r2).sqrt();
                let e = (-s).exp();
                ((1.0 + s + 5.0 * r2 / 3.0) * e, 5.0 / 3.0 * (1.0 + s) * e)
            }
        }
    }

    /// ν of eq. 8 (∞ for the squared exponential).
    pub fn nu(self) -> f64 {
        match self {
            Family::SquaredExponential => f64::INFINITY,
            Family::Matern12 => 0.5,
            Family::Matern32 => 1.5,
            Family::Matern52 => 2.5,
        }
    }
}

/// A validated positive hyperparameter with bounds, stored in linear space.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Param {
    /// The value (linear space, > 0).
    pub value: f64,
    /// Lower and upper bound (linear space, 0 < low < high).
    pub bounds: (f64, f64),
}

impl Param {
    /// A parameter with a value and linear-space bounds; errors on a non-positive value or bad bounds.
    pub fn new(name: &str, value: f64, bounds: (f64, f64)) -> Result<Self> {
        check_positive(name, value)?;
        check_bounds(name, bounds)?;
        Ok(Self { value, bounds })
    }
    fn log_bounds(&self) -> (f64, f64) {
        (self.bounds.0.ln(), self.bounds.1.ln())
    }
}

pub(crate) fn check_positive(name: &str, value: f64) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(GpError::InvalidHyperparameter {
            name: name.to_string(),
            value,
            hint: "it must be finite and > 0",
        })
    }
}

pub(crate) fn check_bounds(name: &str, (low, high): (f64, f64)) -> Result<()> {
    if low.is_finite() && high.is_finite() && low > 0.0 && low < high {
        Ok(())
    } else {
        Err(GpError::InvalidBounds {
            name: name.to_string(),
            low,
            high,
        })
    }
}

/// Default length-scale and amplitude bounds, as scikit-learn: (1e-5, 1e5).
pub const DEFAULT_BOUNDS: (f64, f64) = (1e-5, 1e5);

/// A stationary kernel k(s, s') = σ_f² g(r), r² = Σ_d ((s_d − s'_d)/l_d)².
///
/// The default is the paper's: one isotropic length-scale and no amplitude (σ_f² ≡ 1), so k(s, s) = 1 and the
/// posterior variance lies in [0, 1], which is what gives the paper's T_gp = 0.04 its meaning. The opt-in
/// extras — per-dimension (ARD) length-scales and a signal variance σ_f² — change that: with an amplitude the
/// prior variance is σ_f², so the variance scale and with it the meaning of T_gp change (see `docs/gp.md`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StationaryKernel {
    family: Family,
    /// One entry (isotropic) or one per input dimension (ARD).
    length_scales: Vec<Param>,
    /// σ_f², if the kernel has a signal-variance factor.
    amplitude: Option<Param>,
}

impl StationaryKernel {
    /// Eq. 7: the squared exponential with an isotropic length-scale l and unit amplitude.
    pub fn squared_exponential(length_scale: f64) -> Result<Self> {
        Self::isotropic(Family::SquaredExponential, length_scale)
    }

    /// Eq. 8 for ν ∈ {0.5, 1.5, 2.5}, isotropic, unit amplitude.
    pub fn matern(nu: f64, length_scale: f64) -> Result<Self> {
        let family = match nu {
            0.5 => Family::Matern12,
            1.5 => Family::Matern32,
            2.5 => Family::Matern52,
            _ => {
                return Err(GpError::InvalidHyperparameter {
                    name: "nu".into(),
                    value: nu,
                    hint: "closed forms exist for nu = 0.5, 1.5 and 2.5 only",
                });
            }
        };
        Self::isotropic(family, length_scale)
    }

    /// An isotropic kernel of the given family with default bounds (1e-5, 1e5).
    pub fn isotropic(family: Family, length_scale: f64) -> Result<Self> {
        Ok(Self {
            family,
            length_scales: vec![Param::new("length_scale", length_scale, DEFAULT_BOUNDS)?],
            amplitude: None,
        })
    }

    /// Opt-in: per-dimension (ARD) length-scales, each with default bounds.
    pub fn ard(family: Family, length_scales: &[f64]) -> Result<Self> {
        if length_scales.is_empty() {
            return Err(GpError::DimensionMismatch {
                what: "ARD length-scales",
                expected: 1,
                got: 0,
            });
        }
        let ls = length_scales
            .iter()
            .enumerate()
            .map(|(d, &l)| Param::new(&format!("length_scale[{d}]"), l, DEFAULT_BOUNDS))
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            family,
            length_scales: ls,
            amplitude: None,
        })
    }

    /// Opt-in: multiply by a signal variance σ_f² (default bounds). Changes the variance scale and so T_gp.
    pub fn with_amplitude(mut self, sigma_f2: f64) -> Result<Self> {
        self.amplitude = Some(Param::new("amplitude", sigma_f2, DEFAULT_BOUNDS)?);
        Ok(self)
    }

    /// Replaces the bounds (linear space) of every length-scale.
    pub fn with_length_scale_bounds(mut self, bounds: (f64, f64)) -> Result<Self> {
        check_bounds("length_scale", bounds)?;
        for p in &mut self.length_scales {
            p.bounds = bounds;
        }
        Ok(self)
    }

    /// Replaces the bounds (linear space) of the amplitude, if there is one.
    pub fn with_amplitude_bounds(mut self, bounds: (f64, f64)) -> Result<Self> {
        check_bounds("amplitude", bounds)?;
        if let Some(a) = &mut self.amplitude {
            a.bounds = bounds;
        }
        Ok(self)
    }

    /// The family (squared exponential or Matérn ν).
    pub fn family(&self) -> Family {
        self.family
    }
    /// The length-scales (one if isotropic).
    pub fn length_scales(&self) -> Vec<f64> {
        self.length_scales.iter().map(|p| p.value).collect()
    }
    /// σ_f² (1 when the kernel has no amplitude).
    pub fn amplitude(&self) -> f64 {
        self.amplitude.map_or(1.0, |a| a.value)
    }
    /// Whether the kernel has per-dimension length-scales.
    pub fn is_ard(&self) -> bool {
        self.length_scales.len() > 1
    }

    fn check_ard_dim(&self, dim: usize) -> Result<()> {
        if self.is_ard() && self.length_scales.len() != dim {
            return Err(GpError::DimensionMismatch {
                what: "ARD length-scales vs input dimension",
                expected: dim,
                got: self.length_scales.len(),
            });
        }
        Ok(())
    }

    #[inline(always)]
    fn inv_l(&self, d: usize) -> f64 {
        1.0 / self.length_scales[if self.is_ard() { d } else { 0 }].value
    }

    #[inline(always)]
    fn scaled_r2(&self, a: &[f64], b: &[f64]) -> f64 {
        if self.is_ard() {
            a.iter()
                .zip(b)
                .zip(&self.length_scales)
                .map(|((x, y), l)| {
                    let t = (x - y) / l.value;
                    t * t
                })
                .sum()
        } else {
            let d2: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
            let l = self.length_scales[0].value;
            d2 / (l * l)
        }
    }
}

impl Kernel for StationaryKernel {
    fn theta(&self) -> Vec<f64> {
        let mut t: Vec<f64> = self.length_scales.iter().map(|p| p.value.ln()).collect();
        if let Some(a) = self.amplitude {
            t.push(a.value.ln());
        }
        t
    }

    fn set_theta(&mut self, theta: &[f64]) -> Result<()> {
        let p = self.n_theta();
        if theta.len() != p {
            return Err(GpError::DimensionMismatch {
                what: "kernel theta",
                expected: p,
                got: theta.len(),
            });
        }
        let names = self.theta_names();
        for (name, t) in names.iter().zip(theta) {
            check_positive(name, t.exp())?;
        }
        let nl = self.length_scales.len();
        for (p, t) in self.length_scales.iter_mut().zip(theta) {
            p.value = t.exp();
        }
        if let Some(a) = &mut self.amplitude {
            a.value = theta[nl].exp();
        }
        Ok(())
    }

    fn bounds(&self) -> Vec<(f64, f64)> {
        let mut b: Vec<_> = self.length_scales.iter().map(Param::log_bounds).collect();
        if let Some(a) = self.amplitude {
            b.push(a.log_bounds());
        }
        b
    }

    fn theta_names(&self) -> Vec<String> {
        let mut n: Vec<String> = if self.is_ard() {
            (0..self.length_scales.len())
                .map(|d| format!("length_scale[{d}]"))
                .collect()
        } else {
            vec!["length_scale".into()]
        };
        if self.amplitude.is_some() {
            n.push("amplitude".into());
        }
        n
    }

    fn n_theta(&self) -> usize {
        self.length_scales.len() + usize::from(self.amplitude.is_some())
    }

    fn check_input_dim(&self, dim: usize) -> Result<()> {
        self.check_ard_dim(dim)
    }

    #[inline]
    fn eval(&self, a: &[f64], b: &[f64]) -> f64 {
        self.amplitude() * self.family.value(self.scaled_r2(a, b))
    }

    fn diag(&self, _a: &[f64]) -> f64 {
        self.amplitude()
    }

    fn eval_gradient(&self, a: &[f64], b: &[f64], grad: &mut [f64]) -> f64 {
        let r2 = self.scaled_r2(a, b);
        let (g, h) = self.family.value_and_h(r2);
        let amp = self.amplitude();
        if self.is_ard() {
            for (d, gd) in grad.iter_mut().take(self.length_scales.len()).enumerate() {
                let t = (a[d] - b[d]) * self.inv_l(d);
                *gd = amp * h * t * t;
            }
        } else {
            grad[0] = amp * h * r2;
        }
        if self.amplitude.is_some() {
            grad[self.length_scales.len()] = amp * g;
        }
        amp * g
    }

    fn fill_gram(&self, pts: &Points, out: &mut [f64]) {
        let n = pts.len();
        let amp = self.amplitude();
        if self.is_ard() {
            for i in 0..n {
                out[i * n + i] = amp;
                for j in 0..i {
                    let v = amp * self.family.value(self.scaled_r2(pts.row(i), pts.row(j)));
                    out[i * n + j] = v;
                    out[j * n + i] = v;
                }
            }
        } else {
            let l = self.length_scales[0].value;
            let inv_l2 = 1.0 / (l * l);
            let d2 = pts.sq_dist_packed();
            for i in 0..n {
                let row = &d2[i * (i + 1) / 2..i * (i + 1) / 2 + i + 1];
                for (j, &dd) in row.iter().enumerate() {
                    let v = amp * self.family.value(dd * inv_l2);
                    out[i * n + j] = v;
                    out[j * n + i] = v;
                }
            }
        }
    }

    fn gram_gradient_dot(&self, pts: &Points, w: &[f64]) -> Vec<f64> {
        let n = pts.len();
        let nl = self.length_scales.len();
        let amp = self.amplitude();
        let mut acc = vec![0.0; self.n_theta()];
        let mut amp_acc = 0.0;
        if self.is_ard() {
            let mut t2 = vec![0.0; nl];
            for i in 0..n {
                amp_acc += w[i * n + i] * amp;
                let (xi, wi) = (pts.row(i), &w[i * n..i * n + i]);
                for (j, &wij) in wi.iter().enumerate() {
                    let xj = pts.row(j);
                    let mut r2 = 0.0;
                    for d in 0..nl {
                        let t = (xi[d] - xj[d]) * self.inv_l(d);
                        t2[d] = t * t;
                        r2 += t2[d];
                    }
                    let (g, h) = self.family.value_and_h(r2);
                    let wij = 2.0 * wij;
                    let c = wij * amp * h;
                    for d in 0..nl {
                        acc[d] += c * t2[d];
                    }
                    amp_acc += wij * amp * g;
                }
            }
        } else {
            let l = self.length_scales[0].value;
            let inv_l2 = 1.0 / (l * l);
            let d2 = pts.sq_dist_packed();
            let (mut ls_acc, mut off_g, mut diag_w) = (0.0, 0.0, 0.0);
            for i in 0..n {
                let base = i * (i + 1) / 2;
                let wi = &w[i * n..i * n + n];
                diag_w += wi[i];
                for j in 0..i {
                    let r2 = d2[base + j] * inv_l2;
                    let (g, h) = self.family.value_and_h(r2);
                    let wij = 2.0 * wi[j];
                    ls_acc += wij * h * r2;
                    off_g += wij * g;
                }
            }
            acc[0] = amp * ls_acc;
            amp_acc = amp * (diag_w + off_g);
        }
        if self.amplitude.is_some() {
            acc[nl] = amp_acc;
        }
        acc
    }

    fn fill_gram_lower(&self, pts: &Points, out: &mut [f64]) {
        let n = pts.len();
        let amp = self.amplitude();
        if self.is_ard() {
            out.par_chunks_mut(n.max(1))
                .enumerate()
                .for_each(|(i, row)| {
                    for (j, o) in row.iter_mut().take(i + 1).enumerate() {
                        *o = amp * self.family.value(self.scaled_r2(pts.row(i), pts.row(j)));
                    }
                });
        } else {
            let l = self.length_scales[0].value;
            let inv_l2 = 1.0 / (l * l);
            let d2 = pts.sq_dist_packed();
            out.par_chunks_mut(n.max(1))
                .enumerate()
                .for_each(|(i, row)| {
                    let base = i * (i + 1) / 2;
                    for (o, &dd) in row.iter_mut().zip(&d2[base..base + i + 1]) {
                        *o = amp * self.family.value(dd * inv_l2);
                    }
                });
        }
    }

    fn gram_gradient_dot_with_gram(&self, pts: &Points, w: &[f64], gram: &[f64]) -> Vec<f64> {
        if self.is_ard() || self.family != Family::SquaredExponential {
            return self.gram_gradient_dot(pts, w);
        }
        // Squared exponential: ∂k/∂ln l = k r², ∂k/∂ln σ_f² = k — no exponential to recompute.
        let n = pts.len();
        let l = self.length_scales[0].value;
        let inv_l2 = 1.0 / (l * l);
        let d2 = pts.sq_dist_packed();
        let (ls_acc, amp_acc) = (0..n)
            .into_par_iter()
            .map(|i| {
                let base = i * (i + 1) / 2;
                let (wi, ki) = (&w[i * n..i * n + i], &gram[i * n..i * n + i]);
                let (mut s_l, mut s_a) = (0.0, 0.0);
                for ((wij, kij), dd) in wi.iter().zip(ki).zip(&d2[base..base + i]) {
                    let wk = wij * kij;
                    s_l += wk * dd;
                    s_a += wk;
                }
                (
                    2.0 * s_l * inv_l2,
                    2.0 * s_a + w[i * n + i] * gram[i * n + i],
                )
            })
            // Collected in row order and summed sequentially: a parallel `reduce` would add in an order
            // that depends on scheduling, and the fit would not be bit-reproducible.
            .collect::<Vec<(f64, f64)>>()
            .into_iter()
            .fold((0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1));
        let mut acc = vec![ls_acc];
        if self.amplitude.is_some() {
            acc.push(amp_acc);
        }
        acc
    }

    fn fill_cross(&self, pts: &Points, q: &[f64], out: &mut [f64]) {
        if self.is_ard() {
            let inv: Vec<f64> = self.length_scales.iter().map(|p| 1.0 / p.value).collect();
            crate::simd::cross_r2(pts, q, &inv, out);
        } else {
            crate::simd::cross_r2(pts, q, &[1.0 / self.length_scales[0].value], out);
        }
        let amp = self.amplitude();
        for o in out.iter_mut() {
            *o = amp * self.family.value(*o);
        }
    }
}
