//! Vanilla policy gradient with a GAE baseline, the policy-based learner of Algorithm 1 (TAG-VPG).

use serde::{Deserialize, Serialize};

use crate::agent::Losses;
use crate::error::Result;
use crate::nn::Adam;
use crate::offpolicy::finite_loss;
use crate::policy_gradient::{Common, PgCore, adam, bad};

/// VPG hyperparameters. The paper fixes Adam lr 1e-3 and γ = 0.99; the rest are our choices
/// (`docs/agents.md`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VpgConfig {
    /// Hidden widths of the policy mean and of V.
    pub hidden: Vec<usize>,
    /// Adam learning rate of the policy and of V (paper: 1e-3).
    pub lr: f64,
    /// Discount γ (paper: 0.99).
    pub gamma: f64,
    /// GAE λ.
    pub gae_lambda: f64,
    /// Transitions per update; set it to `TrainConfig::steps_per_epoch` (one update per epoch, Algorithm 1).
    pub rollout_steps: usize,
    /// Full-batch MSE steps on V per update.
    pub critic_steps: usize,
    /// Initial value of the state-independent log σ (in [−1, 1] action units).
    pub log_std_init: f64,
    /// Normalise the advantages of a rollout to mean 0, std 1 before the policy step.
    pub normalize_advantages: bool,
    /// Global gradient-norm clip of each network's step; `None`: no clipping.
    pub max_grad_norm: Option<f64>,
    /// Seed of the network initialisation and the action noise.
    pub seed: u64,
}

impl Default for VpgConfig {
    fn default() -> Self {
        Self {
            hidden: vec![64, 64],
            lr: 1e-3,
            gamma: 0.99,
            gae_lambda: 0.97,
            rollout_steps: 1000,
            critic_steps: 80,
            log_std_init: -0.5,
            normalize_advantages: true,
            max_grad_norm: None,
            seed: 0,
        }
    }
}

impl VpgConfig {
    fn validate(&self) -> Result<()> {
        Common {
            hidden: &self.hidden,
            lr: self.lr,
            gamma: self.gamma,
            gae_lambda: self.gae_lambda,
            rollout_steps: self.rollout_steps,
            max_grad_norm: self.max_grad_norm,
            log_std_init: self.log_std_init,
        }
        .validate()?;
        if self.critic_steps == 0 {
            return Err(bad(
                "critic_steps",
                self.critic_steps,
                "critic_steps must be >= 1",
            ));
        }
        Ok(())
    }
}

/// VPG: a diagonal Gaussian policy (MLP mean, state-independent log σ) on [−1, 1]^m mapped to the env box and a
/// state-value baseline V. Each full rollout gives one policy-gradient step on −mean(log π_θ(a|s) Â) (eq. 22:
/// the data the guided policy collected, teacher actions included, no importance weights), then
/// `critic_steps` MSE steps on V; the rollout is then cleared.
pub struct Vpg {
    cfg: VpgConfig,
    core: PgCore,
    opt_policy: Adam,
    opt_value: Adam,
}

impl Vpg {
    /// A fresh VPG learner for `obs_dim`-D observations and the action box [`low`, `high`].
    pub fn new(obs_dim: usize, low: &[f64], high: &[f64], cfg: VpgConfig) -> Result<Self> {
        cfg.validate()?;
        let core = PgCore::new(
            "VPG",
            obs_dim,
            low,
            high,
            &cfg.hidden,
            cfg.log_std_init,
            cfg.seed,
        )?;
        let opt_policy = adam(core.policy_vars(), cfg.lr)?;
        let opt_value = adam(core.value.vars(), cfg.lr)?;
        Ok(Self {
            cfg,
            core,
            opt_policy,
            opt_value,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &VpgConfig {
        &self.cfg
    }

    /// Transitions waiting in the rollout.
    pub fn rollout_len(&self) -> usize {
        self.core.len()
    }

    /// The current log σ of the policy, per action component (in [−1, 1] units).
    pub fn log_std(&self) -> Result<Vec<f64>> {
        self.core.log_std_values()
    }

    /// One update on the rollout held now (however many transitions it holds), then clears it. An empty
    /// rollout takes no step and gives no losses.
    pub fn learn(&mut self) -> Result<Losses> {
        if self.core.len() == 0 {
            return Ok(Vec::new());
        }
        let b = self.core.batch()?;
        let (adv, ret) = self.core.advantages(
            &b,
            self.cfg.gamma,
            self.cfg.gae_lambda,
            self.cfg.normalize_advantages,
        )?;
        let logp = self.core.log_prob(&b.obs, &b.act)?;
        let policy_loss = (logp * &adv)?.mean_all()?.neg()?;
        let policy = finite_loss("VPG", "policy", &policy_loss)?;
        self.opt_policy
            .minimize(&policy_loss, self.cfg.max_grad_norm)?;
        let mut first = f64::NAN;
        let mut last = f64::NAN;
        for i in 0..self.cfg.critic_steps {
            let l = self.core.value_loss(&b.obs, &ret)?;
            last = finite_loss("VPG", "value", &l)?;
            if i == 0 {
                first = last;
            }
            self.opt_value.minimize(&l, self.cfg.max_grad_norm)?;
        }
        self.core.clear();
        let log_std = self.core.log_std_values()?;
        Ok(vec![
            ("policy", policy),
            ("value", first),
            ("value_last", last),
            (
                "log_std",
                log_std.iter().sum::<f64>() / log_std.len() as f64,
            ),
        ])
    }
}

crate::policy_gradient::policy_gradient_agent!(Vpg, "VPG");
