//! Networks with seeded initialisation, Polyak averaging and gradient-norm clipping.
//!
//! candle's CPU RNG cannot be seeded, so every weight here is drawn from a [`ChaCha8Rng`] on the host and
//! copied into a [`Var`].

use candle_core::backprop::GradStore;
use candle_core::{Device, Tensor, Var};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::error::{AgentError, Result};

/// `n` draws from PyTorch's default `nn.Linear` initialisation, U(−1/√fan_in, 1/√fan_in), from `rng`.
pub fn uniform_fan_in(rng: &mut ChaCha8Rng, fan_in: usize, n: usize) -> Vec<f32> {
    let bound = 1.0 / (fan_in.max(1) as f64).sqrt();
    (0..n)
        .map(|_| rng.random_range(-bound..bound) as f32)
        .collect()
}

/// One affine layer y = x Wᵀ + b with W of shape `[out, in]`.
#[derive(Debug)]
pub struct Linear {
    /// W, `[out, in]`.
    pub weight: Var,
    /// b, `[out]`.
    pub bias: Var,
}

impl Linear {
    /// A layer initialised from `rng` by [`uniform_fan_in`] (weights first, then biases).
    pub fn new(rng: &mut ChaCha8Rng, fan_in: usize, fan_out: usize, dev: &Device) -> Result<Self> {
        let w = uniform_fan_in(rng, fan_in, fan_in * fan_out);
        let b = uniform_fan_in(rng, fan_in, fan_out);
        Ok(Self {
            weight: Var::from_vec(w, (fan_out, fan_in), dev)?,
            bias: Var::from_vec(b, fan_out, dev)?,
        })
    }

    /// x Wᵀ + b for `x` of shape `[batch, in]`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        Ok(x.matmul(&self.weight.as_tensor().t()?)?
            .broadcast_add(self.bias.as_tensor())?)
    }
}

/// A multilayer perceptron with ReLU between layers and a linear output.
#[derive(Debug)]
pub struct Mlp {
    layers: Vec<Linear>,
}

impl Mlp {
    /// Layer widths `sizes = [in, hidden…, out]`, initialised from `rng` layer by layer.
    pub fn new(sizes: &[usize], rng: &mut ChaCha8Rng, dev: &Device) -> Result<Self> {
        if sizes.len() < 2 || sizes.contains(&0) {
            return Err(AgentError::InvalidConfig {
                name: "network sizes",
                value: format!("{sizes:?}"),
                hint: "need [in, hidden..., out] with every width >= 1",
            });
        }
        let layers = sizes
            .windows(2)
            .map(|w| Linear::new(rng, w[0], w[1], dev))
            .collect::<Result<_>>()?;
        Ok(Self { layers })
    }

    /// The output for `x` of shape `[batch, in]`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let mut h = x.clone();
        let last = self.layers.len() - 1;
        for (i, l) in self.layers.iter().enumerate() {
            h = l.forward(&h)?;
            if i < last {
                h = h.relu()?;
            }
        }
        Ok(h)
    }

    /// The parameters, in layer order (W, b, W, b, …).
    pub fn vars(&self) -> Vec<Var> {
        self.layers
            .iter()
            .flat_map(|l| [l.weight.clone(), l.bias.clone()])
            .collect()
    }

    /// A copy with its own storage (for target networks).
    pub fn deep_clone(&self) -> Result<Self> {
        let layers = self
            .layers
            .iter()
            .map(|l| {
                Ok(Linear {
                    weight: Var::from_tensor(&l.weight.as_tensor().copy()?)?,
                    bias: Var::from_tensor(&l.bias.as_tensor().copy()?)?,
                })
            })
            .collect::<Result<_>>()?;
        Ok(Self { layers })
    }

    /// Polyak averaging θ_target ← (1 − τ) θ_target + τ θ (`self` is the target).
    pub fn polyak_from(&self, online: &Mlp, tau: f64) -> Result<()> {
        for (t, o) in self.vars().iter().zip(online.vars()) {
            let mixed = ((t.as_tensor() * (1.0 - tau))? + (o.as_tensor() * tau)?)?;
            t.set(&mixed)?;
        }
        Ok(())
    }
}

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
#[derive(Debug)]
pub struct Adam {
    vars: Vec<Var>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
    t: u64,
    lr: f64,
    beta1: f64,
    beta2: f64,
    eps: f64,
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
        let m = vars
            .iter()
            .map(|v| Ok(v.as_tensor().zeros_like()?))
            .collect::<Result<Vec<_>>>()?;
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

    /// One step from `grads` (a variable without a gradient is left alone, its moments too).
    pub fn step(&mut self, grads: &GradStore) -> Result<()> {
        self.t += 1;
        let t = self.t as i32;
        let c1 = 1.0 / (1.0 - self.beta1.powi(t));
        let c2 = 1.0 / (1.0 - self.beta2.powi(t));
        for ((var, m), v) in self.vars.iter().zip(&mut self.m).zip(&mut self.v) {
            let Some(g) = grads.get(var.as_tensor()) else {
                continue;
            };
            *m = ((&*m * self.beta1)? + (g * (1.0 - self.beta1))?)?;
            *v = ((&*v * self.beta2)? + (g.sqr()? * (1.0 - self.beta2))?)?;
            let denom = (v.affine(c2, 0.0)?.sqrt()? + self.eps)?;
            let delta = (m.affine(c1 * self.lr, 0.0)? / denom)?;
            var.set(&var.as_tensor().sub(&delta)?)?;
        }
        Ok(())
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.t
    }

    /// The moments as named tensors `{prefix}.m.{i}`, `{prefix}.v.{i}`, for a checkpoint.
    pub fn named_moments(&self, prefix: &str, out: &mut Vec<(String, Tensor)>) {
        for (i, (m, v)) in self.m.iter().zip(&self.v).enumerate() {
            out.push((format!("{prefix}.m.{i}"), m.clone()));
            out.push((format!("{prefix}.v.{i}"), v.clone()));
        }
    }

    /// Restores moments saved by [`Adam::named_moments`] and the step count `t`.
    pub fn load_moments(&mut self, prefix: &str, map: &TensorMap, t: u64) -> Result<()> {
        for (i, (m, v)) in self.m.iter_mut().zip(&mut self.v).enumerate() {
            *m = map.get_like(&format!("{prefix}.m.{i}"), m)?;
            *v = map.get_like(&format!("{prefix}.v.{i}"), v)?;
        }
        self.t = t;
        Ok(())
    }
}

/// Named tensors read from a checkpoint, with shape-checked lookups.
#[derive(Debug, Default)]
pub struct TensorMap(pub std::collections::HashMap<String, Tensor>);

impl TensorMap {
    /// The tensor called `name`, which must have the shape of `like`.
    pub fn get_like(&self, name: &str, like: &Tensor) -> Result<Tensor> {
        let t = self.get(name)?;
        if t.dims() != like.dims() || t.dtype() != like.dtype() {
            return Err(AgentError::Checkpoint(format!(
                "tensor {name} has shape {:?} ({:?}) but the learner expects {:?} ({:?}); the checkpoint \
                 was written by a learner with other sizes",
                t.dims(),
                t.dtype(),
                like.dims(),
                like.dtype()
            )));
        }
        Ok(t.clone())
    }

    /// The tensor called `name`.
    pub fn get(&self, name: &str) -> Result<&Tensor> {
        self.0.get(name).ok_or_else(|| {
            AgentError::Checkpoint(format!(
                "tensor {name} is missing; the checkpoint is incomplete or from another learner"
            ))
        })
    }
}

impl Mlp {
    /// The parameters as named tensors `{prefix}.{layer}.weight` / `.bias`.
    pub fn named_tensors(&self, prefix: &str, out: &mut Vec<(String, Tensor)>) {
        for (i, l) in self.layers.iter().enumerate() {
            out.push((format!("{prefix}.{i}.weight"), l.weight.as_tensor().clone()));
            out.push((format!("{prefix}.{i}.bias"), l.bias.as_tensor().clone()));
        }
    }

    /// Sets the parameters from tensors saved by [`Mlp::named_tensors`] (shapes checked).
    pub fn load_named(&self, prefix: &str, map: &TensorMap) -> Result<()> {
        for (i, l) in self.layers.iter().enumerate() {
            let w = map.get_like(&format!("{prefix}.{i}.weight"), l.weight.as_tensor())?;
            let b = map.get_like(&format!("{prefix}.{i}.bias"), l.bias.as_tensor())?;
            l.weight.set(&w)?;
            l.bias.set(&b)?;
        }
        Ok(())
    }
}
