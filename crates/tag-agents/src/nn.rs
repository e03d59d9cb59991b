//! Networks with seeded initialisation, Polyak averaging and gradient-norm clipping.
//!
//! candle's CPU RNG cannot be seeded, so every weight here is drawn from a [`ChaCha8Rng`] on the host and
//! copied into a [`Var`].
//!
//! A layer's forward on candle is candle's own ops (matmul, bias, ReLU): inference runs on it, and so do the
//! candle reference losses that the host steps of `host.rs` are tested against. The discriminators' losses
//! (whose gradient penalty needs autograd) run on [`LinearOp`], a fused layer kept for their committed runs. Every learner's gradient step runs on the host kernels of
//! `host.rs`. Adam and Polyak averaging are single host-side loops over the `f32` storage, in place
//! (`docs/performance.md`, "tag-agents: SAC update").

use std::cell::RefCell;

use candle_core::backend::BackendStorage;
use candle_core::backprop::GradStore;
use candle_core::{
    CpuStorage, CustomOp3, DType, Device, InplaceOp2, Layout, Shape, Storage, Tensor, Var,
};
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
        self.apply(x, false, false, false)
    }

    /// x Wᵀ + b, then ReLU when `relu`; with `frozen` the parameters enter detached (gradients flow to `x`
    /// only). On candle's own ops (the matmul reads W transposed as a view, no copy), or with `fused` on
    /// [`LinearOp`] (the discriminators).
    fn apply(&self, x: &Tensor, relu: bool, frozen: bool, fused: bool) -> Result<Tensor> {
        let (w, b) = (self.weight.as_tensor(), self.bias.as_tensor());
        let (w, b) = if frozen {
            (w.detach(), b.detach())
        } else {
            (w.clone(), b.clone())
        };
        if fused {
            return Ok(x.apply_op3(&w, &b, LinearOp { relu })?);
        }
        let y = x.matmul(&w.t()?)?.broadcast_add(&b)?;
        Ok(if relu { y.relu()? } else { y })
    }
}

/// The contiguous `f32` data of a CPU storage under `l`.
fn cpu_f32<'a>(s: &'a CpuStorage, l: &Layout) -> candle_core::Result<&'a [f32]> {
    match l.contiguous_offsets() {
        Some((a, b)) => Ok(&s.as_slice::<f32>()?[a..b]),
        None => candle_core::bail!("expected a contiguous f32 tensor"),
    }
}

/// The fused layer y = x Wᵀ + b (then ReLU when `relu`) as one candle op, on the discriminators' path only
/// (GAIL's and VAIL's losses, on candle's autograd for their gradient penalty). Candle's own ops compute the
/// same values, but their backward sums in another order: with them, the GAIL-SAC and VAIL-SAC cells of the ci
/// preset differ from their committed records from the first epochs on (6 of 83 cells; every other learner's
/// cells are bit-identical), so the op stays for the committed runs to reproduce. Its gradients are tested
/// against candle's own ops (`fused_layers_equal_candle_ops`). Forward: candle's own CPU matmul
/// on W's storage read transposed, then bias and ReLU in one pass. Backward with g the output gradient
/// (masked by y > 0 under ReLU): ∂x = g W, ∂W = gᵀ x, ∂b = column sums of g, each only when that input
/// takes part in the gradient.
struct LinearOp {
    relu: bool,
}

/// `f` on the contiguous `f32` data of `t` (a CPU tensor).
fn with_f32<R>(t: &Tensor, f: impl FnOnce(&[f32]) -> R) -> candle_core::Result<R> {
    let t = t.contiguous()?;
    let (st, l) = t.storage_and_layout();
    match &*st {
        Storage::Cpu(cs) => Ok(f(cpu_f32(cs, l)?)),
        _ => candle_core::bail!("tag-agents networks run on the CPU"),
    }
}

impl CustomOp3 for LinearOp {
    fn name(&self) -> &'static str {
        "tag-linear"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (&[n, k], &[m, k2], &[m2]) = (l1.dims(), l2.dims(), l3.dims()) else {
            candle_core::bail!("linear: need x [batch, in], W [out, in], b [out]")
        };
        if k != k2 || m != m2 {
            candle_core::bail!(
                "linear: x {:?}, W {:?}, b {:?}",
                l1.dims(),
                l2.dims(),
                l3.dims()
            );
        }
        let y = s1.matmul(s2, (1, n, m, k), l1, &l2.transpose(0, 1)?)?;
        let CpuStorage::F32(mut y) = y else {
            candle_core::bail!("linear: f32 only")
        };
        let b = cpu_f32(s3, l3)?;
        for row in y.chunks_exact_mut(m) {
            for (v, &bj) in row.iter_mut().zip(b) {
                *v += bj;
                // `< 0` rather than `max`: a NaN stays a NaN and is reported as a non-finite loss.
                if self.relu && *v < 0.0 {
                    *v = 0.0;
                }
            }
        }
        Ok((CpuStorage::F32(y), Shape::from((n, m))))
    }

    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        b: &Tensor,
        res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (n, m) = res.dims2()?;
        let g = if self.relu {
            let masked = with_f32(grad, |g| {
                with_f32(res, |y| {
                    g.iter()
                        .zip(y)
                        .map(|(&g, &y)| if y > 0.0 { g } else { 0.0 })
                        .collect::<Vec<f32>>()
                })
            })??;
            Tensor::from_vec(masked, (n, m), grad.device())?
        } else {
            grad.contiguous()?.detach()
        };
        let dx = if x.track_op() {
            Some(g.matmul(&w.detach())?)
        } else {
            None
        };
        let dw = if w.track_op() {
            Some(g.t()?.matmul(&x.detach())?)
        } else {
            None
        };
        let db = if b.track_op() {
            let sums = with_f32(&g, |g| {
                let mut acc = vec![0.0f32; m];
                for row in g.chunks_exact(m) {
                    for (a, &v) in acc.iter_mut().zip(row) {
                        *a += v;
                    }
                }
                acc
            })?;
            Some(Tensor::from_vec(sums, m, grad.device())?)
        } else {
            None
        };
        Ok((dx, dw, db))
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
        self.run(x, false, false)
    }

    /// The same output with the parameters detached: a gradient reaches `x` but none of the parameters
    /// (target networks, inference, and the critics inside the actor's loss, whose parameter gradients
    /// would be thrown away).
    pub fn forward_frozen(&self, x: &Tensor) -> Result<Tensor> {
        self.run(x, true, false)
    }

    /// The output on [`LinearOp`], the discriminators' layers (see there why); `frozen` as in
    /// [`Mlp::forward_frozen`].
    pub(crate) fn forward_fused(&self, x: &Tensor, frozen: bool) -> Result<Tensor> {
        self.run(x, frozen, true)
    }

    fn run(&self, x: &Tensor, frozen: bool, fused: bool) -> Result<Tensor> {
        let mut h = x.clone();
        let last = self.layers.len() - 1;
        for (i, l) in self.layers.iter().enumerate() {
            h = l.apply(&h, i < last, frozen, fused)?;
        }
        Ok(h)
    }

    /// ∂f/∂x per row for a network with one output: row i is the gradient of f(x_i) with respect to x_i, built
    /// from candle ops so that it is itself differentiable in the parameters (for a gradient penalty). The
    /// ReLU masks 1{z > 0} are held constant, as the exact derivative of a ReLU network is almost everywhere.
    pub fn input_gradient(&self, x: &Tensor) -> Result<Tensor> {
        let last = self.layers.len() - 1;
        if self.layers[last].weight.dims()[0] != 1 {
            return Err(AgentError::InvalidConfig {
                name: "input_gradient",
                value: format!("{} outputs", self.layers[last].weight.dims()[0]),
                hint: "the input gradient is defined here for a network with one output",
            });
        }
        // Forward, keeping the masks of the hidden layers.
        let mut h = x.clone();
        let mut masks = Vec::with_capacity(last);
        for l in &self.layers[..last] {
            let z = h
                .matmul(&l.weight.as_tensor().t()?)?
                .broadcast_add(l.bias.as_tensor())?;
            masks.push(z.gt(0f64)?.to_dtype(DType::F32)?.detach());
            h = z.relu()?;
        }
        // Backward by hand: g ← (g ⊙ mask_l) W_l from the output layer down.
        let n = x.dims()[0];
        let mut g = Tensor::ones((n, 1), DType::F32, x.device())?
            .matmul(self.layers[last].weight.as_tensor())?;
        for (l, m) in self.layers[..last].iter().zip(&masks).rev() {
            g = (g * m)?.matmul(l.weight.as_tensor())?;
        }
        Ok(g)
    }

    /// The parameters read in place for the host kernels of `host.rs` (no copy): a read lock on each, held
    /// until the view is dropped. `Err` unless every parameter is contiguous `f32` on the CPU.
    pub(crate) fn host(&self) -> Result<crate::host::HostNet<'_>> {
        let mut params = Vec::with_capacity(2 * self.layers.len());
        for var in self.layers.iter().flat_map(|l| [&l.weight, &l.bias]) {
            let (st, layout) = var.as_tensor().storage_and_layout();
            let range = match (&*st, layout.contiguous_offsets()) {
                (Storage::Cpu(CpuStorage::F32(_)), Some((a, b))) => a..b,
                _ => {
                    return Err(AgentError::InvalidConfig {
                        name: "network parameters",
                        value: format!("{:?} {:?}", var.dtype(), var.device()),
                        hint: "the host kernels need contiguous f32 parameters on the CPU",
                    });
                }
            };
            params.push((st, range));
        }
        Ok(crate::host::HostNet {
            sizes: self.sizes(),
            params,
        })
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

    /// Polyak averaging θ_target ← (1 − τ) θ_target + τ θ (`self` is the target), in place.
    pub fn polyak_from(&self, online: &Mlp, tau: f64) -> Result<()> {
        let k = PolyakKernel {
            keep: (1.0 - tau) as f32,
            take: tau as f32,
        };
        for (t, o) in self.vars().iter().zip(online.vars()) {
            if t.dims() != o.dims() {
                return Err(AgentError::InvalidConfig {
                    name: "polyak_from",
                    value: format!("{:?} vs {:?}", t.dims(), o.dims()),
                    hint: "target and online networks must have the same sizes",
                });
            }
            t.as_tensor().inplace_op2(o.as_tensor(), &k)?;
        }
        Ok(())
    }
}

/// θ_t ← keep · θ_t + take · θ over the `f32` storage of a target parameter.
struct PolyakKernel {
    keep: f32,
    take: f32,
}

/// The mutable contiguous `f32` data of a parameter's storage.
fn cpu_f32_mut<'a>(s: &'a mut CpuStorage, l: &Layout) -> candle_core::Result<&'a mut [f32]> {
    match (s, l.contiguous_offsets()) {
        (CpuStorage::F32(v), Some((a, b))) => Ok(&mut v[a..b]),
        _ => candle_core::bail!("expected a contiguous f32 parameter"),
    }
}

impl InplaceOp2 for PolyakKernel {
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
        let (keep, take) = (self.keep, self.take);
        crate::host::simd(
            #[inline(always)]
            || {
                for (t, &o) in t.iter_mut().zip(o) {
                    *t = *t * keep + o * take;
                }
            },
        );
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::host::tests::assert_close;
    use rand::SeedableRng;

    /// [`LinearOp`]'s values and gradients (to the parameters and the input) equal candle's own ops on the same
    /// network, frozen and not, on random sizes and batches.
    #[test]
    fn fused_layers_equal_candle_ops() {
        let dev = Device::Cpu;
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for (sizes, rows) in [
            (vec![6, 64, 64, 1], 64),
            (vec![8, 32, 8], 5),
            (vec![3, 1], 1),
        ] {
            let net = Mlp::new(&sizes, &mut rng, &dev).unwrap();
            let mut draw =
                |n: usize| -> Vec<f32> { (0..n).map(|_| rng.random_range(-2.0f32..2.0)).collect() };
            let x = Var::from_vec(draw(rows * sizes[0]), (rows, sizes[0]), &dev).unwrap();
            let c = Tensor::from_vec(
                draw(rows * sizes[sizes.len() - 1]),
                (rows, sizes[sizes.len() - 1]),
                &dev,
            )
            .unwrap();
            for frozen in [false, true] {
                let grads = |out: Tensor| {
                    let v = out.flatten_all().unwrap().to_vec1::<f32>().unwrap();
                    (
                        v,
                        (out * &c).unwrap().sum_all().unwrap().backward().unwrap(),
                    )
                };
                let native = if frozen {
                    net.forward_frozen(x.as_tensor())
                } else {
                    net.forward(x.as_tensor())
                };
                let (want, want_g) = grads(native.unwrap());
                let (got, got_g) = grads(net.forward_fused(x.as_tensor(), frozen).unwrap());
                assert_close(&got, &want, "output");
                let mut vars = vec![x.clone()];
                if !frozen {
                    vars.extend(net.vars());
                }
                for v in &vars {
                    let flat = |g: &GradStore| {
                        g.get(v.as_tensor())
                            .unwrap()
                            .flatten_all()
                            .unwrap()
                            .to_vec1::<f32>()
                            .unwrap()
                    };
                    assert_close(&flat(&got_g), &flat(&want_g), "gradient");
                }
                if frozen {
                    assert!(
                        net.vars()
                            .iter()
                            .all(|v| got_g.get(v.as_tensor()).is_none())
                    );
                }
            }
        }
    }
}
