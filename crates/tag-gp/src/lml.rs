//! The log marginal likelihood of eq. 12 and its gradient at one θ: the Gram matrix, its Cholesky
//! factorisation (with a growing jitter when it fails) and α = K_y⁻¹ y, shared by the fit and the fitted GP.

use faer::linalg::solvers::{DenseSolveCore, Solve};
use faer::{Mat, Side};
use rayon::prelude::*;

use crate::error::{GpError, Result};
use crate::kernel::Kernel;
use crate::points::Points;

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
