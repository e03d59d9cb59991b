//! GAIL-SAC and VAIL-SAC: a discriminator between demonstration pairs and replay samples (VAIL's with a
//! variational bottleneck held at I_c by a dual variable β), and SAC on its reward.

use candle_core::Device;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tag_envs::Demonstrations;

use super::{DemoBuffer, bad};
use crate::agent::Losses;
use crate::buffer::Batch;
use crate::error::{AgentError, Result, check_spaces};
use crate::host::concat_rows;
use crate::nn::{Adam, Mlp};
use crate::offpolicy::{Acting, OffPolicy, OffPolicyCore, Schedule};
use crate::sac::{SacConfig, SacCore};
use crate::state::Parts;

mod host;
#[cfg(test)]
mod reference;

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
        crate::error::check_non_negative(&[
            ("disc.i_c", self.i_c),
            ("disc.beta_lr", self.beta_lr),
            ("disc.beta_init", self.beta_init),
        ])?;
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
/// policy's reward: log D − log(1 − D), DAC's form, which for D = σ(l) is the logit l itself. Its step runs on
/// the host kernels (`adversarial/host.rs`).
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
    scratch: host::Scratch,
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
            scratch: host::Scratch::default(),
        })
    }

    /// VAIL's current β.
    pub fn beta(&self) -> f64 {
        self.beta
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

/// GAIL-SAC or VAIL-SAC inside the off-policy shell: one type, the discriminator's [`Bottleneck`] tells them apart.
pub type AdversarialSac = OffPolicy<AdversarialCore>;

/// SAC on a discriminator's reward.
pub struct AdversarialCore {
    pub(super) name: &'static str,
    pub(super) cfg: AdversarialConfig,
    pub(super) sac: SacCore,
    pub(super) disc: Discriminator,
    pub(super) demos: DemoBuffer,
    /// The [s, a] rows of the replay minibatch and of the demonstration sample, reused from step to step.
    rows: (Vec<f32>, Vec<f32>),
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
                rows: Default::default(),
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
        let k = self.cfg.disc.batch_size.min(replay.len);
        let expert = self.demos.sample(k, rng)?;
        let (o, m) = (
            replay.obs.len() / replay.len,
            replay.action.len() / replay.len,
        );
        // [s, a] rows: the replay minibatch's (its first k are the discriminator's replay rows, the rest feed
        // only the reward) and the demonstration sample's.
        let (x, e) = &mut self.rows;
        for (x, b) in [(&mut *x, replay), (&mut *e, &expert)] {
            x.resize(b.len * (o + m), 0.0);
            concat_rows(x, &b.obs, o, &b.action, m);
        }
        let d = self.disc.step(e, &x[..k * (o + m)], rng)?;
        let reward = self.disc.reward(x)?;
        let batch = Batch {
            reward,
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
    use rand::{Rng, SeedableRng};

    use super::*;

    fn toy_pairs(n: usize, expert: bool, rng: &mut ChaCha8Rng) -> Vec<f32> {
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
        v
    }

    fn held_out_accuracy(d: &mut Discriminator, rng: &mut ChaCha8Rng) -> f64 {
        let e = d.reward(&toy_pairs(500, true, rng)).unwrap();
        let p = d.reward(&toy_pairs(500, false, rng)).unwrap();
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
            let before = held_out_accuracy(&mut d, &mut rng);
            // GAIL's gradient penalty (λ = 10) holds its slope near 1, so it separates more slowly than
            // VAIL's: 2000 steps of 64 + 64 rows (measured: 0.89 held-out after 2000, 0.99 for VAIL).
            for _ in 0..2000 {
                let e = toy_pairs(64, true, &mut rng);
                let p = toy_pairs(64, false, &mut rng);
                d.step(&e, &p, &mut rng).unwrap();
            }
            let after = held_out_accuracy(&mut d, &mut rng);
            assert!(
                after >= 0.85,
                "{kind:?}: held-out accuracy {before} → {after}"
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
