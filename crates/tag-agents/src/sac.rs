//! Soft actor-critic (Haarnoja et al. 2018, with twin critics and a learned temperature), the value-based
//! learner that TAG wraps as TAG-SAC (Section IV-E, Algorithm 2).

use candle_core::{D, Device, Tensor, Var};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::agent::Losses;
use crate::buffer::Batch;
use crate::error::{AgentError, Result, check_finite, check_len, check_network, check_spaces};
use crate::nn::{Adam, Mlp};
use crate::offpolicy::{Acting, OffPolicy, OffPolicyCore, Schedule};
use crate::state::Parts;

mod host;

impl crate::CheckedConfig for SacConfig {
    fn validate(&self) -> Result<()> {
        SacConfig::validate(self)
    }
}

#[cfg(test)]
mod reference;

/// SAC hyperparameters. The paper fixes Adam lr 1e-3 and γ = 0.99; the rest are our choices
/// (`docs/agents.md`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SacConfig {
    /// Hidden widths of the actor and of each critic.
    pub hidden: Vec<usize>,
    /// Adam learning rate for actor, critics and temperature (paper: 1e-3).
    pub lr: f64,
    /// Discount γ (paper: 0.99).
    pub gamma: f64,
    /// Polyak coefficient τ of the target critics.
    pub tau: f64,
    /// Minibatch size.
    pub batch_size: usize,
    /// Replay capacity.
    pub buffer_capacity: usize,
    /// Transitions observed before learning starts; `select_action` is uniform over the action box until then.
    pub warmup_steps: usize,
    /// Gradient steps per observed transition once learning has started (update-to-data ratio).
    pub updates_per_step: usize,
    /// Initial temperature α.
    pub init_alpha: f64,
    /// Entropy target H̄; `None` means −dim(A).
    pub target_entropy: Option<f64>,
    /// Clamp of the actor's log σ.
    pub log_std_min: f64,
    /// Clamp of the actor's log σ.
    pub log_std_max: f64,
    /// Global gradient-norm clip for every network; `None`: no clipping.
    pub max_grad_norm: Option<f64>,
    /// Seed of the network initialisation, the action noise and the minibatch sampling.
    pub seed: u64,
    /// A fixed temperature α instead of the learned one (`init_alpha` and `target_entropy` then unused), as
    /// Spinning Up's SAC (α = 0.2). `None`: α is learned toward the entropy target (ours).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fixed_alpha: Option<f64>,
    /// Learning (and the update cadence) starts after this many transitions; `None`: after `warmup_steps`.
    /// Spinning Up starts updating at 1000 while acting uniformly for 10 000.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub update_after: Option<usize>,
    /// Update every this many transitions, `update_every × updates_per_step` gradient steps at once
    /// (Spinning Up: 50); `None`: every transition.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub update_every: Option<usize>,
}

impl Default for SacConfig {
    fn default() -> Self {
        Self {
            hidden: vec![256, 256],
            lr: 1e-3,
            gamma: 0.99,
            tau: 0.005,
            batch_size: 256,
            buffer_capacity: 1_000_000,
            warmup_steps: 1_000,
            updates_per_step: 1,
            init_alpha: 1.0,
            target_entropy: None,
            log_std_min: -20.0,
            log_std_max: 2.0,
            max_grad_norm: None,
            seed: 0,
            fixed_alpha: None,
            update_after: None,
            update_every: None,
        }
    }
}

impl SacConfig {
    pub(crate) fn validate(&self) -> Result<()> {
        let bad = |name, value: f64, hint| AgentError::InvalidConfig {
            name,
            value: value.to_string(),
            hint,
        };
        check_network(self.lr, self.gamma, &self.hidden, self.max_grad_norm)?;
        if !(self.tau > 0.0 && self.tau <= 1.0) {
            return Err(bad("tau", self.tau, "tau must lie in (0, 1]"));
        }
        if !(self.init_alpha.is_finite() && self.init_alpha > 0.0) {
            return Err(bad(
                "init_alpha",
                self.init_alpha,
                "alpha must be finite and > 0",
            ));
        }
        if let Some(a) = self.fixed_alpha
            && !(a.is_finite() && a > 0.0)
        {
            return Err(bad(
                "fixed_alpha",
                a,
                "a fixed alpha must be finite and > 0",
            ));
        }
        crate::offpolicy::check_update_every(self.updates_per_step, self.update_every)?;
        if self.batch_size == 0 || self.buffer_capacity < self.batch_size {
            return Err(bad(
                "batch_size",
                self.batch_size as f64,
                "batch_size must be >= 1 and <= buffer_capacity",
            ));
        }
        if self.log_std_min.partial_cmp(&self.log_std_max) != Some(std::cmp::Ordering::Less) {
            return Err(bad(
                "log_std_min",
                self.log_std_min,
                "need log_std_min < log_std_max",
            ));
        }
        if let Some(h) = self.target_entropy
            && !h.is_finite()
        {
            return Err(bad(
                "target_entropy",
                h,
                "the entropy target must be finite",
            ));
        }
        Ok(())
    }
}

/// SAC: a tanh-squashed diagonal Gaussian actor, twin critics Q_1, Q_2 with Polyak-averaged targets, and a
/// learned temperature α, inside the off-policy shell. Actions are learned in [−1, 1]^m and mapped affinely to
/// the env's box.
pub type Sac = OffPolicy<SacCore>;

/// SAC's networks and its gradient step (the part of [`Sac`] that is not the off-policy shell).
pub struct SacCore {
    cfg: SacConfig,
    dev: Device,
    act_dim: usize,
    actor: Mlp,
    q1: Mlp,
    q2: Mlp,
    q1_target: Mlp,
    q2_target: Mlp,
    log_alpha: Var,
    opt_actor: Adam,
    opt_critic: Adam,
    opt_alpha: Adam,
    target_entropy: f64,
    /// The host step's reused buffers (no state: rebuilt from the parameters at every step).
    scratch: host::Scratch,
}

impl Sac {
    /// A fresh SAC learner for an env with `obs_dim`-D observations and the action box [`low`, `high`].
    pub fn new(obs_dim: usize, low: &[f64], high: &[f64], cfg: SacConfig) -> Result<Self> {
        cfg.validate()?;
        let act_dim = check_spaces("SAC", obs_dim, low, high)?;
        let (seed, capacity) = (cfg.seed, cfg.buffer_capacity);
        OffPolicy::build(obs_dim, low, high, seed, capacity, |rng, dev| {
            SacCore::new(obs_dim, act_dim, cfg, rng, dev)
        })
    }

    /// The current temperature α = exp(log α).
    pub fn alpha(&self) -> Result<f64> {
        self.core.alpha()
    }

    /// min_j Q_j(s, a) for one state and one action in env units (a diagnostic).
    pub fn q_value(&self, obs: &[f64], action: &[f64]) -> Result<f64> {
        let x = self.obs_tensor(obs)?;
        check_len("action", action, self.core.act_dim)?;
        check_finite("action", action)?;
        let a: Vec<f32> = self.to_unit(action).iter().map(|&x| x as f32).collect();
        let a = Tensor::from_vec(a, (1, self.core.act_dim), &self.dev)?;
        let q = self.core.q_min_frozen(&x, &a)?;
        Ok(q.flatten_all()?.to_vec1::<f32>()?[0] as f64)
    }
}

impl SacCore {
    /// SAC's networks, initialised from `rng` (actor, then Q_1, then Q_2).
    pub(crate) fn new(
        obs_dim: usize,
        act_dim: usize,
        cfg: SacConfig,
        rng: &mut ChaCha8Rng,
        dev: &Device,
    ) -> Result<Self> {
        let actor = Mlp::layered(obs_dim, &cfg.hidden, 2 * act_dim, rng, dev)?;
        let q1 = Mlp::layered(obs_dim + act_dim, &cfg.hidden, 1, rng, dev)?;
        let q2 = Mlp::layered(obs_dim + act_dim, &cfg.hidden, 1, rng, dev)?;
        let q1_target = q1.deep_clone()?;
        let q2_target = q2.deep_clone()?;
        let alpha = cfg.fixed_alpha.unwrap_or(cfg.init_alpha);
        let log_alpha = Var::from_vec(vec![alpha.ln() as f32], 1, dev)?;
        let mut critic_vars = q1.vars();
        critic_vars.extend(q2.vars());
        let opt_actor = Adam::new(actor.vars(), cfg.lr)?;
        let opt_critic = Adam::new(critic_vars, cfg.lr)?;
        let opt_alpha = Adam::new(vec![log_alpha.clone()], cfg.lr)?;
        Ok(Self {
            target_entropy: cfg.target_entropy.unwrap_or(-(act_dim as f64)),
            cfg,
            dev: dev.clone(),
            act_dim,
            actor,
            q1,
            q2,
            q1_target,
            q2_target,
            log_alpha,
            opt_actor,
            opt_critic,
            opt_alpha,
            scratch: host::Scratch::default(),
        })
    }

    /// The current temperature α = exp(log α).
    pub fn alpha(&self) -> Result<f64> {
        Ok(self.log_alpha.as_tensor().to_vec1::<f32>()?[0].exp() as f64)
    }

    /// (μ, log σ) of the pre-squash Gaussian, log σ clamped; `frozen`: no gradient to the actor's parameters.
    fn actor_heads(&self, obs: &Tensor, frozen: bool) -> Result<(Tensor, Tensor)> {
        let out = if frozen {
            self.actor.forward_frozen(obs)?
        } else {
            self.actor.forward(obs)?
        };
        let mu = out.narrow(1, 0, self.act_dim)?;
        let log_std = out
            .narrow(1, self.act_dim, self.act_dim)?
            .clamp(self.cfg.log_std_min as f32, self.cfg.log_std_max as f32)?;
        Ok((mu, log_std))
    }

    /// a = tanh(μ + σ ε), ε ~ N(0, I) from `rng`, and log π(a|s) with the tanh correction
    /// log π(a|s) = Σ_i [log N(u_i; μ_i, σ_i) − log(1 − tanh²(u_i))].
    pub(crate) fn sample_squashed(
        &self,
        obs: &Tensor,
        frozen: bool,
        rng: &mut ChaCha8Rng,
    ) -> Result<(Tensor, Tensor)> {
        let (mu, log_std) = self.actor_heads(obs, frozen)?;
        let n = mu.dims()[0] * self.act_dim;
        let eps: Vec<f32> = (0..n)
            .map(|_| rng.sample::<f32, _>(StandardNormal))
            .collect();
        let eps = Tensor::from_vec(eps, mu.shape(), &self.dev)?;
        let u = (&mu + (log_std.exp()? * &eps)?)?;
        let a = u.tanh()?;
        let half_log_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln();
        let log_n = ((eps.sqr()? * -0.5)? - &log_std)?.affine(1.0, -half_log_2pi)?;
        let log_jac = (a.sqr()?.affine(-1.0, 1.0 + 1e-6)?).log()?;
        let logp = (log_n - log_jac)?.sum_keepdim(D::Minus1)?;
        Ok((a, logp))
    }

    /// Q(s, a) with the critic's parameters detached (targets, diagnostics, and the actor's loss, whose
    /// critic-parameter gradients would be discarded): the gradient still flows to `act`.
    fn q_frozen(net: &Mlp, obs: &Tensor, act: &Tensor) -> Result<Tensor> {
        net.forward_frozen(&Tensor::cat(&[obs, act], 1)?)
    }

    /// min_j Q_j(s, a), parameters detached.
    pub(crate) fn q_min_frozen(&self, obs: &Tensor, act: &Tensor) -> Result<Tensor> {
        Ok(Self::q_frozen(&self.q1, obs, act)?.minimum(&Self::q_frozen(&self.q2, obs, act)?)?)
    }

    /// SAC's parts, with a name prefix for learners that hold more than one SAC (none do) left out.
    pub(crate) fn parts(&mut self) -> Parts<'_> {
        Parts::new()
            .net("actor", &self.actor)
            .net("q1", &self.q1)
            .net("q2", &self.q2)
            .net("q1_target", &self.q1_target)
            .net("q2_target", &self.q2_target)
            .var("log_alpha", &self.log_alpha)
            .adam("adam_actor", &mut self.opt_actor)
            .adam("adam_critic", &mut self.opt_critic)
            .adam("adam_alpha", &mut self.opt_alpha)
    }

    /// The schedule of its config.
    pub(crate) fn schedule(&self) -> Schedule {
        Schedule {
            warmup_steps: self.cfg.warmup_steps,
            batch_size: self.cfg.batch_size,
            replay_batch: self.cfg.batch_size,
            updates_per_step: self.cfg.updates_per_step,
            update_after: self.cfg.update_after.unwrap_or(self.cfg.warmup_steps),
            update_every: self.cfg.update_every.unwrap_or(1),
        }
    }

    /// The actor network (output: μ, then log σ before its clamp).
    pub(crate) fn actor(&self) -> &Mlp {
        &self.actor
    }

    /// The actor's layer widths `[obs_dim, hidden…, 2 × act_dim]`.
    pub(crate) fn actor_sizes(&self) -> Vec<usize> {
        self.actor.sizes()
    }
}

/// A tensor's values as f64.
pub(crate) fn to_f64(t: &Tensor) -> Result<Vec<f64>> {
    Ok(t.flatten_all()?
        .to_vec1::<f32>()?
        .into_iter()
        .map(|x| x as f64)
        .collect())
}

impl Acting for SacCore {
    /// A sampled action for one state.
    fn explore(&self, obs: &Tensor, rng: &mut ChaCha8Rng) -> Result<Vec<f64>> {
        let (a, _) = self.sample_squashed(obs, true, rng)?;
        to_f64(&a)
    }

    /// tanh(μ(s)) for one state.
    fn deterministic(&self, obs: &Tensor) -> Result<Vec<f64>> {
        let (mu, _) = self.actor_heads(obs, true)?;
        to_f64(&mu.tanh()?)
    }
}

impl OffPolicyCore for SacCore {
    type Config = SacConfig;

    fn name(&self) -> &'static str {
        "SAC"
    }

    fn config(&self) -> &SacConfig {
        &self.cfg
    }

    fn schedule(&self) -> Schedule {
        SacCore::schedule(self)
    }

    fn acting(&self) -> &dyn Acting {
        self
    }

    fn gradient_step(&mut self, batch: &Batch, rng: &mut ChaCha8Rng) -> Result<Losses> {
        self.step_host("SAC", batch, rng)
    }

    fn parts(&mut self) -> Parts<'_> {
        SacCore::parts(self)
    }
}
