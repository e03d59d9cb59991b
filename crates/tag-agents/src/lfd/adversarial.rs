//! GAIL-SAC and VAIL-SAC: a discriminator between demonstration pairs and replay samples (VAIL's with a
//! variational bottleneck held at I_c by a dual variable β), and SAC on its reward.

use candle_core::{D, Device, Tensor};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use tag_envs::Demonstrations;

use super::{DemoBuffer, bad};
use crate::agent::Losses;
use crate::buffer::Batch;
use crate::error::{AgentError, Result, check_spaces};
use crate::nn::{Adam, Mlp};
use crate::offpolicy::{Acting, OffPolicy, OffPolicyCore, Schedule, batch_tensors, finite_loss};
use crate::sac::{SacConfig, SacCore};
use crate::state::Parts;

/// The discriminator's settings, shared by GAIL-SAC and VAIL-SAC.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DiscriminatorConfig {
    /// Hidden widths (DAC: 100-100; ours: the learner's width, see `docs/agents.md`).
    pub hidden: Vec<usize>,
    /// Adam learning rate (DAC: 1e-3).
    pub lr: f64,
    /// Weight λ of the gradient penalty mean (‖∇_x D(x̂)‖ − 1)² on interpolates x̂ (DAC: 10; 0: none).
    pub grad_penalty: f64,
    /// Demonstration and replay rows per discriminator step (each).
    pub batch_size: usize,
    /// Latent size of VAIL's encoder (unused by GAIL).
    pub latent_dim: usize,
    /// VAIL's information constraint I_c on the mean KL (Peng et al.: 0.5).
    pub i_c: f64,
    /// VAIL's dual step α_β (Peng et al.: 1e-5).
    pub beta_lr: f64,
    /// VAIL's initial β.
    pub beta_init: f64,
}

impl Default for DiscriminatorConfig {
    fn default() -> Self {
        Self {
            hidden: vec![100, 100],
            lr: 1e-3,
            grad_penalty: 10.0,
            batch_size: 256,
            latent_dim: 32,
            i_c: 0.5,
            beta_lr: 1e-5,
            beta_init: 0.0,
        }
    }
}

impl DiscriminatorConfig {
    fn validate(&self) -> Result<()> {
        crate::error::check_network(self.lr, 0.0, &self.hidden, None)?;
        if !(self.grad_penalty.is_finite() && self.grad_penalty >= 0.0) {
            return Err(bad(
                "disc.grad_penalty",
                self.grad_penalty,
                "the gradient-penalty weight must be finite and >= 0",
            ));
        }
        if self.batch_size == 0 {
            return Err(bad("disc.batch_size", 0.0, "give at least 1 row"));
        }
        if self.latent_dim == 0 {
            return Err(bad(
                "disc.latent_dim",
                0.0,
                "give at least 1 latent dimension",
            ));
        }
        for (name, x) in [
            ("disc.i_c", self.i_c),
            ("disc.beta_lr", self.beta_lr),
            ("disc.beta_init", self.beta_init),
        ] {
            if !(x.is_finite() && x >= 0.0) {
                return Err(bad(name, x, "must be finite and >= 0"));
            }
        }
        Ok(())
    }
}

/// GAIL-SAC's and VAIL-SAC's hyperparameters: SAC's and the discriminator's.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct AdversarialConfig {
    /// SAC underneath.
    #[serde(flatten)]
    pub sac: SacConfig,
    /// The discriminator.
    pub disc: DiscriminatorConfig,
}

/// Which discriminator.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Bottleneck {
    /// GAIL: D(s, a) = σ(f(s, a)), f an MLP.
    None,
    /// VAIL: z ~ N(μ(s, a), σ²(s, a)), D = σ(w·z + b), KL(q(z|s, a) ‖ N(0, I)) held at I_c.
    Variational,
}

/// A discriminator between demonstration pairs (label 1) and replay samples (label 0), whose logit is the
/// policy's reward: log D − log(1 − D), DAC's form, which for D = σ(l) is the logit l itself.
pub struct Discriminator {
    pub(super) cfg: DiscriminatorConfig,
    pub(super) kind: Bottleneck,
    /// GAIL: (s, a) → logit. VAIL: (s, a) → (μ, log σ) of z.
    pub(super) net: Mlp,
    /// VAIL's linear classifier z → logit.
    pub(super) head: Option<Mlp>,
    pub(super) opt: Adam,
    /// VAIL's dual variable.
    pub(super) beta: f64,
    pub(super) dev: Device,
}

/// What one discriminator step measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DiscriminatorStep {
    /// The binary cross-entropy.
    pub bce: f64,
    /// Accuracy on the step's rows (logit > 0 for demonstrations, < 0 for replay).
    pub accuracy: f64,
    /// The gradient penalty (before its weight).
    pub grad_penalty: f64,
    /// VAIL's mean KL (0 for GAIL).
    pub kl: f64,
    /// VAIL's β after the step (0 for GAIL).
    pub beta: f64,
}

impl Discriminator {
    /// A discriminator for (s, a) inputs of `in_dim` = obs + act dimensions.
    pub fn new(
        in_dim: usize,
        cfg: DiscriminatorConfig,
        kind: Bottleneck,
        rng: &mut ChaCha8Rng,
        dev: &Device,
    ) -> Result<Self> {
        cfg.validate()?;
        let out = match kind {
            Bottleneck::None => 1,
            Bottleneck::Variational => 2 * cfg.latent_dim,
        };
        let net = Mlp::layered(in_dim, &cfg.hidden, out, rng, dev)?;
        let head = match kind {
            Bottleneck::None => None,
            Bottleneck::Variational => Some(Mlp::new(&[cfg.latent_dim, 1], rng, dev)?),
        };
        let mut vars = net.vars();
        if let Some(h) = &head {
            vars.extend(h.vars());
        }
        Ok(Self {
            opt: Adam::new(vars, cfg.lr)?,
            beta: cfg.beta_init,
            cfg,
            kind,
            net,
            head,
            dev: dev.clone(),
        })
    }

    /// VAIL's current β.
    pub fn beta(&self) -> f64 {
        self.beta
    }

    /// (μ, log σ) of VAIL's latent.
    fn encode(&self, x: &Tensor, frozen: bool) -> Result<(Tensor, Tensor)> {
        let out = self.net.forward_fused(x, frozen)?;
        let k = self.cfg.latent_dim;
        Ok((
            out.narrow(1, 0, k)?,
            out.narrow(1, k, k)?.clamp(-10f32, 5f32)?,
        ))
    }

    /// The logits of rows `x` = [s, a]; VAIL samples z (training) or takes z = μ (`rng` = None).
    fn logits(
        &self,
        x: &Tensor,
        frozen: bool,
        rng: Option<&mut ChaCha8Rng>,
    ) -> Result<(Tensor, Option<Tensor>)> {
        match (self.kind, &self.head) {
            (Bottleneck::Variational, Some(head)) => {
                let (mu, log_std) = self.encode(x, frozen)?;
                let z = match rng {
                    Some(rng) => {
                        let n = mu.elem_count();
                        let eps: Vec<f32> = (0..n)
                            .map(|_| rng.sample::<f32, _>(StandardNormal))
                            .collect();
                        let eps = Tensor::from_vec(eps, mu.shape(), &self.dev)?;
                        (&mu + (log_std.exp()? * eps)?)?
                    }
                    None => mu.clone(),
                };
                // KL(N(μ, σ²) ‖ N(0, I)) per row = ½ Σ (μ² + σ² − 1 − 2 log σ).
                let kl = ((mu.sqr()? + (log_std.affine(2.0, 0.0)?.exp()?))?
                    - log_std.affine(2.0, 1.0)?)?
                .sum_keepdim(D::Minus1)?
                .affine(0.5, 0.0)?;
                let l = head.forward_fused(&z, frozen)?;
                Ok((l, Some(kl)))
            }
            _ => {
                let l = self.net.forward_fused(x, frozen)?;
                Ok((l, None))
            }
        }
    }

    /// The policy's reward for rows `x` = [s, a]: the logit (VAIL at z = μ), no gradient.
    pub fn reward(&self, x: &Tensor) -> Result<Tensor> {
        Ok(self.logits(x, true, None)?.0.detach())
    }

    /// One step on demonstration rows `expert` against replay rows `policy` (both [s, a], the same number
    /// of rows): BCE + λ · gradient penalty (+ β (KL − I_c) for VAIL), then VAIL's dual step
    /// β ← max(0, β + α_β (KL − I_c)).
    pub fn step(
        &mut self,
        expert: &Tensor,
        policy: &Tensor,
        rng: &mut ChaCha8Rng,
    ) -> Result<DiscriminatorStep> {
        let n = expert.dims()[0];
        let x = Tensor::cat(&[expert, policy], 0)?;
        let (l, kl) = self.logits(&x, false, Some(&mut *rng))?;
        let l_e = l.narrow(0, 0, n)?;
        let l_p = l.narrow(0, n, policy.dims()[0])?;
        // BCE with logits: −log σ(l_e) − log(1 − σ(l_p)) = softplus(−l_e) + softplus(l_p).
        let bce = (softplus(&l_e.neg()?)?.mean_all()? + softplus(&l_p)?.mean_all()?)?;
        let mut loss = bce.clone();
        let mut gp_value = 0.0;
        if self.cfg.grad_penalty > 0.0 && self.kind == Bottleneck::None {
            let eps: Vec<f32> = (0..n).map(|_| rng.random_range(0.0f32..1.0)).collect();
            let eps = Tensor::from_vec(eps, (n, 1), &self.dev)?;
            let mix =
                (expert.broadcast_mul(&eps)? + policy.broadcast_mul(&eps.affine(-1.0, 1.0)?)?)?;
            let g = self.net.input_gradient(&mix)?;
            let norm = (g.sqr()?.sum_keepdim(D::Minus1)? + 1e-12)?.sqrt()?;
            let gp = (norm - 1.0)?.sqr()?.mean_all()?;
            gp_value = finite_loss("discriminator", "grad_penalty", &gp)?;
            loss = (loss + (gp * self.cfg.grad_penalty)?)?;
        }
        let mut kl_value = 0.0;
        if let Some(kl) = kl {
            let kl_mean = kl.mean_all()?;
            kl_value = finite_loss("discriminator", "kl", &kl_mean)?;
            loss = (loss + kl_mean.affine(self.beta, -self.beta * self.cfg.i_c)?)?;
        }
        let bce_value = finite_loss("discriminator", "bce", &bce)?;
        finite_loss("discriminator", "loss", &loss)?;
        self.opt.minimize(&loss, None)?;
        if self.kind == Bottleneck::Variational {
            self.beta = dual_step(self.beta, self.cfg.beta_lr, kl_value, self.cfg.i_c);
        }
        let correct = |t: &Tensor, sign: f32| -> Result<f64> {
            let v = t.flatten_all()?.to_vec1::<f32>()?;
            Ok(v.iter().filter(|&&x| x * sign > 0.0).count() as f64)
        };
        let accuracy = (correct(&l_e, 1.0)? + correct(&l_p, -1.0)?) / (n + policy.dims()[0]) as f64;
        Ok(DiscriminatorStep {
            bce: bce_value,
            accuracy,
            grad_penalty: gp_value,
            kl: kl_value,
            beta: self.beta,
        })
    }

    fn parts<'a>(&'a mut self, p: Parts<'a>) -> Parts<'a> {
        let p = p.net("disc", &self.net);
        let p = match &self.head {
            Some(h) => p.net("disc_head", h),
            None => p,
        };
        p.adam("adam_disc", &mut self.opt)
    }
}

/// VAIL's dual update β ← max(0, β + α_β (KL − I_c)).
pub fn dual_step(beta: f64, beta_lr: f64, kl: f64, i_c: f64) -> f64 {
    (beta + beta_lr * (kl - i_c)).max(0.0)
}

/// softplus(x) = log(1 + eˣ), computed as max(x, 0) + log(1 + e^{−|x|}).
fn softplus(x: &Tensor) -> Result<Tensor> {
    Ok((x.relu()? + (x.abs()?.neg()?.exp()? + 1.0)?.log()?)?)
}

/// GAIL-SAC or VAIL-SAC inside the off-policy shell: one type, the discriminator's [`Bottleneck`] tells them apart.
pub type AdversarialSac = OffPolicy<AdversarialCore>;

/// SAC on a discriminator's reward.
pub struct AdversarialCore {
    pub(super) name: &'static str,
    pub(super) cfg: AdversarialConfig,
    pub(super) sac: SacCore,
    pub(super) disc: Discriminator,
    pub(super) demos: DemoBuffer,
}

impl AdversarialCore {
    /// GAIL-SAC (`Bottleneck::None`) or VAIL-SAC (`Bottleneck::Variational`) for `obs_dim`-D observations,
    /// the action box [`low`, `high`] and the demonstrations `demos`.
    pub fn learner(
        kind: Bottleneck,
        obs_dim: usize,
        low: &[f64],
        high: &[f64],
        cfg: AdversarialConfig,
        demos: &Demonstrations,
    ) -> Result<OffPolicy<Self>> {
        let name = match kind {
            Bottleneck::None => "GAIL-SAC",
            Bottleneck::Variational => "VAIL-SAC",
        };
        cfg.sac.validate()?;
        cfg.disc.validate()?;
        let act_dim = check_spaces(name, obs_dim, low, high)?;
        let demos = DemoBuffer::new(demos, obs_dim, low, high)?;
        let (seed, capacity) = (cfg.sac.seed, cfg.sac.buffer_capacity);
        OffPolicy::build(obs_dim, low, high, seed, capacity, |rng, dev| {
            let sac = SacCore::new(obs_dim, act_dim, cfg.sac.clone(), rng, dev)?;
            let disc = Discriminator::new(obs_dim + act_dim, cfg.disc.clone(), kind, rng, dev)?;
            Ok(AdversarialCore {
                name,
                cfg,
                sac,
                disc,
                demos,
            })
        })
    }

    /// The discriminator.
    pub fn discriminator(&self) -> &Discriminator {
        &self.disc
    }
}

impl OffPolicyCore for AdversarialCore {
    type Config = AdversarialConfig;

    fn name(&self) -> &'static str {
        self.name
    }

    fn config(&self) -> &AdversarialConfig {
        &self.cfg
    }

    fn schedule(&self) -> Schedule {
        self.sac.schedule()
    }

    fn acting(&self) -> &dyn Acting {
        &self.sac
    }

    /// A discriminator step on demonstration pairs against the replay minibatch's first rows, then SAC's
    /// step on the minibatch with its rewards replaced by the discriminator's (the env's reward is not used).
    fn gradient_step(&mut self, replay: &Batch, rng: &mut ChaCha8Rng) -> Result<Losses> {
        let [obs, act, ..] = batch_tensors(replay, self.sac.device())?;
        let k = self.cfg.disc.batch_size.min(replay.len);
        let expert = self.demos.sample(k, rng)?;
        let [e_obs, e_act, ..] = batch_tensors(&expert, self.sac.device())?;
        let e = Tensor::cat(&[e_obs, e_act], 1)?;
        let p = Tensor::cat(&[obs.narrow(0, 0, k)?, act.narrow(0, 0, k)?], 1)?;
        let d = self.disc.step(&e, &p, rng)?;
        let reward = self.disc.reward(&Tensor::cat(&[&obs, &act], 1)?)?;
        let batch = Batch {
            reward: reward.flatten_all()?.to_vec1::<f32>()?,
            ..replay.clone()
        };
        let mut losses = self.sac.step_host(self.name, &batch, rng)?;
        losses.extend([
            ("disc_bce", d.bce),
            ("disc_accuracy", d.accuracy),
            ("disc_grad_penalty", d.grad_penalty),
        ]);
        if self.disc.kind == Bottleneck::Variational {
            losses.extend([("disc_kl", d.kl), ("beta", d.beta)]);
        }
        Ok(losses)
    }

    fn parts(&mut self) -> Parts<'_> {
        let p = self.sac.parts();
        self.disc.parts(p)
    }

    fn extra_state(&self) -> serde_json::Value {
        serde_json::json!({
            "demo_fingerprint": self.demos.fingerprint.to_string(),
            "beta_bits": self.disc.beta.to_bits(),
        })
    }

    fn load_extra_state(&mut self, v: &serde_json::Value) -> Result<()> {
        self.demos.check_fingerprint(v)?;
        let bits = v
            .get("beta_bits")
            .and_then(serde_json::Value::as_u64)
            .ok_or_else(|| AgentError::Checkpoint("the checkpoint lacks β".into()))?;
        self.disc.beta = f64::from_bits(bits);
        Ok(())
    }
}

impl crate::CheckedConfig for AdversarialConfig {
    fn validate(&self) -> Result<()> {
        self.sac.validate()?;
        self.disc.validate()
    }
}

#[cfg(test)]
mod tests {
    use candle_core::{Device, Tensor};
    use rand::{Rng, SeedableRng};

    use super::*;

    use crate::nn::Mlp;

    fn toy_pairs(n: usize, expert: bool, rng: &mut ChaCha8Rng) -> Tensor {
        // Expert: a = s; random: a uniform on the box.
        let mut v = Vec::with_capacity(4 * n);
        for _ in 0..n {
            let s = [
                rng.random_range(-0.9f32..0.9),
                rng.random_range(-0.9f32..0.9),
            ];
            let a = if expert {
                s
            } else {
                [
                    rng.random_range(-1.0f32..1.0),
                    rng.random_range(-1.0f32..1.0),
                ]
            };
            v.extend(s);
            v.extend(a);
        }
        Tensor::from_vec(v, (n, 4), &Device::Cpu).unwrap()
    }

    fn held_out_accuracy(d: &Discriminator, rng: &mut ChaCha8Rng) -> f64 {
        let e = d
            .reward(&toy_pairs(500, true, rng))
            .unwrap()
            .flatten_all()
            .unwrap();
        let p = d
            .reward(&toy_pairs(500, false, rng))
            .unwrap()
            .flatten_all()
            .unwrap();
        let e = e.to_vec1::<f32>().unwrap();
        let p = p.to_vec1::<f32>().unwrap();
        (e.iter().filter(|&&x| x > 0.0).count() + p.iter().filter(|&&x| x < 0.0).count()) as f64
            / 1000.0
    }

    #[test]
    fn the_discriminators_separate_expert_from_random_pairs() {
        for kind in [Bottleneck::None, Bottleneck::Variational] {
            let mut rng = ChaCha8Rng::seed_from_u64(4);
            let cfg = DiscriminatorConfig {
                hidden: vec![32, 32],
                ..DiscriminatorConfig::default()
            };
            let mut d = Discriminator::new(4, cfg, kind, &mut rng, &Device::Cpu).unwrap();
            let before = held_out_accuracy(&d, &mut rng);
            // GAIL's gradient penalty (λ = 10) holds its slope near 1, so it separates more slowly than
            // VAIL's: 2000 steps of 64 + 64 rows (measured: 0.89 held-out after 2000, 0.99 for VAIL).
            for _ in 0..2000 {
                let e = toy_pairs(64, true, &mut rng);
                let p = toy_pairs(64, false, &mut rng);
                d.step(&e, &p, &mut rng).unwrap();
            }
            let after = held_out_accuracy(&d, &mut rng);
            assert!(
                after >= 0.85,
                "{kind:?}: held-out accuracy {before} → {after}"
            );
        }
    }

    #[test]
    fn the_gradient_penalty_uses_the_exact_input_gradient() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let net = Mlp::new(&[3, 8, 8, 1], &mut rng, &Device::Cpu).unwrap();
        let x = [0.3f32, -0.2, 0.7];
        let g = net
            .input_gradient(&Tensor::from_slice(&x, (1, 3), &Device::Cpu).unwrap())
            .unwrap()
            .to_vec2::<f32>()
            .unwrap();
        let f = |x: &[f32]| {
            let t = Tensor::from_slice(x, (1, 3), &Device::Cpu).unwrap();
            net.forward(&t).unwrap().to_vec2::<f32>().unwrap()[0][0] as f64
        };
        for i in 0..3 {
            let h = 1e-2f32;
            let (mut up, mut dn) = (x, x);
            up[i] += h;
            dn[i] -= h;
            let fd = (f(&up) - f(&dn)) / (2.0 * h as f64);
            assert!(
                (fd - g[0][i] as f64).abs() < 1e-3,
                "dim {i}: {fd} vs {}",
                g[0][i]
            );
        }
    }

    #[test]
    fn beta_rises_while_the_kl_exceeds_i_c_and_falls_back_to_zero_below_it() {
        let (lr, i_c) = (1e-5, 0.5);
        let mut beta = 0.0;
        let mut last = beta;
        for _ in 0..100 {
            beta = dual_step(beta, lr, 1.5, i_c);
            assert!(beta > last);
            last = beta;
        }
        assert!((beta - 100.0 * lr).abs() < 1e-12, "{beta}");
        for _ in 0..300 {
            beta = dual_step(beta, lr, 0.1, i_c);
            assert!(beta <= last);
            last = beta;
        }
        assert_eq!(beta, 0.0, "held at 0 once the constraint is slack");
        // The discriminator applies it to its own KL: a fresh encoder's KL is far above 0.5 at first.
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let cfg = DiscriminatorConfig {
            hidden: vec![16],
            beta_lr: 1e-2,
            ..DiscriminatorConfig::default()
        };
        let mut d =
            Discriminator::new(4, cfg, Bottleneck::Variational, &mut rng, &Device::Cpu).unwrap();
        let e = toy_pairs(32, true, &mut rng);
        let p = toy_pairs(32, false, &mut rng);
        let s = d.step(&e, &p, &mut rng).unwrap();
        assert_eq!(s.beta, dual_step(0.0, 1e-2, s.kl, 0.5));
        assert_eq!(s.beta > 0.0, s.kl > 0.5, "kl {}", s.kl);
    }
}
