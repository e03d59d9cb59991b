//! SAC from demonstrations (DQfD, Hester et al. 2018; Nair et al. 2018): a permanent demonstration buffer,
//! minibatches with a fixed share of demonstration transitions, and a behaviour-cloning term on the actor gated
//! by the Q-filter.

impl crate::CheckedConfig for SacFdConfig {
    fn validate(&self) -> Result<()> {
        SacFdConfig::validate(self)
    }
}

#[cfg(test)]
use candle_core::Tensor;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tag_envs::Demonstrations;

use super::{DemoBuffer, append, bad};
use crate::agent::Losses;
use crate::buffer::Batch;
use crate::error::{Result, check_spaces};
use crate::offpolicy::{Acting, OffPolicy, OffPolicyCore, Schedule};
use crate::sac::{SacConfig, SacCore};
use crate::state::Parts;

/// SACfD's hyperparameters: SAC's, and the demonstration share and behaviour-cloning weight.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SacFdConfig {
    /// SAC underneath.
    #[serde(flatten)]
    pub sac: SacConfig,
    /// Share of each minibatch drawn from the demonstrations (Nair et al.: 128 of 1024 = 0.125).
    pub demo_share: f64,
    /// λ_BC, the weight of the behaviour-cloning term mean_i 1{Q-filter} ‖π(s_i) − a_i‖² over the
    /// demonstration rows of the minibatch, added to SAC's actor loss.
    pub bc_weight: f64,
    /// Nair et al.'s Q-filter: clone a demonstration action only where Q(s, a_demo) > Q(s, π(s)).
    pub q_filter: bool,
}

impl Default for SacFdConfig {
    fn default() -> Self {
        Self {
            sac: SacConfig::default(),
            demo_share: 0.125,
            bc_weight: 1.0,
            q_filter: true,
        }
    }
}

impl SacFdConfig {
    fn validate(&self) -> Result<()> {
        self.sac.validate()?;
        if !(self.demo_share > 0.0 && self.demo_share < 1.0) {
            return Err(bad(
                "demo_share",
                self.demo_share,
                "the demonstration share of a minibatch must lie in (0, 1)",
            ));
        }
        let n_demo = self.demo_rows();
        if n_demo == 0 || n_demo >= self.sac.batch_size {
            return Err(bad(
                "demo_share",
                self.demo_share,
                "demo_share × batch_size must round to at least 1 and leave at least 1 replay row",
            ));
        }
        if !(self.bc_weight.is_finite() && self.bc_weight >= 0.0) {
            return Err(bad(
                "bc_weight",
                self.bc_weight,
                "the behaviour-cloning weight must be finite and >= 0",
            ));
        }
        Ok(())
    }

    /// Demonstration rows per minibatch: round(demo_share × batch_size).
    pub fn demo_rows(&self) -> usize {
        (self.demo_share * self.sac.batch_size as f64).round() as usize
    }
}

/// SACfD inside the off-policy shell.
pub type SacFd = OffPolicy<SacFdCore>;

/// SACfD's SAC, demonstrations and minibatch mix.
pub struct SacFdCore {
    pub(super) cfg: SacFdConfig,
    pub(super) sac: SacCore,
    pub(super) demos: DemoBuffer,
}

impl SacFd {
    /// SACfD for `obs_dim`-D observations, the action box [`low`, `high`] and the demonstrations `demos`.
    pub fn new(
        obs_dim: usize,
        low: &[f64],
        high: &[f64],
        cfg: SacFdConfig,
        demos: &Demonstrations,
    ) -> Result<Self> {
        cfg.validate()?;
        let act_dim = check_spaces("SACfD", obs_dim, low, high)?;
        let demos = DemoBuffer::new(demos, obs_dim, low, high)?;
        let (seed, capacity) = (cfg.sac.seed, cfg.sac.buffer_capacity);
        OffPolicy::build(obs_dim, low, high, seed, capacity, |rng, dev| {
            Ok(SacFdCore {
                sac: SacCore::new(obs_dim, act_dim, cfg.sac.clone(), rng, dev)?,
                cfg,
                demos,
            })
        })
    }
}

impl SacFdCore {
    /// The minibatch of a gradient step: the replay rows, then `demo_rows` demonstration rows.
    pub fn mix(&self, replay: &Batch, rng: &mut ChaCha8Rng) -> Result<Batch> {
        let mut b = replay.clone();
        append(&mut b, &self.demos.sample(self.cfg.demo_rows(), rng)?);
        Ok(b)
    }

    /// The behaviour-cloning term on the demonstration rows `obs`, `act` (the last rows of a minibatch):
    /// λ_BC · mean_i m_i ‖π(s_i) − a_i‖², m_i = 1{Q(s_i, a_i) > Q(s_i, π(s_i))} under the Q-filter, else 1;
    /// π(s) = tanh(μ(s)), the actor's deterministic action. On candle's autograd: the reference of the host
    /// form `SacCore::bc_term` (tests only).
    #[cfg(test)]
    pub(crate) fn bc_term(&self, obs: &Tensor, act: &Tensor) -> Result<Tensor> {
        let pi = self.sac.mean_action(obs)?;
        let sq = (&pi - act)?.sqr()?.sum_keepdim(candle_core::D::Minus1)?;
        let masked = if self.cfg.q_filter {
            let q_demo = self.sac.q_min_frozen(obs, act)?;
            let q_pi = self.sac.q_min_frozen(obs, &pi.detach())?;
            let mask = q_demo
                .gt(&q_pi)?
                .to_dtype(candle_core::DType::F32)?
                .detach();
            (sq * mask)?
        } else {
            sq
        };
        Ok((masked.mean_all()? * self.cfg.bc_weight)?)
    }
}

impl OffPolicyCore for SacFdCore {
    type Config = SacFdConfig;

    fn name(&self) -> &'static str {
        "SACfD"
    }

    fn config(&self) -> &SacFdConfig {
        &self.cfg
    }

    fn schedule(&self) -> Schedule {
        Schedule {
            replay_batch: self.cfg.sac.batch_size - self.cfg.demo_rows(),
            ..self.sac.schedule()
        }
    }

    fn acting(&self) -> &dyn Acting {
        &self.sac
    }

    /// SAC's host step on the mixed minibatch with the behaviour-cloning term added to the actor's loss
    /// (`SacCore::bc_term`, the host form of the candle reference `SacFdCore::bc_term` in the tests). The term
    /// reads the critics at the start of the step (before SAC's critic update) for its Q-filter; its gradient
    /// reaches the actor through SAC's actor step.
    fn gradient_step(&mut self, replay: &Batch, rng: &mut ChaCha8Rng) -> Result<Losses> {
        let batch = self.mix(replay, rng)?;
        let from = batch.len - self.cfg.demo_rows();
        let bc = self
            .sac
            .bc_term(&batch, from, self.cfg.bc_weight, self.cfg.q_filter)?;
        self.sac.step_host_with("SACfD", &batch, rng, Some(bc))
    }

    fn parts(&mut self) -> Parts<'_> {
        self.sac.parts()
    }

    fn extra_state(&self) -> serde_json::Value {
        serde_json::json!({ "demo_fingerprint": self.demos.fingerprint.to_string() })
    }

    fn load_extra_state(&mut self, v: &serde_json::Value) -> Result<()> {
        self.demos.check_fingerprint(v)
    }
}

// ---------------------------------------------------------------------------------------------------------
// The adversarial baselines: GAIL-SAC and VAIL-SAC.
