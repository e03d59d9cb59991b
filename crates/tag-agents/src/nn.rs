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
