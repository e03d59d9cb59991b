//! Proximal policy optimisation with the clipped surrogate (Schulman et al. 2017), the second policy-based
//! learner of Algorithm 1 (TAG-PPO).

use candle_core::{Device, Tensor};
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::agent::Losses;
use crate::checkpoint::Parts;
use crate::error::Result;
use crate::offpolicy::finite_loss;
use crate::onpolicy::{OnPolicy, OnPolicyCore, Rollout};
use crate::policy_gradient::{Common, GaussianActorCritic, bad};

/// PPO hyperparameters. The paper fixes Adam lr 1e-3 and γ = 0.99; ε = 0.2 and λ = 0.95 are PPO's published defaults; the rest
/// are our choices (`docs/agents.md`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PpoConfig {
    /// Hidden widths of the policy mean and of V.
    pub hidden: Vec<usize>,
    /// Adam learning rate of the policy and of V (paper: 1e-3).
    pub lr: f64,
    /// Discount γ (paper: 0.99).
    pub gamma: f64,
    /// GAE λ (PPO's default: 0.95).
    pub gae_lambda: f64,
    /// Clip range ε of the probability ratio (PPO's default: 0.2).
    pub clip_ratio: f64,
    /// Transitions per update; set it to `TrainConfig::steps_per_epoch` (one update per epoch, Algorithm 1).
    pub rollout_steps: usize,
    /// Passes over the rollout per update.
    pub update_epochs: usize,
    /// Minibatch size of each pass (the last minibatch of a pass may be smaller).
    pub minibatch_size: usize,
    /// Weight of the entropy bonus in the policy loss (0: none).
    pub entropy_coef: f64,
    /// Initial value of the state-independent log σ (in [−1, 1] action units).
    pub log_std_init: f64,
    /// Normalise the advantages of a rollout to mean 0, std 1 (once per rollout, before the passes).
    pub normalize_advantages: bool,
    /// Global gradient-norm clip of each network's step; `None`: no clipping.
    pub max_grad_norm: Option<f64>,
    /// Seed of the network initialisation, the action noise and the minibatch shuffles.
    pub seed: u64,
}

impl Default for PpoConfig {
    fn default() -> Self {
        Self {
            hidden: vec![64, 64],
            lr: 1e-3,
            gamma: 0.99,
            gae_lambda: 0.95,
            clip_ratio: 0.2,
            rollout_steps: 1000,
            update_epochs: 10,
            minibatch_size: 64,
            entropy_coef: 0.0,
            log_std_init: -0.5,
            normalize_advantages: true,
            max_grad_norm: Some(0.5),
            seed: 0,
        }
    }
}

impl PpoConfig {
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
        if !(self.clip_ratio.is_finite() && self.clip_ratio > 0.0 && self.clip_ratio < 1.0) {
            return Err(bad(
                "clip_ratio",
                self.clip_ratio,
                "the clip range epsilon must lie in (0, 1)",
            ));
        }
        if self.update_epochs == 0 {
            return Err(bad(
                "update_epochs",
                self.update_epochs,
                "update_epochs must be >= 1",
            ));
        }
        if self.minibatch_size == 0 {
            return Err(bad(
                "minibatch_size",
                self.minibatch_size,
                "minibatch_size must be >= 1",
            ));
        }
        if !(self.entropy_coef.is_finite() && self.entropy_coef >= 0.0) {
            return Err(bad(
                "entropy_coef",
                self.entropy_coef,
                "the entropy coefficient must be finite and >= 0",
            ));
        }
        Ok(())
    }
}

/// PPO's part inside the on-policy shell: the policy and V of [`crate::VpgCore`], updated by `update_epochs`
/// passes of shuffled minibatches over each full rollout. Policy loss −mean min(ρ Â, clip(ρ, 1 − ε, 1 + ε) Â)
/// − c_H H(π_θ), with ρ = π_θ(a|s) / π_old(a|s) and π_old the policy at the start of the update (so a teacher
/// action has ρ = 1 in the first minibatch, and no importance weight relative to the guided policy: eq. 22);
/// value loss mean (V(s) − R)², one Adam step each per minibatch, each with its gradient norm clipped by
/// `nn::clip_grad_norm` when `max_grad_norm` is set.
pub struct PpoCore {
    cfg: PpoConfig,
    ac: GaussianActorCritic,
}

/// PPO (the second policy-based learner of Algorithm 1): [`PpoCore`] inside the on-policy shell.
pub type Ppo = OnPolicy<PpoCore>;

impl Ppo {
    /// A fresh PPO learner for `obs_dim`-D observations and the action box [`low`, `high`].
    pub fn new(obs_dim: usize, low: &[f64], high: &[f64], cfg: PpoConfig) -> Result<Self> {
        cfg.validate()?;
        OnPolicy::build("PPO", obs_dim, low, high, cfg.seed, |act_dim, rng, dev| {
            let ac = GaussianActorCritic::new(
                "PPO",
                obs_dim,
                act_dim,
                &cfg.hidden,
                cfg.log_std_init,
                cfg.lr,
                rng,
                dev,
            )?;
            Ok(PpoCore { ac, cfg })
        })
    }

    /// The current log σ of the policy, per action component (in [−1, 1] units).
    pub fn log_std(&self) -> Result<Vec<f64>> {
        self.core.ac.log_std_values()
    }
}

impl OnPolicyCore for PpoCore {
    type Config = PpoConfig;

    fn name(&self) -> &'static str {
        "PPO"
    }

    fn config(&self) -> &PpoConfig {
        &self.cfg
    }

    fn rollout_steps(&self) -> usize {
        self.cfg.rollout_steps
    }

    fn sample(&self, obs: &Tensor, rng: &mut ChaCha8Rng) -> Result<Vec<f64>> {
        self.ac.sample(obs, rng)
    }

    fn deterministic(&self, obs: &Tensor) -> Result<Vec<f64>> {
        self.ac.mean_action(obs)
    }

    fn unit_std(&self) -> Result<Option<Vec<f64>>> {
        Ok(Some(
            self.ac
                .log_std_values()?
                .into_iter()
                .map(f64::exp)
                .collect(),
        ))
    }

    /// All passes over the rollout. Losses are means over the minibatches; `clip_frac` is the share of
    /// samples whose ratio was outside [1 − ε, 1 + ε].
    fn learn(&mut self, rollout: &Rollout, rng: &mut ChaCha8Rng) -> Result<Losses> {
        let dev = Device::Cpu;
        let b = rollout.tensors(&dev)?;
        let (adv, ret) = self.ac.advantages(
            rollout,
            &b,
            self.cfg.gamma,
            self.cfg.gae_lambda,
            self.cfg.normalize_advantages,
        )?;
        let old_logp = self.ac.log_prob(&b.obs, &b.act)?.detach();
        let eps = self.cfg.clip_ratio;
        let mut idx: Vec<u32> = (0..b.n as u32).collect();
        let (mut sp, mut sv, mut sc, mut count) = (0.0, 0.0, 0.0, 0usize);
        for _ in 0..self.cfg.update_epochs {
            idx.shuffle(rng);
            for chunk in idx.chunks(self.cfg.minibatch_size) {
                let ix = Tensor::from_slice(chunk, chunk.len(), &dev)?;
                let obs = b.obs.index_select(&ix, 0)?;
                let act = b.act.index_select(&ix, 0)?;
                let a = adv.index_select(&ix, 0)?;
                let r = ret.index_select(&ix, 0)?;
                let old = old_logp.index_select(&ix, 0)?;
                // The clipped surrogate, with the entropy bonus when c_H > 0.
                let ratio = (self.ac.log_prob(&obs, &act)? - old)?.exp()?;
                let clipped = ratio.clamp(1.0 - eps, 1.0 + eps)?;
                let surr = (&ratio * &a)?.minimum(&(clipped * &a)?)?;
                let mut policy_loss = surr.mean_all()?.neg()?;
                if self.cfg.entropy_coef > 0.0 {
                    let bonus = (self.ac.entropy()? * self.cfg.entropy_coef)?;
                    policy_loss = (policy_loss - bonus)?;
                }
                sp += finite_loss("PPO", "policy", &policy_loss)?;
                let out = ratio
                    .affine(1.0, -1.0)?
                    .abs()?
                    .gt(eps)?
                    .to_dtype(candle_core::DType::F32)?
                    .mean_all()?;
                sc += f64::from(out.to_scalar::<f32>()?);
                self.ac.step_policy(&policy_loss, self.cfg.max_grad_norm)?;
                // One value step on the same minibatch.
                let value_loss = self.ac.value_loss(&obs, &r)?;
                sv += finite_loss("PPO", "value", &value_loss)?;
                self.ac.step_value(&value_loss, self.cfg.max_grad_norm)?;
                count += 1;
            }
        }
        let c = count as f64;
        Ok(vec![
            ("policy", sp / c),
            ("value", sv / c),
            ("clip_frac", sc / c),
            ("log_std", self.ac.mean_log_std()?),
        ])
    }

    fn parts(&mut self) -> Parts<'_> {
        self.ac.parts()
    }
}
