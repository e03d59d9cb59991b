//! Vanilla policy gradient with a GAE baseline, the policy-based learner of Algorithm 1 (TAG-VPG).

use serde::{Deserialize, Serialize};

use rand_chacha::ChaCha8Rng;

use crate::agent::Losses;
use crate::error::Result;
use crate::offpolicy::finite_value;
use crate::onpolicy::{OnPolicy, PolicyGradient, PolicyLoss};
use crate::policy_gradient::{Common, GaussianActorCritic, bad};
use crate::rollout::Rollout;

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

/// VPG's part inside the on-policy shell: a diagonal Gaussian policy (MLP mean, state-independent log σ) on
/// [−1, 1]^m and a state-value baseline V. Each full rollout gives one policy-gradient step on
/// −mean(log π_θ(a|s) Â) (eq. 22: the data the guided policy collected, teacher actions included, no
/// importance weights), then `critic_steps` MSE steps on V.
pub type VpgCore = PolicyGradient<VpgConfig>;

/// VPG (the policy-based learner of Algorithm 1): [`VpgCore`] inside the on-policy shell.
pub type Vpg = OnPolicy<VpgCore>;

impl PolicyLoss for VpgConfig {
    const NAME: &'static str = "VPG";

    fn common(&self) -> Common<'_> {
        crate::policy_gradient::common_fields!(self)
    }

    fn validate(&self) -> Result<()> {
        self.common().validate()?;
        if self.critic_steps == 0 {
            return Err(bad(
                "critic_steps",
                self.critic_steps,
                "critic_steps must be >= 1",
            ));
        }
        Ok(())
    }

    fn learn(
        &self,
        ac: &mut GaussianActorCritic,
        rollout: &Rollout,
        _rng: &mut ChaCha8Rng,
    ) -> Result<Losses> {
        let n = rollout.len();
        let (adv, ret) = ac.advantages(
            rollout,
            self.gamma,
            self.gae_lambda,
            self.normalize_advantages,
        )?;
        // L_π = −mean(log π(a|s) · A): ∂L/∂log π_i = −A_i / n.
        let logp = ac.log_prob_host(rollout.obs(), rollout.actions(), n)?;
        let inv_n = 1.0 / n as f32;
        let policy_loss = -logp.iter().zip(&adv).map(|(l, a)| l * a).sum::<f32>() * inv_n;
        let policy = finite_value("VPG", "policy", f64::from(policy_loss))?;
        let dlogp: Vec<f32> = adv.iter().map(|a| -a * inv_n).collect();
        ac.step_policy_host(&dlogp, 0.0, self.max_grad_norm)?;
        let mut first = f64::NAN;
        let mut last = f64::NAN;
        for i in 0..self.critic_steps {
            last = ac.step_value_host(rollout.obs(), &ret, self.max_grad_norm)?;
            if i == 0 {
                first = last;
            }
        }
        Ok(vec![
            ("policy", policy),
            ("value", first),
            ("value_last", last),
            ("log_std", ac.mean_log_std()?),
        ])
    }
}

impl crate::CheckedConfig for VpgConfig {
    fn validate(&self) -> Result<()> {
        <Self as crate::PolicyLoss>::validate(self)
    }
}
