//! What the policy-gradient learners (VPG, PPO) share: GAE(λ), the checks of their common hyperparameters
//! and [`GaussianActorCritic`], a diagonal Gaussian policy on [−1, 1]^m with a state-value network. The
//! rollout, the action map and checkpointing are the on-policy shell's (`crate::onpolicy`).

use candle_core::{Device, Tensor, Var};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::error::{AgentError, Result, check_finite, check_len, check_network};
use crate::nn::{Adam, Mlp};
use crate::rollout::Rollout;
use crate::state::Parts;

mod host;
#[cfg(test)]
mod reference;

/// Generalised advantage estimation (Schulman et al. 2016) over one rollout in time order.
///
/// δ_t = r_t + γ (1 − terminated_t) V(s′_t) − V(s_t); A_t = δ_t + γλ (1 − end_t) A_{t+1}, where end_t holds
/// when the episode ended at t (terminated or truncated) or t is the last transition of the rollout (the cut).
/// Only termination stops bootstrapping: at a truncation and at the cut the value of s′_t is used. Returns the
/// advantages A_t and the value targets R_t = A_t + V(s_t).
pub fn gae(
    rewards: &[f64],
    values: &[f64],
    next_values: &[f64],
    terminated: &[bool],
    truncated: &[bool],
    gamma: f64,
    lambda: f64,
) -> Result<(Vec<f64>, Vec<f64>)> {
    let n = rewards.len();
    check_len("GAE values", values, n)?;
    check_len("GAE next values", next_values, n)?;
    for (what, len) in [
        ("GAE terminated flags", terminated.len()),
        ("GAE truncated flags", truncated.len()),
    ] {
        if len != n {
            return Err(AgentError::Dimension {
                what,
                expected: n,
                got: len,
            });
        }
    }
    check_finite("GAE rewards", rewards)?;
    check_finite("GAE values", values)?;
    check_finite("GAE next values", next_values)?;
    let mut adv = vec![0.0; n];
    let mut next_adv = 0.0;
    for t in (0..n).rev() {
        let boot = if terminated[t] { 0.0 } else { next_values[t] };
        let delta = rewards[t] + gamma * boot - values[t];
        let end = terminated[t] || truncated[t] || t + 1 == n;
        let carry = if end { 0.0 } else { next_adv };
        adv[t] = delta + gamma * lambda * carry;
        next_adv = adv[t];
    }
    let ret = adv.iter().zip(values).map(|(a, v)| a + v).collect();
    Ok((adv, ret))
}

/// The settings every policy-gradient learner has, as its [`PolicyLoss::common`](crate::PolicyLoss::common)
/// lends them: checked once here, and the actor-critic built from them.
#[derive(Clone, Copy, Debug)]
pub struct Common<'a> {
    /// Hidden layer widths of the policy mean and of V.
    pub hidden: &'a [usize],
    /// Adam learning rate of both networks.
    pub lr: f64,
    /// Discount γ.
    pub gamma: f64,
    /// GAE λ.
    pub gae_lambda: f64,
    /// Transitions per update (Algorithm 1: one epoch's env steps).
    pub rollout_steps: usize,
    /// Global gradient-norm clip; `None`: no clipping.
    pub max_grad_norm: Option<f64>,
    /// Initial log σ of the state-independent diagonal Gaussian.
    pub log_std_init: f64,
    /// Seed of the initialisation, the action noise and the minibatch shuffles.
    pub seed: u64,
}

/// The [`Common`] of a config that has these fields under these names (VPG's and PPO's): one definition of
/// what a `PolicyLoss::common` lends.
macro_rules! common_fields {
    ($c:expr) => {
        $crate::policy_gradient::Common {
            hidden: &$c.hidden,
            lr: $c.lr,
            gamma: $c.gamma,
            gae_lambda: $c.gae_lambda,
            rollout_steps: $c.rollout_steps,
            max_grad_norm: $c.max_grad_norm,
            log_std_init: $c.log_std_init,
            seed: $c.seed,
        }
    };
}
pub(crate) use common_fields;

pub(crate) fn bad(name: &'static str, value: impl ToString, hint: &'static str) -> AgentError {
    AgentError::InvalidConfig {
        name,
        value: value.to_string(),
        hint,
    }
}

impl Common<'_> {
    /// Checks every shared setting; a learner's own [`PolicyLoss::validate`](crate::PolicyLoss::validate)
    /// calls it first.
    pub fn validate(&self) -> Result<()> {
        check_network(self.lr, self.gamma, self.hidden, self.max_grad_norm)?;
        if !(0.0..=1.0).contains(&self.gae_lambda) {
            return Err(bad(
                "gae_lambda",
                self.gae_lambda,
                "the GAE lambda must lie in [0, 1]",
            ));
        }
        if self.rollout_steps == 0 {
            return Err(bad(
                "rollout_steps",
                self.rollout_steps,
                "rollout_steps must be >= 1 (set it to TrainConfig::steps_per_epoch)",
            ));
        }
        if !(self.log_std_init.is_finite() && (-20.0..=2.0).contains(&self.log_std_init)) {
            return Err(bad(
                "log_std_init",
                self.log_std_init,
                "the initial log sigma must lie in [-20, 2]",
            ));
        }
        Ok(())
    }
}

/// The policy and value networks VPG and PPO share, with their optimisers: a diagonal Gaussian policy on
/// [−1, 1]^m, its mean an MLP s → hidden → m (ReLU, linear output) and its log σ one learned vector that does not
/// depend on the state (as Spinning Up's VPG/PPO), and a state-value network V(s); one Adam each.
pub struct GaussianActorCritic {
    /// The learner's name, for errors.
    learner: &'static str,
    act_dim: usize,
    /// The mean μ(s).
    mean: Mlp,
    /// State-independent log σ, shape `[m]`.
    log_std: Var,
    /// V(s).
    value: Mlp,
    /// Adam on the mean's parameters and log σ.
    opt_policy: Adam,
    /// Adam on V's parameters.
    opt_value: Adam,
    /// The host path's buffers (`host.rs`).
    scratch: host::Scratch,
}

impl GaussianActorCritic {
    /// Initialises from `rng`: the mean MLP, then V (layer by layer); log σ starts at `log_std_init`; Adam at
    /// learning rate `lr` for the policy (mean and log σ) and for V.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        learner: &'static str,
        obs_dim: usize,
        act_dim: usize,
        hidden: &[usize],
        log_std_init: f64,
        lr: f64,
        rng: &mut ChaCha8Rng,
        dev: &Device,
    ) -> Result<Self> {
        let mean = Mlp::layered(obs_dim, hidden, act_dim, rng, dev)?;
        let value = Mlp::layered(obs_dim, hidden, 1, rng, dev)?;
        let log_std = Var::from_vec(vec![log_std_init as f32; act_dim], act_dim, dev)?;
        let mut policy_vars = mean.vars();
        policy_vars.push(log_std.clone());
        Ok(Self {
            learner,
            act_dim,
            opt_policy: Adam::new(policy_vars, lr)?,
            opt_value: Adam::new(value.vars(), lr)?,
            mean,
            log_std,
            value,
            scratch: host::Scratch::default(),
        })
    }

    /// The networks, log σ and optimisers for a checkpoint (`mean.*`, `log_std`, `value.*`, `adam_policy`,
    /// `adam_value`).
    pub fn parts(&mut self) -> Parts<'_> {
        Parts::new()
            .net("mean", &self.mean)
            .var("log_std", &self.log_std)
            .net("value", &self.value)
            .adam("adam_policy", &mut self.opt_policy)
            .adam("adam_value", &mut self.opt_value)
    }

    /// μ(s) of a 1 × obs_dim observation.
    pub fn mean_action(&self, obs: &Tensor) -> Result<Vec<f64>> {
        let mu = self.mean.forward(obs)?.flatten_all()?.to_vec1::<f32>()?;
        Ok(mu.into_iter().map(f64::from).collect())
    }

    /// a ~ N(μ(s), σ²) for a 1 × obs_dim observation, one standard normal per component from `rng`.
    pub fn sample(&self, obs: &Tensor, rng: &mut ChaCha8Rng) -> Result<Vec<f64>> {
        let mu = self.mean_action(obs)?;
        let std: Vec<f64> = self.log_std_values()?.into_iter().map(f64::exp).collect();
        Ok(mu
            .iter()
            .zip(&std)
            .map(|(m, s)| m + s * rng.sample::<f64, _>(StandardNormal))
            .collect())
    }

    /// GAE advantages (normalised to mean 0, std 1 over the rollout when `normalize`) and value targets, in
    /// `f32` as the losses use them; V(s) and V(s′) on the host.
    pub(crate) fn advantages(
        &mut self,
        rollout: &Rollout,
        gamma: f64,
        lambda: f64,
        normalize: bool,
    ) -> Result<(Vec<f32>, Vec<f32>)> {
        let n = rollout.len();
        let values = self.values_host(rollout.obs(), n)?;
        let next_values = self.values_host(rollout.next_obs(), n)?;
        let (mut adv, ret) = gae(
            rollout.rewards(),
            &values,
            &next_values,
            rollout.terminated(),
            rollout.truncated(),
            gamma,
            lambda,
        )
        .map_err(|e| match e {
            AgentError::NonFinite { .. } => AgentError::NonFiniteLoss {
                learner: self.learner,
                loss: "value",
                value: values
                    .iter()
                    .chain(&next_values)
                    .copied()
                    .find(|v| !v.is_finite())
                    .unwrap_or(f64::NAN),
            },
            e => e,
        })?;
        if normalize && n > 1 {
            let (m, s) = crate::sink::mean_std(&adv);
            for a in &mut adv {
                *a = (*a - m) / (s + 1e-8);
            }
        }
        let f32s = |xs: Vec<f64>| -> Vec<f32> { xs.into_iter().map(|x| x as f32).collect() };
        Ok((f32s(adv), f32s(ret)))
    }

    /// The policy's entropy Σ_i (½ + ½ log 2π + log σ_i) (a scalar; the same at every state).
    pub fn entropy(&self) -> Result<Tensor> {
        let c = 0.5 + 0.5 * (2.0 * std::f64::consts::PI).ln();
        Ok(self
            .log_std
            .as_tensor()
            .sum_all()?
            .affine(1.0, c * self.act_dim as f64)?)
    }

    /// The entropy as a number (the loss reports it).
    pub(crate) fn entropy_value(&self) -> Result<f64> {
        Ok(f64::from(self.entropy()?.to_scalar::<f32>()?))
    }

    /// The current log σ, per action component (in [−1, 1] units).
    pub fn log_std_values(&self) -> Result<Vec<f64>> {
        Ok(self
            .log_std
            .as_tensor()
            .to_vec1::<f32>()?
            .into_iter()
            .map(f64::from)
            .collect())
    }

    /// The mean of log σ over the components (reported with the losses).
    pub(crate) fn mean_log_std(&self) -> Result<f64> {
        let l = self.log_std_values()?;
        Ok(l.iter().sum::<f64>() / l.len() as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// log π of a diagonal Gaussian against the closed form.
    #[test]
    fn log_prob_matches_closed_form() {
        let dev = Device::Cpu;
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let ac = GaussianActorCritic::new("PPO", 2, 1, &[4], -0.5, 1e-3, &mut rng, &dev).unwrap();
        let obs = Tensor::from_vec(vec![0.3f32, -0.7], (1, 2), &dev).unwrap();
        let mu = ac.mean_action(&obs).unwrap()[0];
        let a = 0.25f64;
        let act = Tensor::from_vec(vec![a as f32], (1, 1), &dev).unwrap();
        let lp = ac.log_prob(&obs, &act).unwrap().to_vec1::<f32>().unwrap()[0] as f64;
        let s = (-0.5f64).exp();
        let want = -0.5 * ((a - mu) / s).powi(2) - s.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln();
        assert!((lp - want).abs() < 1e-5, "{lp} vs {want}");
        let h = ac.entropy().unwrap().to_scalar::<f32>().unwrap() as f64;
        let want_h = 0.5 + 0.5 * (2.0 * std::f64::consts::PI).ln() + s.ln();
        assert!((h - want_h).abs() < 1e-5);
    }
}
