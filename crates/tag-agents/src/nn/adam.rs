//! Adam with saveable moments and gradient-norm clipping: one host-side loop per parameter, in place.

use std::cell::RefCell;

use candle_core::{CpuStorage, Layout, Var};

use super::{Polyak, check_targets, cpu_f32_mut};
use crate::error::{AgentError, Result};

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
    pub(crate) vars: Vec<Var>,
    pub(crate) m: Vec<Vec<f32>>,
    pub(crate) v: Vec<Vec<f32>>,
    pub(crate) t: u64,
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
    /// θ, m and v updated in place from g (all of one length); with `target`, its θ_t averaged toward the
    /// updated θ in the same pass ([`Polyak`]).
    fn apply(
        &self,
        theta: &mut [f32],
        g: &[f32],
        m: &mut [f32],
        v: &mut [f32],
        target: Option<(&mut [f32], Polyak)>,
    ) -> candle_core::Result<()> {
        let n = theta.len();
        if g.len() != n || m.len() != n || v.len() != n {
            candle_core::bail!("adam: parameter, gradient and moments differ in size");
        }
        // Indexing over equal-length slices (rather than a zip of four iterators) lets the loop vectorise, and
        // `simd` compiles it for AVX-512 or AVX2 where the CPU has them (the same bits: no fused operations).
        let (theta, m, v, g) = (&mut theta[..n], &mut m[..n], &mut v[..n], &g[..n]);
        let k = *self;
        match target {
            None => crate::kernels::simd(
                #[inline(always)]
                || {
                    for i in 0..n {
                        k.element(&mut theta[i], g[i], &mut m[i], &mut v[i]);
                    }
                },
            ),
            Some((t, polyak)) => {
                if t.len() != n {
                    candle_core::bail!("polyak: {} vs {n} elements", t.len());
                }
                let t = &mut t[..n];
                crate::kernels::simd(
                    #[inline(always)]
                    || {
                        for i in 0..n {
                            k.element(&mut theta[i], g[i], &mut m[i], &mut v[i]);
                            t[i] = polyak.apply(t[i], theta[i]);
                        }
                    },
                );
            }
        }
        Ok(())
    }

    /// One element of the formula in [`Adam`].
    #[inline(always)]
    fn element(self, theta: &mut f32, gi: f32, m: &mut f32, v: &mut f32) {
        let mi = *m * self.beta1 + gi * self.one_minus_beta1;
        let vi = *v * self.beta2 + (gi * gi) * self.one_minus_beta2;
        // A moment below f32's smallest normal number is flushed to 0. A parameter whose gradient has been 0 for
        // ≈ 800 steps (a dead ReLU unit) has m shrunk by β₁ = 0.9 per step into the subnormal range, where every
        // multiply on it costs ≈ 100 cycles on x86 (it cost a quarter of a small SAC step); the flush cannot
        // change θ's update (lr · 1e-38 / ε is far below θ's last bit) nor a later moment unless |g| < 1e-37.
        // Checked: the 78 ci cells' records are bit-identical with and without it.
        let mi = if mi.abs() < f32::MIN_POSITIVE {
            0.0
        } else {
            mi
        };
        let vi = if vi < f32::MIN_POSITIVE { 0.0 } else { vi };
        *m = mi;
        *v = vi;
        *theta -= (mi * self.step) / ((vi * self.c2).sqrt() + self.eps);
    }
}

/// One Adam update of a parameter from its host gradient `g`, with the moments borrowed from [`Adam`].
struct AdamKernel<'a> {
    m: RefCell<&'a mut [f32]>,
    v: RefCell<&'a mut [f32]>,
    g: &'a [f32],
    k: AdamStep,
    /// A target parameter averaged toward this one in the same pass.
    target: Option<(&'a Var, Polyak)>,
}

impl candle_core::InplaceOp1 for AdamKernel<'_> {
    fn name(&self) -> &'static str {
        "tag-adam-host"
    }

    fn cpu_fwd(&self, s1: &mut CpuStorage, l1: &Layout) -> candle_core::Result<()> {
        let theta = cpu_f32_mut(s1, l1)?;
        let g = self.g;
        let (mut m, mut v) = (self.m.borrow_mut(), self.v.borrow_mut());
        match self.target {
            None => self.k.apply(theta, g, &mut m, &mut v, None),
            // The target's storage is another `Var`'s (a deep clone), locked here while this one is.
            Some((target, polyak)) => target.as_tensor().inplace_op1(&TargetPass {
                theta: RefCell::new(theta),
                g,
                m: RefCell::new(&mut m),
                v: RefCell::new(&mut v),
                k: self.k,
                polyak,
            }),
        }
    }
}

/// The pass of [`AdamKernel`] with a target, run on the target's storage: θ, m, v and θ_t element by element.
struct TargetPass<'a> {
    theta: RefCell<&'a mut [f32]>,
    g: &'a [f32],
    m: RefCell<&'a mut [f32]>,
    v: RefCell<&'a mut [f32]>,
    k: AdamStep,
    polyak: Polyak,
}

impl candle_core::InplaceOp1 for TargetPass<'_> {
    fn name(&self) -> &'static str {
        "tag-adam-polyak"
    }

    fn cpu_fwd(&self, s1: &mut CpuStorage, l1: &Layout) -> candle_core::Result<()> {
        let t = cpu_f32_mut(s1, l1)?;
        let (mut theta, mut m, mut v) = (
            self.theta.borrow_mut(),
            self.m.borrow_mut(),
            self.v.borrow_mut(),
        );
        self.k
            .apply(&mut theta, self.g, &mut m, &mut v, Some((t, self.polyak)))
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

    /// One step from host gradients, one per parameter in this optimiser's order. With `targets` (one per parameter, same order), each
    /// target is averaged toward its updated parameter in the same pass.
    fn step_host<'g>(
        &mut self,
        grads: impl IntoIterator<Item = &'g [f32]>,
        targets: Option<(&[Var], Polyak)>,
    ) -> Result<()> {
        if let Some((t, _)) = targets {
            check_targets(&self.vars, t)?;
        }
        let k = self.next_step();
        let mut used = 0;
        for (i, (((var, m), v), g)) in self
            .vars
            .iter()
            .zip(&mut self.m)
            .zip(&mut self.v)
            .zip(grads)
            .enumerate()
        {
            let op = AdamKernel {
                m: RefCell::new(m),
                v: RefCell::new(v),
                g,
                k,
                target: targets.map(|(t, polyak)| (&t[i], polyak)),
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
    /// clipped to `clip` first when set ([`clip_grad_norm`]): the one clip-then-step of every gradient step.
    pub(crate) fn step_clipped(
        &mut self,
        mut grads: Vec<&mut [f32]>,
        clip: Option<f64>,
    ) -> Result<()> {
        if let Some(c) = clip {
            clip_grad_norm(&mut grads, c);
        }
        self.step_host(grads.into_iter().map(|g| &*g), None)
    }

    /// [`Adam::step_clipped`], then Polyak averaging θ_t ← (1 − τ) θ_t + τ θ of the target networks' parameters
    /// `targets` (one per parameter of this optimiser, same order and shapes) toward the updated ones, in the
    /// same pass over the parameters: what `Mlp::polyak_from` does, in the same arithmetic, without a second
    /// pass. Nothing reads a target between its online network's Adam step and its averaging, so the result is
    /// the same as averaging at the end of the gradient step.
    pub(crate) fn step_clipped_polyak(
        &mut self,
        mut grads: Vec<&mut [f32]>,
        clip: Option<f64>,
        targets: &[Var],
        tau: f64,
    ) -> Result<()> {
        if let Some(c) = clip {
            clip_grad_norm(&mut grads, c);
        }
        let polyak = Polyak::new(tau);
        self.step_host(grads.into_iter().map(|g| &*g), Some((targets, polyak)))
    }

    /// One step on `loss` on candle's autograd: its gradients (zero for a parameter it does not reach), then
    /// [`Adam::step_clipped`]. The candle references' step (`*/reference.rs`); test code only.
    #[cfg(test)]
    pub(crate) fn minimize(&mut self, loss: &candle_core::Tensor, clip: Option<f64>) -> Result<()> {
        let store = loss.backward()?;
        let mut grads = (self.vars.iter())
            .map(|v| match store.get(v.as_tensor()) {
                Some(g) => g.flatten_all()?.to_vec1::<f32>(),
                None => Ok(vec![0.0; v.elem_count()]),
            })
            .collect::<candle_core::Result<Vec<_>>>()?;
        self.step_clipped(grads.iter_mut().map(|g| g.as_mut_slice()).collect(), clip)
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.t
    }
}

/// Gradient-norm clipping, PyTorch's `clip_grad_norm_`: when the global L2 norm of `grads` exceeds `max_norm`,
/// every gradient is scaled by `max_norm / (norm + 1e-6)`. Returns the norm before clipping.
pub fn clip_grad_norm(grads: &mut [&mut [f32]], max_norm: f64) -> f64 {
    let sq: f64 = grads
        .iter()
        .map(|g| g.iter().map(|&x| x * x).sum::<f32>() as f64)
        .sum();
    let norm = sq.sqrt();
    if norm > max_norm && norm.is_finite() {
        let scale = (max_norm / (norm + 1e-6)) as f32;
        for g in grads.iter_mut() {
            g.iter_mut().for_each(|x| *x *= scale);
        }
    }
    norm
}

#[cfg(test)]
mod tests {
    use candle_core::Device;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::nn::Mlp;

    fn bits(vars: &[Var]) -> Vec<u32> {
        vars.iter()
            .flat_map(|v| {
                v.as_tensor()
                    .flatten_all()
                    .unwrap()
                    .to_vec1::<f32>()
                    .unwrap()
            })
            .map(f32::to_bits)
            .collect()
    }

    /// Adam with its target's Polyak averaging in the same pass leaves the parameters, the moments and the
    /// target with the bits of an Adam step followed by `Mlp::polyak_from`, step after step, clipped or not.
    #[test]
    fn the_fused_polyak_keeps_the_bits() {
        let dev = Device::Cpu;
        let mut rng = ChaCha8Rng::seed_from_u64(31);
        let online = Mlp::new(&[5, 32, 17, 3], &mut rng, &dev).unwrap();
        let build = || {
            let net = online.deep_clone().unwrap();
            let target = net.deep_clone().unwrap();
            let opt = Adam::new(net.vars(), 1e-3).unwrap();
            (net, target, opt)
        };
        let ((net_a, target_a, mut opt_a), (net_b, target_b, mut opt_b)) = (build(), build());
        for (step, clip) in [None, Some(0.1), None].into_iter().enumerate() {
            let mut grads: Vec<Vec<f32>> = (net_a.vars().iter())
                .map(|v| {
                    (0..v.elem_count())
                        .map(|_| rng.random_range(-1.0f32..1.0))
                        .collect()
                })
                .collect();
            let mut copy = grads.clone();
            opt_a
                .step_clipped(grads.iter_mut().map(|g| g.as_mut_slice()).collect(), clip)
                .unwrap();
            target_a.polyak_from(&net_a, 0.005).unwrap();
            let copies = copy.iter_mut().map(|g| g.as_mut_slice()).collect();
            (opt_b)
                .step_clipped_polyak(copies, clip, &target_b.vars(), 0.005)
                .unwrap();
            assert_eq!(bits(&net_a.vars()), bits(&net_b.vars()), "step {step}: θ");
            assert_eq!(
                bits(&target_a.vars()),
                bits(&target_b.vars()),
                "step {step}: θ_t"
            );
            assert_eq!(opt_a.m, opt_b.m, "step {step}: m");
            assert_eq!(opt_a.v, opt_b.v, "step {step}: v");
        }
        // A target of other shapes is refused before any parameter moves.
        let other = Mlp::new(&[5, 8, 3], &mut rng, &dev).unwrap();
        let before = bits(&net_b.vars());
        let mut grads: Vec<Vec<f32>> = (net_b.vars().iter())
            .map(|v| vec![0.5; v.elem_count()])
            .collect();
        let g = grads.iter_mut().map(|g| g.as_mut_slice()).collect();
        let err = opt_b.step_clipped_polyak(g, None, &other.vars(), 0.005);
        assert!(
            matches!(err, Err(AgentError::InvalidConfig { .. })),
            "{err:?}"
        );
        assert_eq!(bits(&net_b.vars()), before);
    }
}
