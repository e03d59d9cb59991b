//! Networks with seeded initialisation, Polyak averaging and gradient-norm clipping.
//!
//! candle's CPU RNG cannot be seeded, so every weight here is drawn from a [`ChaCha8Rng`] on the host and
//! copied into a [`Var`].
//!
//! A layer's forward on candle is candle's own ops (matmul, bias, ReLU): acting runs on it, and so do the
//! candle reference losses that the host steps of `host.rs` are tested against. Every gradient step (the
//! learners' and the discriminators') runs on the host kernels of `host.rs`. Adam (`nn/adam.rs`) and Polyak
//! averaging are single host-side loops over the `f32` storage, in place (`docs/performance.md`, "tag-agents:
//! SAC update").

use candle_core::{CpuStorage, Device, Layout, Tensor, Var};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::error::{AgentError, Result};

mod adam;

pub use adam::{Adam, clip_grad_norm};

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
        self.apply(x, false, false)
    }

    /// x Wᵀ + b, then ReLU when `relu`; with `frozen` the parameters enter detached (gradients flow to `x`
    /// only). On candle's own ops (the matmul reads W transposed as a view, no copy).
    fn apply(&self, x: &Tensor, relu: bool, frozen: bool) -> Result<Tensor> {
        let (w, b) = (self.weight.as_tensor(), self.bias.as_tensor());
        let (w, b) = if frozen {
            (w.detach(), b.detach())
        } else {
            (w.clone(), b.clone())
        };
        let y = x.matmul(&w.t()?)?.broadcast_add(&b)?;
        Ok(if relu { y.relu()? } else { y })
    }
}

/// The contiguous `f32` data of a CPU storage under `l`.
#[cfg(test)]
fn cpu_f32<'a>(s: &'a CpuStorage, l: &Layout) -> candle_core::Result<&'a [f32]> {
    match l.contiguous_offsets() {
        Some((a, b)) => Ok(&s.as_slice::<f32>()?[a..b]),
        None => candle_core::bail!("expected a contiguous f32 tensor"),
    }
}

/// A multilayer perceptron with ReLU between layers and a linear output.
#[derive(Debug)]
pub struct Mlp {
    pub(crate) layers: Vec<Linear>,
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

    /// An MLP `input → hidden… → output` ([`Mlp::new`] with `[input, hidden…, output]`).
    pub fn layered(
        input: usize,
        hidden: &[usize],
        output: usize,
        rng: &mut ChaCha8Rng,
        dev: &Device,
    ) -> Result<Self> {
        let mut sizes = vec![input];
        sizes.extend(hidden);
        sizes.push(output);
        Self::new(&sizes, rng, dev)
    }

    /// The output for `x` of shape `[batch, in]`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        self.run(x, false)
    }

    /// The same output with the parameters detached: a gradient reaches `x` but none of the parameters
    /// (target networks, inference, and the critics inside the actor's loss, whose parameter gradients
    /// would be thrown away).
    pub fn forward_frozen(&self, x: &Tensor) -> Result<Tensor> {
        self.run(x, true)
    }

    fn run(&self, x: &Tensor, frozen: bool) -> Result<Tensor> {
        let mut h = x.clone();
        let last = self.layers.len() - 1;
        for (i, l) in self.layers.iter().enumerate() {
            h = l.apply(&h, i < last, frozen)?;
        }
        Ok(h)
    }

    /// The layer widths `[in, hidden…, out]`.
    pub fn sizes(&self) -> Vec<usize> {
        let mut sizes = Vec::with_capacity(self.layers.len() + 1);
        for (i, l) in self.layers.iter().enumerate() {
            let dims = l.weight.as_tensor().dims();
            if i == 0 {
                sizes.push(dims[1]);
            }
            sizes.push(dims[0]);
        }
        sizes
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

    /// Polyak averaging θ_target ← (1 − τ) θ_target + τ θ (`self` is the target), in place, on its own: the
    /// reference that the host steps' fused form (`Adam::step_clipped_polyak`, in the online network's Adam
    /// pass) is tested against. Test code only.
    #[cfg(test)]
    pub(crate) fn polyak_from(&self, online: &Mlp, tau: f64) -> Result<()> {
        let k = Polyak::new(tau);
        let targets = self.vars();
        check_targets(&online.vars(), &targets)?;
        for (t, o) in targets.iter().zip(online.vars()) {
            t.as_tensor().inplace_op2(o.as_tensor(), &k)?;
        }
        Ok(())
    }
}

/// `targets` pairs with `online` parameter by parameter, each of the same shape (target networks are
/// [`Mlp::deep_clone`]s of their online networks).
pub(crate) fn check_targets(online: &[Var], targets: &[Var]) -> Result<()> {
    let dims = |v: &[Var]| v.iter().map(|v| v.dims().to_vec()).collect::<Vec<_>>();
    if dims(online) != dims(targets) {
        return Err(AgentError::InvalidConfig {
            name: "polyak_from",
            value: format!("{:?} vs {:?}", dims(targets), dims(online)),
            hint: "target and online networks must have the same sizes",
        });
    }
    Ok(())
}

/// Polyak averaging of a target parameter θ_t toward its online parameter θ: θ_t ← keep · θ_t + take · θ, with
/// keep = 1 − τ and take = τ in `f32`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Polyak {
    keep: f32,
    take: f32,
}

impl Polyak {
    pub(crate) fn new(tau: f64) -> Self {
        Self {
            keep: (1.0 - tau) as f32,
            take: tau as f32,
        }
    }

    /// One element: the new θ_t from θ_t and θ.
    #[inline(always)]
    pub(crate) fn apply(self, t: f32, o: f32) -> f32 {
        t * self.keep + o * self.take
    }
}

/// The mutable contiguous `f32` data of a parameter's storage.
fn cpu_f32_mut<'a>(s: &'a mut CpuStorage, l: &Layout) -> candle_core::Result<&'a mut [f32]> {
    match (s, l.contiguous_offsets()) {
        (CpuStorage::F32(v), Some((a, b))) => Ok(&mut v[a..b]),
        _ => candle_core::bail!("expected a contiguous f32 parameter"),
    }
}

#[cfg(test)]
impl candle_core::InplaceOp2 for Polyak {
    fn name(&self) -> &'static str {
        "tag-polyak"
    }

    fn cpu_fwd(
        &self,
        s1: &mut CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<()> {
        let t = cpu_f32_mut(s1, l1)?;
        let o = cpu_f32(s2, l2)?;
        if t.len() != o.len() {
            candle_core::bail!("polyak: {} vs {} elements", t.len(), o.len());
        }
        let k = *self;
        crate::kernels::simd(
            #[inline(always)]
            || {
                for (t, &o) in t.iter_mut().zip(o) {
                    *t = k.apply(*t, o);
                }
            },
        );
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;

    use super::*;

    #[test]
    fn polyak_moves_target_by_tau() {
        let dev = Device::Cpu;
        let online = Mlp::new(&[2, 2], &mut ChaCha8Rng::seed_from_u64(1), &dev).unwrap();
        let target = Mlp::new(&[2, 2], &mut ChaCha8Rng::seed_from_u64(2), &dev).unwrap();
        let before: Vec<f32> = target.vars()[0].flatten_all().unwrap().to_vec1().unwrap();
        let on: Vec<f32> = online.vars()[0].flatten_all().unwrap().to_vec1().unwrap();
        target.polyak_from(&online, 0.25).unwrap();
        let after: Vec<f32> = target.vars()[0].flatten_all().unwrap().to_vec1().unwrap();
        for i in 0..4 {
            assert!((after[i] - (0.75 * before[i] + 0.25 * on[i])).abs() < 1e-6);
        }
        // deep_clone owns its storage.
        let copy = online.deep_clone().unwrap();
        online.polyak_from(&target, 1.0).unwrap();
        let c: Vec<f32> = copy.vars()[0].flatten_all().unwrap().to_vec1().unwrap();
        assert_eq!(c, on);
    }
}
