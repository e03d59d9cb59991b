//! Proximal policy optimisation with the clipped surrogate (Schulman et al. 2017), the second policy-based
//! learner of Algorithm 1 (TAG-PPO).

use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::agent::Losses;
use crate::error::Result;
use crate::offpolicy::finite_value;
use crate::onpolicy::{OnPolicy, PolicyGradient, PolicyLoss};
use crate::policy_gradient::{Common, GaussianActorCritic, bad};
use crate::rollout::Rollout;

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
    /// Early stop of the policy passes (Spinning Up's PPO: 0.01): no further policy step once a minibatch's
    /// approximate KL, mean(log π_old − log π), exceeds 1.5 × `target_kl`. `None`: every pass runs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_kl: Option<f64>,
    /// V apart from the policy (Spinning Up: 80 full-batch steps after the policy passes, however early those
    /// stopped). `None`: one V step per policy minibatch, in the same passes (ours).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value_steps: Option<usize>,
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
            target_kl: None,
            value_steps: None,
        }
    }
}

/// PPO's part inside the on-policy shell: the policy-gradient core of VPG (the same policy and V), updated by `update_epochs`
/// passes of shuffled minibatches over each full rollout. Policy loss −mean min(ρ Â, clip(ρ, 1 − ε, 1 + ε) Â)
/// − c_H H(π_θ), with ρ = π_θ(a|s) / π_old(a|s) and π_old the policy at the start of the update (so a teacher
/// action has ρ = 1 in the first minibatch, and no importance weight relative to the guided policy: eq. 22);
/// value loss mean (V(s) − R)², one Adam step each per minibatch, each with its gradient norm clipped to
/// `max_grad_norm` when set (`Adam::step_clipped`).
pub type PpoCore = PolicyGradient<PpoConfig>;

/// PPO (the second policy-based learner of Algorithm 1): [`PpoCore`] inside the on-policy shell.
pub type Ppo = OnPolicy<PpoCore>;

impl PolicyLoss for PpoConfig {
    const NAME: &'static str = "PPO";

    fn common(&self) -> Common<'_> {
        crate::policy_gradient::common_fields!(self)
    }

    fn validate(&self) -> Result<()> {
        self.common().validate()?;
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
        if let Some(k) = self.target_kl
            && !(k.is_finite() && k > 0.0)
        {
            return Err(crate::AgentError::InvalidConfig {
                name: "target_kl",
                value: k.to_string(),
                hint: "the target KL must be finite and > 0 (or left out: no early stop)",
            });
        }
        if self.value_steps == Some(0) {
            return Err(bad(
                "value_steps",
                0,
                "value_steps must be >= 1 (or left out: V steps with the policy)",
            ));
        }
        Ok(())
    }

    /// All passes over the rollout. Losses are means over the minibatches; `clip_frac` is the share of
    /// samples whose ratio was outside [1 − ε, 1 + ε].
    fn learn(
        &self,
        ac: &mut GaussianActorCritic,
        rollout: &Rollout,
        rng: &mut ChaCha8Rng,
    ) -> Result<Losses> {
        let n = rollout.len();
        let (o, m) = (rollout.obs().len() / n, rollout.actions().len() / n);
        let (adv, ret) = ac.advantages(
            rollout,
            self.gamma,
            self.gae_lambda,
            self.normalize_advantages,
        )?;
        let old_logp = ac
            .log_prob_host(rollout.obs(), rollout.actions(), n)?
            .to_vec();
        let eps = self.clip_ratio as f32;
        let (lo, hi) = (
            (1.0 - self.clip_ratio) as f32,
            (1.0 + self.clip_ratio) as f32,
        );
        let mut idx: Vec<u32> = (0..n as u32).collect();
        let (mut obs, mut act, mut a, mut r, mut old) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut dlogp = Vec::new();
        let (mut sp, mut sv, mut sc, mut count) = (0.0, 0.0, 0.0, 0usize);
        let kl_stop = self.target_kl.map(|k| 1.5 * k as f32);
        let mut stopped = false;
        'passes: for _ in 0..self.update_epochs {
            idx.shuffle(rng);
            for chunk in idx.chunks(self.minibatch_size) {
                let k = chunk.len();
                let inv_k = 1.0 / k as f32;
                gather(&mut obs, rollout.obs(), o, chunk);
                gather(&mut act, rollout.actions(), m, chunk);
                gather(&mut a, &adv, 1, chunk);
                gather(&mut r, &ret, 1, chunk);
                gather(&mut old, &old_logp, 1, chunk);
                let logp = ac.log_prob_host(&obs, &act, k)?;
                // Spinning Up's early stop: the policy has moved far enough from the rollout's.
                if let Some(limit) = kl_stop {
                    let kl = old.iter().zip(logp.iter()).map(|(o, l)| o - l).sum::<f32>() * inv_k;
                    if kl > limit {
                        stopped = true;
                        break 'passes;
                    }
                }
                // L_clip = −mean min(ρ A, clip(ρ, 1 − ε, 1 + ε) A), ρ = exp(log π − log π_old):
                // ∂L/∂log π_i = −ρ_i ∂min/∂ρ_i / k.
                let (mut surr_sum, mut outside) = (0.0f32, 0usize);
                dlogp.clear();
                for ((&lp, &old), &adv) in logp.iter().zip(&old).zip(&a) {
                    let (surr, rho, d_surr) = clipped_surrogate(lp, old, adv, lo, hi);
                    surr_sum += surr;
                    outside += usize::from((rho - 1.0).abs() > eps);
                    dlogp.push(-d_surr * inv_k);
                }
                let mut policy_loss = f64::from(-surr_sum * inv_k);
                if self.entropy_coef > 0.0 {
                    policy_loss -= self.entropy_coef * ac.entropy_value()?;
                }
                sp += finite_value("PPO", "policy", policy_loss)?;
                sc += outside as f64 / k as f64;
                ac.step_policy_host(&dlogp, self.entropy_coef, self.max_grad_norm)?;
                if self.value_steps.is_none() {
                    sv += ac.step_value_host(&obs, &r, self.max_grad_norm)?;
                }
                count += 1;
            }
        }
        // V apart: full-batch steps on the whole rollout's returns.
        let mut value_count = count;
        if let Some(k) = self.value_steps {
            for _ in 0..k {
                sv += ac.step_value_host(rollout.obs(), &ret, self.max_grad_norm)?;
            }
            value_count = k;
        }
        let c = count.max(1) as f64;
        let mut losses = vec![
            ("policy", sp / c),
            ("value", sv / value_count.max(1) as f64),
            ("clip_frac", sc / c),
            ("log_std", ac.mean_log_std()?),
        ];
        if kl_stop.is_some() {
            losses.push(("policy_steps", count as f64));
            losses.push(("kl_stopped", f64::from(u8::from(stopped))));
        }
        Ok(losses)
    }
}

/// The rows `rows` of `src` (`width` columns), in order, into `dst`: a minibatch.
fn gather<T: Copy>(dst: &mut Vec<T>, src: &[T], width: usize, rows: &[u32]) {
    dst.clear();
    for &i in rows {
        let i = i as usize * width;
        dst.extend_from_slice(&src[i..i + width]);
    }
}

/// One row of PPO's clipped surrogate: ρ = exp(log π − log π_old), min(ρ A, clip(ρ, lo, hi) A), and that
/// minimum's derivative with respect to log π, ρ A (w_ρ + w_clip ∂clip/∂ρ), with the weights of candle's
/// `minimum` backward (1 to the smaller side, ½ each on a tie: inside the clip range both sides are equal,
/// so the gradient is ρ A, as unclipped).
fn clipped_surrogate(logp: f32, old: f32, adv: f32, lo: f32, hi: f32) -> (f32, f32, f32) {
    let rho = (logp - old).exp();
    let (plain, clipped) = (rho * adv, rho.max(lo).min(hi) * adv);
    let (w_plain, w_clip) = crate::host::min_split(plain, clipped);
    let d = adv * (w_plain + w_clip * crate::host::clamp_slope(rho, lo, hi)) * rho;
    (plain.min(clipped), rho, d)
}

impl crate::CheckedConfig for PpoConfig {
    fn validate(&self) -> Result<()> {
        <Self as crate::PolicyLoss>::validate(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Tensor, Var};
    use rand::{Rng, SeedableRng};

    /// The clipped surrogate's value and ∂/∂log π against candle's autograd of the loss as written with
    /// tensors, on ratios inside, below and above the clip range and advantages of both signs.
    #[test]
    fn clipped_surrogate_equals_candle_autograd() {
        let dev = Device::Cpu;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let n = 400;
        let logp: Vec<f32> = (0..n).map(|_| rng.random_range(-3.0f32..0.0)).collect();
        let old: Vec<f32> = logp
            .iter()
            .map(|l| l + rng.random_range(-0.6f32..0.6))
            .collect();
        let adv: Vec<f32> = (0..n).map(|_| rng.random_range(-2.0f32..2.0)).collect();
        let eps = 0.2;
        let lp = Var::from_slice(&logp, n, &dev).unwrap();
        let old_t = Tensor::from_slice(&old, n, &dev).unwrap();
        let adv_t = Tensor::from_slice(&adv, n, &dev).unwrap();
        let ratio = (lp.as_tensor() - &old_t).unwrap().exp().unwrap();
        let clipped = ratio.clamp(1.0 - eps, 1.0 + eps).unwrap();
        let surr = (&ratio * &adv_t)
            .unwrap()
            .minimum(&(clipped * &adv_t).unwrap())
            .unwrap();
        let loss = surr.mean_all().unwrap().neg().unwrap();
        let want = loss
            .backward()
            .unwrap()
            .get(lp.as_tensor())
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();

        let (lo, hi) = ((1.0 - eps) as f32, (1.0 + eps) as f32);
        let (mut sum, mut inside) = (0.0f32, 0);
        let mut got = Vec::new();
        for i in 0..n {
            let (s, rho, d) = clipped_surrogate(logp[i], old[i], adv[i], lo, hi);
            sum += s;
            inside += usize::from(rho > lo && rho < hi);
            got.push(-d / n as f32);
        }
        assert!(
            inside > n / 5 && inside < n * 4 / 5,
            "ratios on both sides of the range: {inside}"
        );
        crate::testing::assert_close(&got, &want, "dL/dlog pi");
        let want_loss = loss.to_scalar::<f32>().unwrap();
        assert!(
            (-sum / n as f32 - want_loss).abs() < 1e-5,
            "{} vs {want_loss}",
            -sum / n as f32
        );
        assert_eq!(crate::host::clamp_slope(lo, lo, hi), 0.5);
        assert_eq!(crate::host::clamp_slope(1.0, lo, hi), 1.0);
        assert_eq!(crate::host::clamp_slope(2.0, lo, hi), 0.0);
    }
}
