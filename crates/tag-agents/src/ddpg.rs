//! Deep deterministic policy gradient (Lillicrap et al. 2016), the second value-based learner TAG wraps
//! (Section IV-E, Algorithm 2).

use candle_core::Tensor;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::agent::Losses;
use crate::buffer::Batch;
use crate::error::{AgentError, Result, check_network, check_spaces};
use crate::nn::{Adam, Mlp};
use crate::offpolicy::{Acting, OffPolicy, OffPolicyCore, Schedule};
use crate::state::Parts;

mod host;
#[cfg(test)]
mod reference;

/// DDPG hyperparameters. The paper fixes Adam lr 1e-3 and γ = 0.99; the rest are ours (`docs/agents.md`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DdpgConfig {
    /// Hidden widths of the actor and of the critic.
    pub hidden: Vec<usize>,
    /// Adam learning rate for actor and critic (paper: 1e-3).
    pub lr: f64,
    /// Discount γ (paper: 0.99).
    pub gamma: f64,
    /// Polyak coefficient τ of the target actor and critic.
    pub tau: f64,
    /// Minibatch size.
    pub batch_size: usize,
    /// Replay capacity.
    pub buffer_capacity: usize,
    /// Transitions observed before learning starts; `select_action` is uniform over the box until then.
    pub warmup_steps: usize,
    /// Gradient steps per observed transition once learning has started.
    pub updates_per_step: usize,
    /// Standard deviation of the Gaussian exploration noise, in units of half the action range.
    pub exploration_std: f64,
    /// Global gradient-norm clip; `None`: no clipping.
    pub max_grad_norm: Option<f64>,
    /// Seed of the initialisation, the noise and the minibatch sampling.
    pub seed: u64,
    /// Learning (and the update cadence) starts after this many transitions; `None`: after `warmup_steps`.
    /// Spinning Up starts updating at 1000 while acting uniformly for 10 000.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub update_after: Option<usize>,
    /// Update every this many transitions, `update_every × updates_per_step` gradient steps at once
    /// (Spinning Up: 50); `None`: every transition.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub update_every: Option<usize>,
}

impl Default for DdpgConfig {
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
            exploration_std: 0.1,
            max_grad_norm: None,
            seed: 0,
            update_after: None,
            update_every: None,
        }
    }
}

/// DDPG inside the off-policy shell: a deterministic tanh actor with Gaussian exploration noise and a critic,
/// both with Polyak-averaged targets.
pub type Ddpg = OffPolicy<DdpgCore>;

/// TD3's three changes to DDPG (Fujimoto et al. 2018): a second critic (the target takes the smaller of the two
/// target critics), target policy smoothing, and the actor and the targets updated every `policy_delay`-th step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Td3Changes {
    /// The actor and every target are updated on every `policy_delay`-th gradient step.
    pub(crate) policy_delay: usize,
    /// σ̃ of the target action's noise, in units of half the action range.
    pub(crate) target_noise: f32,
    /// The noise is clipped to [−c, c].
    pub(crate) noise_clip: f32,
}

/// DDPG's networks and its gradient step; with [`Td3Changes`], TD3's (as in Stable-Baselines3, where DDPG is TD3
/// with one critic, no target smoothing and no delay).
pub struct DdpgCore {
    name: &'static str,
    cfg: DdpgConfig,
    td3: Option<Td3Changes>,
    actor: Mlp,
    /// Q (DDPG) or Q₁, Q₂ (TD3).
    critics: Vec<Mlp>,
    actor_target: Mlp,
    critic_targets: Vec<Mlp>,
    opt_actor: Adam,
    /// One Adam over every critic's parameters, as Stable-Baselines3's TD3.
    opt_critic: Adam,
    /// The actor's loss at its last update (TD3 skips it between delayed steps).
    pub(crate) last_actor: f64,
    /// The host step's reused buffers (no state: rebuilt from the parameters at every step).
    scratch: host::Scratch,
}

impl DdpgConfig {
    fn validate(&self) -> Result<()> {
        let bad = |name, value: f64, hint| AgentError::InvalidConfig {
            name,
            value: value.to_string(),
            hint,
        };
        check_network(self.lr, self.gamma, &self.hidden, self.max_grad_norm)?;
        if !(self.tau > 0.0 && self.tau <= 1.0) {
            return Err(bad("tau", self.tau, "tau must lie in (0, 1]"));
        }
        if !(self.exploration_std.is_finite() && self.exploration_std >= 0.0) {
            return Err(bad(
                "exploration_std",
                self.exploration_std,
                "the noise std must be finite and >= 0",
            ));
        }
        if self.batch_size == 0 || self.buffer_capacity < self.batch_size {
            return Err(bad(
                "batch_size",
                self.batch_size as f64,
                "batch_size must be >= 1 and <= buffer_capacity",
            ));
        }
        crate::offpolicy::check_update_every(self.updates_per_step, self.update_every)?;
        Ok(())
    }
}

impl Ddpg {
    /// A fresh DDPG learner for `obs_dim`-D observations and the action box [`low`, `high`].
    pub fn new(obs_dim: usize, low: &[f64], high: &[f64], cfg: DdpgConfig) -> Result<Self> {
        cfg.validate()?;
        let act_dim = check_spaces("DDPG", obs_dim, low, high)?;
        let (seed, capacity) = (cfg.seed, cfg.buffer_capacity);
        OffPolicy::build(obs_dim, low, high, seed, capacity, |rng, dev| {
            DdpgCore::new("DDPG", obs_dim, act_dim, cfg, None, rng, dev)
        })
    }
}

impl DdpgCore {
    /// The actor, then each critic, initialised from `rng` in that order; targets are copies.
    pub(crate) fn new(
        name: &'static str,
        obs_dim: usize,
        act_dim: usize,
        cfg: DdpgConfig,
        td3: Option<Td3Changes>,
        rng: &mut ChaCha8Rng,
        dev: &candle_core::Device,
    ) -> Result<Self> {
        let actor = Mlp::layered(obs_dim, &cfg.hidden, act_dim, rng, dev)?;
        let critics = (0..if td3.is_some() { 2 } else { 1 })
            .map(|_| Mlp::layered(obs_dim + act_dim, &cfg.hidden, 1, rng, dev))
            .collect::<Result<Vec<_>>>()?;
        let critic_vars = critics.iter().flat_map(Mlp::vars).collect();
        Ok(DdpgCore {
            name,
            opt_actor: Adam::new(actor.vars(), cfg.lr)?,
            opt_critic: Adam::new(critic_vars, cfg.lr)?,
            actor_target: actor.deep_clone()?,
            critic_targets: critics.iter().map(Mlp::deep_clone).collect::<Result<_>>()?,
            cfg,
            td3,
            actor,
            critics,
            last_actor: 0.0,
            scratch: host::Scratch::default(),
        })
    }

    /// μ(s) with the parameters detached (acting).
    fn mu_frozen(net: &Mlp, obs: &Tensor) -> Result<Tensor> {
        Ok(net.forward_frozen(obs)?.tanh()?)
    }
}

impl Acting for DdpgCore {
    /// μ(s) plus N(0, σ²) noise per component, clipped to [−1, 1].
    fn explore(&self, obs: &Tensor, rng: &mut ChaCha8Rng) -> Result<Vec<f64>> {
        let mu = Self::mu_frozen(&self.actor, obs)?
            .flatten_all()?
            .to_vec1::<f32>()?;
        Ok(mu
            .iter()
            .map(|&m| {
                let e: f64 = rng.sample(StandardNormal);
                (m as f64 + self.cfg.exploration_std * e).clamp(-1.0, 1.0)
            })
            .collect())
    }

    fn deterministic(&self, obs: &Tensor) -> Result<Vec<f64>> {
        crate::sac::to_f64(&Self::mu_frozen(&self.actor, obs)?)
    }
}

impl OffPolicyCore for DdpgCore {
    type Config = DdpgConfig;

    fn name(&self) -> &'static str {
        self.name
    }

    fn config(&self) -> &DdpgConfig {
        &self.cfg
    }

    fn schedule(&self) -> Schedule {
        Schedule {
            warmup_steps: self.cfg.warmup_steps,
            batch_size: self.cfg.batch_size,
            replay_batch: self.cfg.batch_size,
            updates_per_step: self.cfg.updates_per_step,
            update_after: self.cfg.update_after.unwrap_or(self.cfg.warmup_steps),
            update_every: self.cfg.update_every.unwrap_or(1),
        }
    }

    fn acting(&self) -> &dyn Acting {
        self
    }

    /// One gradient step on the host (`ddpg/host.rs`): critic on y = r + γ (1 − terminated) Q̄(s′, μ̄(s′))
    /// with L_Q = mean (Q(s, a) − y)², actor on L_μ = −mean Q(s, μ(s)) (eq. 23), then Polyak on both targets.
    fn gradient_step(&mut self, b: &Batch, rng: &mut ChaCha8Rng) -> Result<Losses> {
        self.step_host(b, rng)
    }

    fn parts(&mut self) -> Parts<'_> {
        // Q₁'s names are DDPG's critic's; TD3's Q₂ is `critic2`.
        let mut p = Parts::new().net("actor", &self.actor);
        for (q, name) in self.critics.iter().zip(["critic", "critic2"]) {
            p = p.net(name, q);
        }
        p = p.net("actor_target", &self.actor_target);
        for (t, name) in (self.critic_targets.iter()).zip(["critic_target", "critic2_target"]) {
            p = p.net(name, t);
        }
        p.adam("adam_actor", &mut self.opt_actor)
            .adam("adam_critic", &mut self.opt_critic)
    }
}

impl crate::CheckedConfig for DdpgConfig {
    fn validate(&self) -> Result<()> {
        DdpgConfig::validate(self)
    }
}
