//! Twin delayed DDPG (TD3, Fujimoto et al. 2018): DDPG with clipped double-Q, target policy smoothing and delayed
//! actor updates. Not in the paper; TAG wraps it as it wraps DDPG (a value-based learner, eq. 24). Its networks
//! and its step are DDPG's core with [`Td3Changes`] (`ddpg.rs`, `ddpg/host.rs`), as Stable-Baselines3 builds its
//! DDPG from its TD3.

use candle_core::Tensor;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::agent::Losses;
use crate::buffer::Batch;
use crate::ddpg::{DdpgConfig, DdpgCore, Td3Changes};
use crate::error::{AgentError, Result, check_spaces};
use crate::offpolicy::{Acting, OffPolicy, OffPolicyCore, Schedule};
use crate::state::Parts;

/// TD3's hyperparameters: DDPG's (the actor's exploration noise included), and its three changes. Defaults are
/// Fujimoto et al.'s and Stable-Baselines3's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Td3Config {
    /// DDPG underneath: networks, optimiser, replay, warm-up, exploration.
    #[serde(flatten)]
    pub ddpg: DdpgConfig,
    /// The actor and the targets are updated on every `policy_delay`-th gradient step (d = 2).
    pub policy_delay: usize,
    /// σ̃ of the target action's noise, in units of half the action range (0.2).
    pub target_policy_noise: f64,
    /// The target noise is clipped to [−c, c] (c = 0.5).
    pub target_noise_clip: f64,
}

impl Default for Td3Config {
    fn default() -> Self {
        Self {
            ddpg: DdpgConfig::default(),
            policy_delay: 2,
            target_policy_noise: 0.2,
            target_noise_clip: 0.5,
        }
    }
}

impl crate::CheckedConfig for Td3Config {
    fn validate(&self) -> Result<()> {
        crate::CheckedConfig::validate(&self.ddpg)?;
        if self.policy_delay == 0 {
            return Err(AgentError::InvalidConfig {
                name: "policy_delay",
                value: "0".into(),
                hint: "update the actor every d >= 1 steps",
            });
        }
        crate::error::check_non_negative(&[
            ("target_policy_noise", self.target_policy_noise),
            ("target_noise_clip", self.target_noise_clip),
        ])
    }
}

/// TD3 inside the off-policy shell.
pub type Td3 = OffPolicy<Td3Core>;

/// TD3: DDPG's core with TD3's changes, under TD3's config.
pub struct Td3Core {
    cfg: Td3Config,
    pub(crate) ddpg: DdpgCore,
}

impl Td3 {
    /// A fresh TD3 learner for `obs_dim`-D observations and the action box [`low`, `high`].
    pub fn new(obs_dim: usize, low: &[f64], high: &[f64], cfg: Td3Config) -> Result<Self> {
        crate::CheckedConfig::validate(&cfg)?;
        let act_dim = check_spaces("TD3", obs_dim, low, high)?;
        let changes = Td3Changes {
            policy_delay: cfg.policy_delay,
            target_noise: cfg.target_policy_noise as f32,
            noise_clip: cfg.target_noise_clip as f32,
        };
        let (seed, capacity) = (cfg.ddpg.seed, cfg.ddpg.buffer_capacity);
        OffPolicy::build(obs_dim, low, high, seed, capacity, |rng, dev| {
            let ddpg = DdpgCore::new(
                "TD3",
                obs_dim,
                act_dim,
                cfg.ddpg.clone(),
                Some(changes),
                rng,
                dev,
            )?;
            Ok(Td3Core { cfg, ddpg })
        })
    }
}

impl Acting for Td3Core {
    /// DDPG's: μ(s) plus N(0, σ²) noise per component, clipped to [−1, 1].
    fn explore(&self, obs: &Tensor, rng: &mut ChaCha8Rng) -> Result<Vec<f64>> {
        self.ddpg.explore(obs, rng)
    }

    fn deterministic(&self, obs: &Tensor) -> Result<Vec<f64>> {
        self.ddpg.deterministic(obs)
    }
}

impl OffPolicyCore for Td3Core {
    type Config = Td3Config;

    fn name(&self) -> &'static str {
        "TD3"
    }

    fn config(&self) -> &Td3Config {
        &self.cfg
    }

    fn schedule(&self) -> Schedule {
        self.ddpg.schedule()
    }

    fn acting(&self) -> &dyn Acting {
        self
    }

    /// The critics on y = r + γ (1 − terminated) min_j Q̄_j(s′, clip(μ̄(s′) + clip(σ̃ε, −c, c), −1, 1)); every
    /// `policy_delay`-th step the actor on −mean Q₁(s, μ(s)) and Polyak on every target (`ddpg/host.rs`).
    fn gradient_step(&mut self, b: &Batch, rng: &mut ChaCha8Rng) -> Result<Losses> {
        self.ddpg.step_host(b, rng)
    }

    fn parts(&mut self) -> Parts<'_> {
        self.ddpg.parts()
    }

    /// The actor's last loss, reported on the steps between its updates.
    fn extra_state(&self) -> serde_json::Value {
        serde_json::json!({ "last_actor_bits": self.ddpg.last_actor.to_bits() })
    }

    fn load_extra_state(&mut self, v: &serde_json::Value) -> Result<()> {
        let bits = v
            .get("last_actor_bits")
            .and_then(serde_json::Value::as_u64)
            .ok_or_else(|| {
                AgentError::Checkpoint("the checkpoint lacks TD3's last actor loss".into())
            })?;
        self.ddpg.last_actor = f64::from_bits(bits);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::CheckedConfig;

    /// A bad TD3 field is refused naming it, before a learner is built; DDPG's fields are checked too.
    #[test]
    fn bad_td3_fields_are_refused_by_name() {
        let named = |cfg: Td3Config| match Td3::new(3, &[-1.0], &[1.0], cfg) {
            Err(AgentError::InvalidConfig { name, .. }) => name,
            other => panic!("{:?}", other.map(|_| ())),
        };
        assert!(Td3Config::default().validate().is_ok());
        let bad = |f: fn(&mut Td3Config)| {
            let mut c = Td3Config::default();
            f(&mut c);
            named(c)
        };
        assert_eq!(bad(|c| c.policy_delay = 0), "policy_delay");
        assert_eq!(bad(|c| c.target_policy_noise = -0.1), "target_policy_noise");
        assert_eq!(bad(|c| c.target_noise_clip = f64::NAN), "target_noise_clip");
        assert_eq!(bad(|c| c.ddpg.tau = 0.0), "tau");
    }
}
