//! Adam with saveable moments and gradient-norm clipping: one host-side loop per parameter, in place.

use std::cell::RefCell;

use candle_core::backprop::GradStore;
use candle_core::{CpuStorage, InplaceOp2, Layout, Tensor, Var};

use super::{TensorMap, cpu_f32, cpu_f32_mut};
use crate::error::{AgentError, Result};

/// Gradient-norm clipping (the only one in the crate): when the global L2 norm of the gradients of `vars`
/// exceeds `max_norm`, every gradient is scaled by `max_norm / norm`. Returns the norm before clipping.
pub fn clip_grad_norm(grads: &mut GradStore, vars: &[Var], max_norm: f64) -> Result<f64> {
    let mut sq = 0.0f64;
    for v in vars {
        if let Some(g) = grads.get(v.as_tensor()) {
            sq += g.sqr()?.sum_all()?.to_scalar::<f32>()? as f64;
        }
    }
    let norm = sq.sqrt();
    if norm > max_norm && norm.is_finite() {
        let scale = max_norm / (norm + 1e-6);
        for v in vars {
            if let Some(g) = grads.get(v.as_tensor()) {
                let scaled = (g * scale)?;
                grads.insert(v.as_tensor(), scaled);
            }
        }
    }
    Ok(norm)
}

/// Adam (Kingma & Ba 2015, PyTorch's default form without weight decay) whose moments can be saved and
/// restored (candle's `AdamW` keeps them private, so a checkpoint could not resume it exactly):
///
/// m ← β₁ m + (1 − β₁) g, v ← β₂ v + (1 − β₂) g², θ ← θ − lr · m̂ / (√v̂ + ε) with m̂ = m / (1 − β₁ᵗ),
/// v̂ = v / (1 − β₂ᵗ).
///
/// The moments live on the host as `f32` arrays and one step is a single loop per parameter over θ, g, m and
/// v in place (the arithmetic of the formula above, in `f32`, element by element).
#[derive(Debug)]
pub struct Adam {
    vars: Vec<Var>,
    m: Vec<Vec<f32>>,
    v: Vec<Vec<f32>>,
    t: u64,
    lr: f64,
    beta1: f64,
    beta2: f64,
    eps: f64,
}

/// The constants of one Adam step (the formula in [`Adam`], in `f32`).
#[derive(Clone, Copy)]
struct AdamStep {
    beta1: f32,
    one_minus_beta1: f32,
    beta2: f32,
    one_minus_beta2: f32,
    /// lr / (1 − β₁ᵗ).
    step: f32,
    /// 1 / (1 − β₂ᵗ).
    c2: f32,
    eps: f32,
}

impl AdamStep {
    /// θ, m and v updated in place from g (all of one length).
    fn apply(
        &self,
        theta: &mut [f32],
        g: &[f32],
        m: &mut [f32],
        v: &mut [f32],
    ) -> candle_core::Result<()> {
        let n = theta.len();
        if g.len() != n || m.len() != n || v.len() != n {
            candle_core::bail!("adam: parameter, gradient and moments differ in size");
        }
        // Indexing over equal-length slices (rather than a zip of four iterators) lets the loop vectorise, and
        // `simd` compiles it for AVX-512 or AVX2 where the CPU has them (the same bits: no fused operations).
        let (theta, m, v, g) = (&mut theta[..n], &mut m[..n], &mut v[..n], &g[..n]);
        let k = *self;
        crate::host::simd(
            #[inline(always)]
            || {
                for i in 0..n {
                    let gi = g[i];
                    let mi = m[i] * k.beta1 + gi * k.one_minus_beta1;
                    let vi = v[i] * k.beta2 + (gi * gi) * k.one_minus_beta2;
                    // A moment below f32's smallest normal number is flushed to 0. A parameter whose gradient
                    // has been 0 for ≈ 800 steps (a dead ReLU unit) has m shrunk by β₁ = 0.9 per step into
                    // the subnormal range, where every multiply on it costs ≈ 100 cycles on x86 (it cost a
                    // quarter of a small SAC step); the flush cannot change θ's update (lr · 1e-38 / ε is far
                    // below θ's last bit) nor a later moment unless |g| < 1e-37. Checked: the 78 ci cells'
                    // records are bit-identical with and without it.
                    let mi = if mi.abs() < f32::MIN_POSITIVE {
                        0.0
                    } else {
                        mi
                    };
                    let vi = if vi < f32::MIN_POSITIVE { 0.0 } else { vi };
                    m[i] = mi;
                    v[i] = vi;
                    theta[i] -= (mi * k.step) / ((vi * k.c2).sqrt() + k.eps);
                }
            },
        );
        Ok(())
    }
}

/// One Adam update of a parameter from its gradient, with the moments borrowed from [`Adam`]; the gradient
/// is a candle tensor (the op's second input) or, with `host`, a host slice.
struct AdamKernel<'a> {
    m: RefCell<&'a mut [f32]>,
    v: RefCell<&'a mut [f32]>,
    host: Option<&'a [f32]>,
    k: AdamStep,
}

impl InplaceOp2 for AdamKernel<'_> {
    fn name(&self) -> &'static str {
        "tag-adam"
    }

    fn cpu_fwd(
        &self,
        s1: &mut CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<()> {
        let theta = cpu_f32_mut(s1, l1)?;
        let g = cpu_f32(s2, l2)?;
        self.k
            .apply(theta, g, &mut self.m.borrow_mut(), &mut self.v.borrow_mut())
    }
}

impl candle_core::InplaceOp1 for AdamKernel<'_> {
    fn name(&self) -> &'static str {
        "tag-adam-host"
    }

    fn cpu_fwd(&self, s1: &mut CpuStorage, l1: &Layout) -> candle_core::Result<()> {
        let theta = cpu_f32_mut(s1, l1)?;
        let Some(g) = self.host else {
            candle_core::bail!("adam: no host gradient")
        };
        self.k
            .apply(theta, g, &mut self.m.borrow_mut(), &mut self.v.borrow_mut())
    }
}

impl Adam {
    /// Adam over `vars` with learning rate `lr`, β = (0.9, 0.999), ε = 1e-8 (PyTorch's defaults).
    pub fn new(vars: Vec<Var>, lr: f64) -> Result<Self> {
        if !(lr.is_finite() && lr > 0.0) {
            return Err(AgentError::InvalidConfig {
                name: "lr",
                value: lr.to_string(),
                hint: "the learning rate must be finite and > 0",
            });
        }
        let m: Vec<Vec<f32>> = vars.iter().map(|v| vec![0.0; v.elem_count()]).collect();
        Ok(Self {
            v: m.clone(),
            m,
            vars,
            t: 0,
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        })
    }

    /// The constants of the next step, counting it.
    fn next_step(&mut self) -> AdamStep {
        self.t += 1;
        let t = self.t as i32;
        let c1 = 1.0 / (1.0 - self.beta1.powi(t));
        let c2 = 1.0 / (1.0 - self.beta2.powi(t));
        AdamStep {
            beta1: self.beta1 as f32,
            one_minus_beta1: (1.0 - self.beta1) as f32,
            beta2: self.beta2 as f32,
            one_minus_beta2: (1.0 - self.beta2) as f32,
            step: (c1 * self.lr) as f32,
            c2: c2 as f32,
            eps: self.eps as f32,
        }
    }

    /// One step from `grads` (a variable without a gradient is left alone, its moments too).
    pub fn step(&mut self, grads: &GradStore) -> Result<()> {
        let k = self.next_step();
        for ((var, m), v) in self.vars.iter().zip(&mut self.m).zip(&mut self.v) {
            let Some(g) = grads.get(var.as_tensor()) else {
                continue;
            };
            let g = g.contiguous()?;
            let op = AdamKernel {
                m: RefCell::new(m),
                v: RefCell::new(v),
                host: None,
                k,
            };
            var.as_tensor().inplace_op2(&g, &op)?;
        }
        Ok(())
    }

    /// One step from host gradients, one per parameter in this optimiser's order (the host path of
    /// `host.rs`); the same arithmetic as [`Adam::step`].
    fn step_host<'g>(&mut self, grads: impl IntoIterator<Item = &'g [f32]>) -> Result<()> {
        let k = self.next_step();
        let mut used = 0;
        for (((var, m), v), g) in self
            .vars
            .iter()
            .zip(&mut self.m)
            .zip(&mut self.v)
            .zip(grads)
        {
            let op = AdamKernel {
                m: RefCell::new(m),
                v: RefCell::new(v),
                host: Some(g),
                k,
            };
            var.as_tensor().inplace_op1(&op)?;
            used += 1;
        }
        if used != self.vars.len() {
            return Err(AgentError::InvalidConfig {
                name: "host gradients",
                value: format!("{used} for {} parameters", self.vars.len()),
                hint: "one gradient per parameter, in the optimiser's order",
            });
        }
        Ok(())
    }

    /// One step from host gradients (one per parameter, in this optimiser's order), their global L2 norm
    /// clipped to `clip` first when set (`host::clip_host`): the one clip-then-step of every host step.
    pub(crate) fn step_clipped(
        &mut self,
        mut grads: Vec<&mut [f32]>,
        clip: Option<f64>,
    ) -> Result<()> {
        if let Some(c) = clip {
            crate::host::clip_host(&mut grads, c);
        }
        self.step_host(grads.into_iter().map(|g| &*g))
    }

    /// One step on `loss`: its gradients, their global norm over this optimiser's parameters clipped to
    /// `clip` when set ([`clip_grad_norm`]), then the Adam update. The one backward/clip/step sequence of every
    /// learner.
    pub fn minimize(&mut self, loss: &Tensor, clip: Option<f64>) -> Result<()> {
        let mut grads = loss.backward()?;
        if let Some(c) = clip {
            clip_grad_norm(&mut grads, &self.vars, c)?;
        }
        self.step(&grads)
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.t
    }

    /// The moments as named tensors `{prefix}.m.{i}`, `{prefix}.v.{i}` (each shaped like its parameter), for
    /// a checkpoint.
    pub fn named_moments(&self, prefix: &str, out: &mut Vec<(String, Tensor)>) {
        for (i, ((m, v), var)) in self.m.iter().zip(&self.v).zip(&self.vars).enumerate() {
            let t = |x: &[f32]| {
                Tensor::from_slice(x, var.shape(), var.device())
                    .expect("moments are sized like their parameter")
            };
            out.push((format!("{prefix}.m.{i}"), t(m)));
            out.push((format!("{prefix}.v.{i}"), t(v)));
        }
    }

    /// Restores moments saved by [`Adam::named_moments`] and the step count `t`.
    pub fn load_moments(&mut self, prefix: &str, map: &TensorMap, t: u64) -> Result<()> {
        for (i, ((m, v), var)) in self
            .m
            .iter_mut()
            .zip(&mut self.v)
            .zip(&self.vars)
            .enumerate()
        {
            let like = var.as_tensor();
            *m = map
                .get_like(&format!("{prefix}.m.{i}"), like)?
                .flatten_all()?
                .to_vec1::<f32>()?;
            *v = map
                .get_like(&format!("{prefix}.v.{i}"), like)?
                .flatten_all()?
                .to_vec1::<f32>()?;
        }
        self.t = t;
        Ok(())
    }
}
