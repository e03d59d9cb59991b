//! The discriminators' step on the host (`crate::host`): the BCE on demonstration rows against replay rows,
//! GAIL's gradient penalty (a second backward through the input gradient) or VAIL's bottleneck, their
//! gradients written out, then one Adam step and VAIL's dual step.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::{Bottleneck, Discriminator, DiscriminatorStep, dual_step};
use crate::error::{AgentError, Result};
use crate::host::{Acts, BackwardBufs, InputGrad, NetGrads, clamp_slope};
use crate::offpolicy::finite_value;

/// VAIL's clamp of log σ.
const LOG_STD: (f32, f32) = (-10.0, 5.0);

/// The step's buffers, reused from one step to the next.
#[derive(Debug, Default)]
pub(crate) struct Scratch {
    /// The network on [expert; policy] rows (or on the rows of a reward).
    acts: Acts,
    /// VAIL's head on z.
    head_acts: Acts,
    /// GAIL's network on the interpolates x̂.
    mix_acts: Acts,
    input_grad: InputGrad,
    grads: NetGrads,
    head_grads: NetGrads,
    penalty_grads: NetGrads,
    /// ∂L/∂(logits), then VAIL's ∂L/∂z.
    g: Vec<f32>,
    /// VAIL's ε, or GAIL's interpolation weights.
    eps: Vec<f32>,
    /// VAIL's ∂L/∂(network output), or GAIL's ∂(λ · penalty)/∂(∇ₓD).
    g_out: Vec<f32>,
    bufs: BackwardBufs,
}

/// The terms of one step's loss, measured before the optimiser's step (its gradients are in the scratch).
#[derive(Clone, Copy, Debug)]
pub(super) struct Terms {
    pub(super) bce: f32,
    pub(super) grad_penalty: f32,
    pub(super) kl: f32,
    pub(super) accuracy: f64,
}

/// softplus(x) = log(1 + eˣ), computed as max(x, 0) + log(1 + e^{−|x|}).
fn softplus(x: f32) -> f32 {
    x.max(0.0) + (1.0 + (-x.abs()).exp()).ln()
}

/// σ(x) = 1 / (1 + e^{−x}) = softplus′(x), without overflow.
fn sigmoid(x: f32) -> f32 {
    if x >= 0.0 {
        1.0 / (1.0 + (-x).exp())
    } else {
        let e = x.exp();
        e / (1.0 + e)
    }
}

impl Discriminator {
    fn in_dim(&self) -> usize {
        self.net.sizes()[0]
    }

    /// Rows of `x` (`rows × in_dim`), or `Err` when `x` is empty or not whole rows.
    fn rows(&self, what: &'static str, x: &[f32]) -> Result<usize> {
        let d = self.in_dim();
        if x.is_empty() || !x.len().is_multiple_of(d) {
            return Err(AgentError::Dimension {
                what,
                expected: d * (x.len() / d).max(1),
                got: x.len(),
            });
        }
        Ok(x.len() / d)
    }

    /// One step on demonstration rows `expert` against replay rows `policy` (both `n × in_dim`, [s, a] each):
    /// BCE + λ · gradient penalty (GAIL) or BCE + β (KL − I_c) (VAIL), one Adam step, then VAIL's dual step
    /// β ← max(0, β + α_β (KL − I_c)).
    pub fn step(
        &mut self,
        expert: &[f32],
        policy: &[f32],
        rng: &mut ChaCha8Rng,
    ) -> Result<DiscriminatorStep> {
        let mut s = std::mem::take(&mut self.scratch);
        let out = self.step_in(&mut s, expert, policy, rng);
        self.scratch = s;
        out
    }

    fn step_in(
        &mut self,
        s: &mut Scratch,
        expert: &[f32],
        policy: &[f32],
        rng: &mut ChaCha8Rng,
    ) -> Result<DiscriminatorStep> {
        let t = self.gradients(s, expert, policy, rng)?;
        let lambda = self.cfg.grad_penalty;
        let grad_penalty = finite_value("discriminator", "grad_penalty", t.grad_penalty as f64)?;
        let kl = finite_value("discriminator", "kl", t.kl as f64)?;
        let bce = finite_value("discriminator", "bce", t.bce as f64)?;
        let loss = bce + lambda * grad_penalty + self.beta * (kl - self.cfg.i_c);
        finite_value("discriminator", "loss", loss)?;
        let mut grads: Vec<&mut [f32]> = s.grads.slices_mut().collect();
        if self.head.is_some() {
            grads.extend(s.head_grads.slices_mut());
        }
        self.opt.step_clipped(grads, None)?;
        if self.kind == Bottleneck::Variational {
            self.beta = dual_step(self.beta, self.cfg.beta_lr, kl, self.cfg.i_c);
        }
        Ok(DiscriminatorStep {
            bce,
            accuracy: t.accuracy,
            grad_penalty,
            kl,
            beta: self.beta,
        })
    }

    /// The step's loss terms, and its gradients to the network's parameters into `s.grads` (to VAIL's head's
    /// into `s.head_grads`), at the parameters as they are. Random draws, in order: VAIL's ε (one per latent of
    /// each row, row by row), GAIL's interpolation weights (one per pair).
    pub(super) fn gradients(
        &self,
        s: &mut Scratch,
        expert: &[f32],
        policy: &[f32],
        rng: &mut ChaCha8Rng,
    ) -> Result<Terms> {
        let n = self.rows("discriminator expert rows", expert)?;
        if policy.len() != expert.len() {
            return Err(AgentError::Dimension {
                what: "discriminator replay rows (as many as the expert rows)",
                expected: expert.len(),
                got: policy.len(),
            });
        }
        let (d, rows) = (self.in_dim(), 2 * n);
        let net = self.net.host()?;
        let x = s.acts.input_mut(rows, d);
        x[..n * d].copy_from_slice(expert);
        x[n * d..].copy_from_slice(policy);
        net.forward(&mut s.acts);

        // VAIL: z = μ + σ ε from the encoder's (μ, log σ), its KL to N(0, I), and the head's logit of z.
        let mut kl = 0.0f32;
        let head = match (&self.head, self.kind) {
            (Some(h), Bottleneck::Variational) => Some(h.host()?),
            _ => None,
        };
        if let Some(head) = &head {
            let k = self.cfg.latent_dim;
            s.eps.clear();
            s.eps
                .extend((0..rows * k).map(|_| rng.sample::<f32, _>(StandardNormal)));
            let z = s.head_acts.input_mut(rows, k);
            let out = s.acts.output();
            for ((z, eps), out) in z
                .chunks_exact_mut(k)
                .zip(s.eps.chunks_exact(k))
                .zip(out.chunks_exact(2 * k))
            {
                // KL(N(μ, σ²) ‖ N(0, I)) of a row = ½ Σ (μ² + σ² − 1 − 2 log σ).
                let mut row = 0.0f32;
                for j in 0..k {
                    let (mu, ls) = (out[j], out[k + j].clamp(LOG_STD.0, LOG_STD.1));
                    z[j] = mu + ls.exp() * eps[j];
                    row += mu * mu + (2.0 * ls).exp() - (2.0 * ls + 1.0);
                }
                kl += 0.5 * row;
            }
            kl /= rows as f32;
            head.forward(&mut s.head_acts);
        }

        // BCE with logits: mean softplus(−l_e) + mean softplus(l_p); ∂/∂l_e = −σ(−l_e)/n, ∂/∂l_p = σ(l_p)/n.
        let logits = match &head {
            Some(_) => s.head_acts.output(),
            None => s.acts.output(),
        };
        let inv_n = 1.0 / n as f32;
        let (mut bce_e, mut bce_p, mut correct) = (0.0f32, 0.0f32, 0usize);
        s.g.clear();
        for &l in &logits[..n] {
            bce_e += softplus(-l);
            correct += usize::from(l > 0.0);
            s.g.push(-sigmoid(-l) * inv_n);
        }
        for &l in &logits[n..] {
            bce_p += softplus(l);
            correct += usize::from(l < 0.0);
            s.g.push(sigmoid(l) * inv_n);
        }
        let terms = Terms {
            bce: bce_e * inv_n + bce_p * inv_n,
            grad_penalty: 0.0,
            kl,
            accuracy: correct as f64 / rows as f64,
        };

        let Some(head) = &head else {
            net.backward(&s.acts, &mut s.g, &mut s.bufs, Some(&mut s.grads), None);
            if self.cfg.grad_penalty > 0.0 {
                let gp = self.penalty(&net, s, expert, policy, rng);
                return Ok(Terms {
                    grad_penalty: gp,
                    ..terms
                });
            }
            return Ok(terms);
        };

        // VAIL: back through the head to z, then to (μ, log σ): ∂μ = ∂z + (β/N) μ,
        // ∂log σ = ∂z ε σ + (β/N)(σ² − 1), through the clamp's slope.
        let k = self.cfg.latent_dim;
        head.backward(
            &s.head_acts,
            &mut s.g,
            &mut s.bufs,
            Some(&mut s.head_grads),
            Some(0..k),
        );
        let c = (self.beta / rows as f64) as f32;
        s.g_out.clear();
        let out = s.acts.output();
        for ((dz, eps), out) in
            s.g.chunks_exact(k)
                .zip(s.eps.chunks_exact(k))
                .zip(out.chunks_exact(2 * k))
        {
            s.g_out.extend((0..k).map(|j| dz[j] + c * out[j]));
            s.g_out.extend((0..k).map(|j| {
                let raw = out[k + j];
                let ls = raw.clamp(LOG_STD.0, LOG_STD.1);
                let g_ls = dz[j] * eps[j] * ls.exp() + c * ((2.0 * ls).exp() - 1.0);
                g_ls * clamp_slope(raw, LOG_STD.0, LOG_STD.1)
            }));
        }
        net.backward(&s.acts, &mut s.g_out, &mut s.bufs, Some(&mut s.grads), None);
        Ok(terms)
    }

    /// GAIL's gradient penalty mean (‖∇ₓD(x̂)‖ − 1)² on x̂ = ε x_e + (1 − ε) x_p, ε ~ U[0, 1) per pair, with
    /// ‖g‖ = √(Σ g² + 10⁻¹²); λ times its gradient to the weights is added to `s.grads`. Returns the penalty.
    fn penalty(
        &self,
        net: &crate::host::HostNet<'_>,
        s: &mut Scratch,
        expert: &[f32],
        policy: &[f32],
        rng: &mut ChaCha8Rng,
    ) -> f32 {
        let (d, n) = (self.in_dim(), expert.len() / self.in_dim());
        s.eps.clear();
        s.eps.extend((0..n).map(|_| rng.random_range(0.0f32..1.0)));
        let mix = s.mix_acts.input_mut(n, d);
        for (((x, e), p), &w) in mix
            .chunks_exact_mut(d)
            .zip(expert.chunks_exact(d))
            .zip(policy.chunks_exact(d))
            .zip(&s.eps)
        {
            for j in 0..d {
                x[j] = e[j] * w + p[j] * (1.0 - w);
            }
        }
        net.forward(&mut s.mix_acts);
        net.input_gradient(&s.mix_acts, &mut s.input_grad);
        // ∂(λ · mean (‖g‖ − 1)²)/∂g = λ (2/n) (‖g‖ − 1) g / ‖g‖.
        let (lambda, inv_n) = (self.cfg.grad_penalty as f32, 1.0 / n as f32);
        let mut gp = 0.0f32;
        s.g_out.clear();
        for g in s.input_grad.g.chunks_exact(d) {
            let norm = (g.iter().map(|v| v * v).sum::<f32>() + 1e-12).sqrt();
            gp += (norm - 1.0) * (norm - 1.0);
            let scale = lambda * 2.0 * inv_n * (norm - 1.0) / norm;
            s.g_out.extend(g.iter().map(|v| v * scale));
        }
        net.input_gradient_backward(
            &s.mix_acts,
            &s.input_grad,
            &s.g_out,
            &mut s.bufs,
            &mut s.penalty_grads,
        );
        for (w, p) in s.grads.w.iter_mut().zip(&s.penalty_grads.w) {
            w.iter_mut().zip(p).for_each(|(w, p)| *w += p);
        }
        gp * inv_n
    }

    /// The policy's reward for rows `x` (`rows × in_dim`, [s, a] each): the logit (VAIL's at z = μ).
    pub fn reward(&mut self, x: &[f32]) -> Result<Vec<f32>> {
        let rows = self.rows("discriminator reward rows", x)?;
        let s = &mut self.scratch;
        let net = self.net.host()?;
        s.acts.input_mut(rows, x.len() / rows).copy_from_slice(x);
        net.forward(&mut s.acts);
        Ok(match &self.head {
            Some(head) => {
                let k = self.cfg.latent_dim;
                let z = s.head_acts.input_mut(rows, k);
                for (z, out) in z
                    .chunks_exact_mut(k)
                    .zip(s.acts.output().chunks_exact(2 * k))
                {
                    z.copy_from_slice(&out[..k]);
                }
                head.host()?.forward(&mut s.head_acts);
                s.head_acts.output().to_vec()
            }
            None => s.acts.output().to_vec(),
        })
    }
}

#[cfg(test)]
mod tests {
    use candle_core::{Device, Tensor};
    use rand::SeedableRng;

    use super::*;
    use crate::lfd::{Bottleneck, DiscriminatorConfig};
    use crate::nn::Mlp;
    use crate::testing::{assert_close, assert_grads_close, uniform};

    /// The host step's loss terms and gradients equal candle's autograd on the same losses built from candle's
    /// own ops (`reference.rs`, with the same draws), for GAIL (with and without its penalty) and VAIL, at the
    /// sparse-reach and the paper's sizes; the reward too.
    #[test]
    fn host_gradients_equal_candle_autograd() {
        let dev = Device::Cpu;
        for (kind, lambda, d, hidden, n) in [
            (Bottleneck::None, 10.0, 4, 64, 64),
            (Bottleneck::None, 0.0, 4, 64, 64),
            (Bottleneck::None, 10.0, 14, 256, 32),
            (Bottleneck::Variational, 10.0, 4, 64, 64),
            (Bottleneck::Variational, 10.0, 14, 256, 32),
        ] {
            let mut rng = ChaCha8Rng::seed_from_u64(8);
            let cfg = DiscriminatorConfig {
                hidden: vec![hidden, hidden],
                grad_penalty: lambda,
                beta_init: 0.3,
                ..DiscriminatorConfig::default()
            };
            let disc = Discriminator::new(d, cfg, kind, &mut rng, &dev).unwrap();
            let (e, p) = (uniform(n * d, &mut rng), uniform(n * d, &mut rng));
            let mut s = Scratch::default();
            let got = disc.gradients(&mut s, &e, &p, &mut rng.clone()).unwrap();
            let want = disc.reference_loss(&e, &p, &mut rng.clone()).unwrap();
            let scalar = |t: &Tensor| t.to_scalar::<f32>().unwrap();
            assert_close(&[got.bce], &[scalar(&want.bce)], "bce");
            assert_close(
                &[got.grad_penalty],
                &[scalar(&want.grad_penalty)],
                "penalty",
            );
            assert_close(&[got.kl], &[scalar(&want.kl)], "kl");
            assert_eq!(got.accuracy, want.accuracy, "accuracy");
            let store = want.loss.backward().unwrap();
            assert_grads_close(disc.net.vars(), s.grads.slices(), &store, "network grad");
            if let Some(h) = &disc.head {
                assert_grads_close(h.vars(), s.head_grads.slices(), &store, "head grad");
            }
            let mut disc = disc;
            let x = uniform(5 * d, &mut rng);
            let want = disc
                .reference_reward(&Tensor::from_vec(x.clone(), (5, d), &dev).unwrap())
                .unwrap();
            assert_close(&disc.reward(&x).unwrap(), &want, "reward");
        }
    }

    /// ∇ₓD on the host against central differences of the network's own output.
    #[test]
    fn the_input_gradient_is_the_exact_one() {
        let dev = Device::Cpu;
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let net = Mlp::new(&[3, 8, 8, 1], &mut rng, &dev).unwrap();
        let host = net.host().unwrap();
        let x = [0.3f32, -0.2, 0.7, -0.5, 0.1, 0.9];
        let mut acts = Acts::default();
        acts.input_mut(2, 3).copy_from_slice(&x);
        host.forward(&mut acts);
        let mut ig = InputGrad::default();
        host.input_gradient(&acts, &mut ig);
        let f = |x: &[f32]| {
            let mut a = Acts::default();
            a.input_mut(1, 3).copy_from_slice(x);
            host.forward(&mut a);
            a.output()[0] as f64
        };
        for (row, g) in x.chunks_exact(3).zip(ig.g.chunks_exact(3)) {
            for i in 0..3 {
                let h = 1e-2f32;
                let (mut up, mut dn) = (row.to_vec(), row.to_vec());
                up[i] += h;
                dn[i] -= h;
                let fd = (f(&up) - f(&dn)) / (2.0 * h as f64);
                assert!((fd - g[i] as f64).abs() < 1e-3, "dim {i}: {fd} vs {}", g[i]);
            }
        }
    }
}
