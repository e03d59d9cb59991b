//! What the policy-gradient learners (VPG, PPO) share: a diagonal Gaussian policy on [−1, 1]^m mapped affinely
//! to the env's action box, a state-value network V(s), the rollout of the current epoch, and GAE(λ).
//!
//! The policy's mean is an MLP s → hidden → m (ReLU, linear output); its log σ is one learned vector that does
//! not depend on the state (as Spinning Up's VPG/PPO). A training action is a ~ N(μ(s), σ²) drawn from the
//! learner's RNG; the env gets clip(a, −1, 1) mapped to the box, the rollout keeps the unclipped a, whose
//! log-probability the gradient uses. Teacher actions (eq. 22) are mapped from env units into [−1, 1]^m and
//! their log-probability is evaluated under π_θ, without importance weights.

use candle_core::{D, Device, Tensor, Var};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::agent::Transition;
use crate::error::{AgentError, Result, check_finite, check_len, check_network, check_spaces};
use crate::nn::{Adam, Mlp};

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

/// Adam ([`crate::nn::Adam`]: β = (0.9, 0.999), ε = 1e-8, moments saveable for checkpoints): the one place
/// the policy-gradient learners build optimisers.
pub(crate) fn adam(vars: Vec<Var>, lr: f64) -> Result<Adam> {
    Adam::new(vars, lr)
}

/// Checks shared by the VPG and PPO configurations.
pub(crate) struct Common<'a> {
    pub hidden: &'a [usize],
    pub lr: f64,
    pub gamma: f64,
    pub gae_lambda: f64,
    pub rollout_steps: usize,
    pub max_grad_norm: Option<f64>,
    pub log_std_init: f64,
}

pub(crate) fn bad(name: &'static str, value: impl ToString, hint: &'static str) -> AgentError {
    AgentError::InvalidConfig {
        name,
        value: value.to_string(),
        hint,
    }
}

impl Common<'_> {
    pub(crate) fn validate(&self) -> Result<()> {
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

/// The rollout as tensors plus the host-side quantities GAE needs.
pub(crate) struct RolloutBatch {
    pub n: usize,
    pub obs: Tensor,
    pub act: Tensor,
    pub next_obs: Tensor,
}

/// Policy, value network, action map, rollout and RNG of one policy-gradient learner.
pub(crate) struct PgCore {
    pub learner: &'static str,
    pub dev: Device,
    obs_dim: usize,
    act_dim: usize,
    /// The env's action box (the policy acts in [−1, 1]^m).
    action_box: tag_envs::ActionBox,
    /// The mean μ(s).
    pub mean: Mlp,
    /// State-independent log σ, shape `[m]`.
    pub log_std: Var,
    /// V(s).
    pub value: Mlp,
    // Rollout, time order; observations and [−1, 1] actions flat in f32.
    obs: Vec<f32>,
    act: Vec<f32>,
    rewards: Vec<f64>,
    next_obs: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    /// The last `select_action`: the env action it returned and the unclipped sample in [−1, 1] units.
    last: Option<(Vec<f64>, Vec<f64>)>,
    pub rng: ChaCha8Rng,
}

impl PgCore {
    /// Validates the spaces, then initialises from `ChaCha8Rng(seed)`: the mean MLP, then V (layer by layer).
    pub(crate) fn new(
        learner: &'static str,
        obs_dim: usize,
        low: &[f64],
        high: &[f64],
        hidden: &[usize],
        log_std_init: f64,
        seed: u64,
    ) -> Result<Self> {
        let act_dim = check_spaces(learner, obs_dim, low, high)?;
        let dev = Device::Cpu;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mean = Mlp::layered(obs_dim, hidden, act_dim, &mut rng, &dev)?;
        let value = Mlp::layered(obs_dim, hidden, 1, &mut rng, &dev)?;
        let log_std = Var::from_vec(vec![log_std_init as f32; act_dim], act_dim, &dev)?;
        Ok(Self {
            learner,
            dev,
            obs_dim,
            act_dim,
            action_box: tag_envs::ActionBox::new(low, high)?,
            mean,
            log_std,
            value,
            obs: Vec::new(),
            act: Vec::new(),
            rewards: Vec::new(),
            next_obs: Vec::new(),
            terminated: Vec::new(),
            truncated: Vec::new(),
            last: None,
            rng,
        })
    }

    /// Weights (`mean.*`, `log_std`, `value.*`) and metadata (rollout, last sample, RNG) for a checkpoint.
    pub(crate) fn save(&self, w: &mut Vec<(String, Tensor)>) -> serde_json::Value {
        self.mean.named_tensors("mean", w);
        w.push(("log_std".into(), self.log_std.as_tensor().clone()));
        self.value.named_tensors("value", w);
        serde_json::json!({
            "rng": self.rng,
            "last": self.last,
            "rollout": {
                "obs": self.obs, "act": self.act, "rewards": self.rewards, "next_obs": self.next_obs,
                "terminated": self.terminated, "truncated": self.truncated,
            },
        })
    }

    /// Restores what [`PgCore::save`] wrote.
    pub(crate) fn load(&mut self, s: &crate::checkpoint::AgentState) -> Result<()> {
        self.mean.load_named("mean", &s.weights)?;
        self.log_std
            .set(&s.weights.get_like("log_std", self.log_std.as_tensor())?)?;
        self.value.load_named("value", &s.weights)?;
        #[derive(serde::Deserialize)]
        struct Rollout {
            obs: Vec<f32>,
            act: Vec<f32>,
            rewards: Vec<f64>,
            next_obs: Vec<f32>,
            terminated: Vec<bool>,
            truncated: Vec<bool>,
        }
        let r: Rollout = s.meta_field("rollout")?;
        let n = r.rewards.len();
        if r.obs.len() != n * self.obs_dim
            || r.next_obs.len() != n * self.obs_dim
            || r.act.len() != n * self.act_dim
            || r.terminated.len() != n
            || r.truncated.len() != n
        {
            return Err(AgentError::Checkpoint(format!(
                "{}: the saved rollout's arrays do not fit {n} transitions of obs_dim {} and act_dim {}",
                self.learner, self.obs_dim, self.act_dim
            )));
        }
        (self.obs, self.act, self.rewards) = (r.obs, r.act, r.rewards);
        (self.next_obs, self.terminated, self.truncated) = (r.next_obs, r.terminated, r.truncated);
        self.last = s.meta_field("last")?;
        self.rng = s.meta_field("rng")?;
        Ok(())
    }

    /// The policy's parameters: the mean MLP's, then log σ.
    pub(crate) fn policy_vars(&self) -> Vec<Var> {
        let mut v = self.mean.vars();
        v.push(self.log_std.clone());
        v
    }

    /// Transitions in the rollout.
    pub(crate) fn len(&self) -> usize {
        self.rewards.len()
    }

    /// Empties the rollout.
    pub(crate) fn clear(&mut self) {
        self.obs.clear();
        self.act.clear();
        self.rewards.clear();
        self.next_obs.clear();
        self.terminated.clear();
        self.truncated.clear();
    }

    fn obs_tensor(&self, obs: &[f64]) -> Result<Tensor> {
        check_len("observation", obs, self.obs_dim)?;
        check_finite("observation", obs)?;
        let v: Vec<f32> = obs.iter().map(|&x| x as f32).collect();
        Ok(Tensor::from_vec(v, (1, self.obs_dim), &self.dev)?)
    }

    fn to_env(&self, a: &[f64]) -> Vec<f64> {
        self.action_box.to_env(a)
    }

    fn to_unit(&self, a: &[f64]) -> Vec<f64> {
        self.action_box.to_unit(a)
    }

    fn mean_of(&self, obs: &[f64]) -> Result<Vec<f64>> {
        let x = self.obs_tensor(obs)?;
        let mu = self.mean.forward(&x)?.flatten_all()?.to_vec1::<f32>()?;
        Ok(mu.into_iter().map(f64::from).collect())
    }

    /// a ~ N(μ(s), σ²) in [−1, 1] units (kept, unclipped), returned clipped and in env units.
    pub(crate) fn select_action(&mut self, obs: &[f64]) -> Result<Vec<f64>> {
        let mu = self.mean_of(obs)?;
        let std: Vec<f64> = self
            .log_std
            .as_tensor()
            .to_vec1::<f32>()?
            .into_iter()
            .map(|l| f64::from(l).exp())
            .collect();
        let raw: Vec<f64> = mu
            .iter()
            .zip(&std)
            .map(|(m, s)| m + s * self.rng.sample::<f64, _>(StandardNormal))
            .collect();
        let env = self.to_env(&raw);
        self.last = Some((env.clone(), raw));
        Ok(env)
    }

    /// clip(μ(s), −1, 1) in env units.
    pub(crate) fn act_deterministic(&self, obs: &[f64]) -> Result<Vec<f64>> {
        Ok(self.to_env(&self.mean_of(obs)?))
    }

    /// Appends a transition. The action kept is the unclipped sample of the last `select_action` when the
    /// transition is not guided and that sample's env action is the transition's; otherwise (a teacher action)
    /// the env action mapped into [−1, 1]^m.
    pub(crate) fn observe(&mut self, t: &Transition) -> Result<()> {
        check_len("transition observation", &t.obs, self.obs_dim)?;
        check_len("transition next observation", &t.next_obs, self.obs_dim)?;
        check_len("transition action", &t.action, self.act_dim)?;
        check_finite("transition observation", &t.obs)?;
        check_finite("transition next observation", &t.next_obs)?;
        check_finite("transition action", &t.action)?;
        check_finite("transition reward", &[t.reward])?;
        let last = self.last.take();
        let a = match last {
            Some((env, raw)) if !t.guided && env == t.action => raw,
            _ => self.to_unit(&t.action),
        };
        self.obs.extend(t.obs.iter().map(|&x| x as f32));
        self.act.extend(a.iter().map(|&x| x as f32));
        self.rewards.push(t.reward);
        self.next_obs.extend(t.next_obs.iter().map(|&x| x as f32));
        self.terminated.push(t.terminated);
        self.truncated.push(t.truncated);
        Ok(())
    }

    /// The rollout as tensors.
    pub(crate) fn batch(&self) -> Result<RolloutBatch> {
        let n = self.len();
        Ok(RolloutBatch {
            n,
            obs: Tensor::from_slice(&self.obs, (n, self.obs_dim), &self.dev)?,
            act: Tensor::from_slice(&self.act, (n, self.act_dim), &self.dev)?,
            next_obs: Tensor::from_slice(&self.next_obs, (n, self.obs_dim), &self.dev)?,
        })
    }

    /// V(s) for a batch, shape `[n]`.
    pub(crate) fn v(&self, obs: &Tensor) -> Result<Tensor> {
        Ok(self.value.forward(obs)?.squeeze(1)?)
    }

    /// GAE advantages (normalised to mean 0, std 1 over the rollout when `normalize`) and value targets, as
    /// `[n]` tensors.
    pub(crate) fn advantages(
        &self,
        b: &RolloutBatch,
        gamma: f64,
        lambda: f64,
        normalize: bool,
    ) -> Result<(Tensor, Tensor)> {
        let host = |t: Tensor| -> Result<Vec<f64>> {
            Ok(t.to_vec1::<f32>()?.into_iter().map(f64::from).collect())
        };
        let values = host(self.v(&b.obs)?)?;
        let next_values = host(self.v(&b.next_obs)?)?;
        let (mut adv, ret) = gae(
            &self.rewards,
            &values,
            &next_values,
            &self.terminated,
            &self.truncated,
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
        if normalize && b.n > 1 {
            let (m, s) = crate::train::mean_std(&adv);
            for a in &mut adv {
                *a = (*a - m) / (s + 1e-8);
            }
        }
        let t = |xs: Vec<f64>| -> Result<Tensor> {
            let v: Vec<f32> = xs.into_iter().map(|x| x as f32).collect();
            Ok(Tensor::from_vec(v, b.n, &self.dev)?)
        };
        Ok((t(adv)?, t(ret)?))
    }

    /// log π_θ(a|s) of a batch of [−1, 1] actions, shape `[n]`:
    /// Σ_i [−½ ((a_i − μ_i)/σ_i)² − log σ_i − ½ log 2π].
    pub(crate) fn log_prob(&self, obs: &Tensor, act: &Tensor) -> Result<Tensor> {
        let mu = self.mean.forward(obs)?;
        let log_std = self.log_std.as_tensor();
        let z = (act - mu)?.broadcast_div(&log_std.exp()?)?;
        let half_log_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln();
        Ok((z.sqr()? * -0.5)?
            .broadcast_sub(log_std)?
            .affine(1.0, -half_log_2pi)?
            .sum(D::Minus1)?)
    }

    /// The policy's entropy Σ_i (½ + ½ log 2π + log σ_i) (a scalar; the same at every state).
    pub(crate) fn entropy(&self) -> Result<Tensor> {
        let c = 0.5 + 0.5 * (2.0 * std::f64::consts::PI).ln();
        Ok(self
            .log_std
            .as_tensor()
            .sum_all()?
            .affine(1.0, c * self.act_dim as f64)?)
    }

    /// mean(V(s) − R)² over `obs`, `ret`.
    pub(crate) fn value_loss(&self, obs: &Tensor, ret: &Tensor) -> Result<Tensor> {
        Ok((self.v(obs)? - ret)?.sqr()?.mean_all()?)
    }

    /// σ of the Gaussian in env action units: the policy acts in [−1, 1]^m and the box map scales it.
    pub(crate) fn gaussian_std(&self) -> Result<Vec<f64>> {
        Ok(self
            .log_std_values()?
            .iter()
            .zip(self.action_box.scale())
            .map(|(l, s)| l.exp() * s)
            .collect())
    }

    /// The current log σ (a diagnostic).
    pub(crate) fn log_std_values(&self) -> Result<Vec<f64>> {
        Ok(self
            .log_std
            .as_tensor()
            .to_vec1::<f32>()?
            .into_iter()
            .map(f64::from)
            .collect())
    }
}

/// The `Agent` impl VPG and PPO share: both hold `cfg` (with `rollout_steps`), `core: PgCore`, `opt_policy`,
/// `opt_value` and a `learn()` that consumes the rollout; only the update rule differs.
macro_rules! policy_gradient_agent {
    ($ty:ty, $name:literal) => {
        impl crate::agent::Agent for $ty {
            fn name(&self) -> &'static str {
                $name
            }

            fn kind(&self) -> crate::agent::LearnerKind {
                crate::agent::LearnerKind::PolicyBased
            }

            fn select_action(&mut self, obs: &[f64]) -> crate::error::Result<Vec<f64>> {
                self.core.select_action(obs)
            }

            fn act_deterministic(&self, obs: &[f64]) -> crate::error::Result<Vec<f64>> {
                self.core.act_deterministic(obs)
            }

            fn observe(&mut self, t: &crate::agent::Transition) -> crate::error::Result<()> {
                self.core.observe(t)
            }

            fn gaussian_std(&self) -> crate::error::Result<Option<Vec<f64>>> {
                self.core.gaussian_std().map(Some)
            }

            fn save_state(&mut self) -> crate::error::Result<crate::checkpoint::AgentState> {
                let mut w = Vec::new();
                let mut meta = self.core.save(&mut w);
                let mut t = Vec::new();
                self.opt_policy.named_moments("adam_policy", &mut t);
                self.opt_value.named_moments("adam_value", &mut t);
                meta["config"] = serde_json::to_value(&self.cfg).map_err(|e| {
                    crate::AgentError::Checkpoint(format!(
                        "could not serialise the {} config: {e}",
                        $name
                    ))
                })?;
                meta["adam_steps"] =
                    serde_json::json!([self.opt_policy.steps(), self.opt_value.steps()]);
                Ok(crate::checkpoint::AgentState::new(w, t, meta))
            }

            fn load_state(
                &mut self,
                s: &crate::checkpoint::AgentState,
            ) -> crate::error::Result<()> {
                s.check_config($name, &self.cfg)?;
                self.core.load(s)?;
                let [p, v]: [u64; 2] = s.meta_field("adam_steps")?;
                self.opt_policy.load_moments("adam_policy", &s.tensors, p)?;
                self.opt_value.load_moments("adam_value", &s.tensors, v)?;
                Ok(())
            }

            fn update(&mut self) -> crate::error::Result<Option<crate::agent::Losses>> {
                if self.core.len() < self.cfg.rollout_steps {
                    return Ok(None);
                }
                self.learn().map(Some)
            }
        }
    };
}
pub(crate) use policy_gradient_agent;

#[cfg(test)]
mod tests {
    use super::*;

    fn transition(action: Vec<f64>, guided: bool) -> Transition {
        Transition {
            obs: vec![0.1, 0.2],
            action,
            reward: -0.5,
            next_obs: vec![0.2, 0.3],
            terminated: false,
            truncated: false,
            guided,
        }
    }

    /// The rollout keeps the agent's unclipped sample for its own actions and the env action mapped into
    /// [−1, 1]^m for a teacher's (eq. 22) or any other action.
    #[test]
    fn rollout_keeps_raw_sample_or_maps_the_env_action() {
        let mut core = PgCore::new("VPG", 2, &[-2.0, 0.0], &[2.0, 4.0], &[8], 1.5, 3).unwrap();
        let obs = [0.1, 0.2];
        // σ = e^1.5 ≈ 4.5: some sample falls outside [−1, 1] within a few draws.
        let (env, raw) = loop {
            let env = core.select_action(&obs).unwrap();
            let raw = core.last.clone().unwrap().1;
            if raw.iter().any(|x| x.abs() > 1.0) {
                break (env, raw);
            }
        };
        assert!(env[0] >= -2.0 && env[0] <= 2.0 && env[1] >= 0.0 && env[1] <= 4.0);
        core.observe(&transition(env.clone(), false)).unwrap();
        let stored: Vec<f64> = core.act[0..2].iter().map(|&x| f64::from(x)).collect();
        let want: Vec<f64> = raw.iter().map(|&x| f64::from(x as f32)).collect();
        assert_eq!(stored, want);
        // A teacher action: mapped, even if it equals the last sample's env action.
        core.select_action(&obs).unwrap();
        core.observe(&transition(vec![1.0, 4.0], true)).unwrap();
        assert_eq!(&core.act[2..4], &[0.5, 1.0]);
        // No pending sample (or a different action): mapped.
        core.observe(&transition(vec![-2.0, 1.0], false)).unwrap();
        assert_eq!(&core.act[4..6], &[-1.0, -0.5]);
        assert_eq!(core.len(), 3);
        core.clear();
        assert_eq!(core.len(), 0);
    }

    /// log π of a diagonal Gaussian against the closed form.
    #[test]
    fn log_prob_matches_closed_form() {
        let core = PgCore::new("PPO", 2, &[-1.0], &[1.0], &[4], -0.5, 0).unwrap();
        let obs = Tensor::from_vec(vec![0.3f32, -0.7], (1, 2), &core.dev).unwrap();
        let mu = core.mean.forward(&obs).unwrap().to_vec2::<f32>().unwrap()[0][0] as f64;
        let a = 0.25f64;
        let act = Tensor::from_vec(vec![a as f32], (1, 1), &core.dev).unwrap();
        let lp = core.log_prob(&obs, &act).unwrap().to_vec1::<f32>().unwrap()[0] as f64;
        let s = (-0.5f64).exp();
        let want = -0.5 * ((a - mu) / s).powi(2) - s.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln();
        assert!((lp - want).abs() < 1e-5, "{lp} vs {want}");
        let h = core.entropy().unwrap().to_scalar::<f32>().unwrap() as f64;
        let want_h = 0.5 + 0.5 * (2.0 * std::f64::consts::PI).ln() + s.ln();
        assert!((h - want_h).abs() < 1e-5);
    }
}
