//! The on-policy shell (in the spirit of Stable-Baselines3's `OnPolicyAlgorithm`): [`OnPolicy`] owns the
//! rollout of the current update, the map between the env's action box and [−1, 1]^m, the RNG and
//! checkpointing; a learner ([`OnPolicyCore`]: VPG, PPO) supplies only its policy, its networks and its update
//! on a full rollout.
//!
//! A training action is the core's sample in [−1, 1]^m units; the env gets it clipped and mapped to the box,
//! the rollout keeps the unclipped sample, whose log-probability the gradient uses. Teacher actions (eq. 22)
//! are mapped from env units into [−1, 1]^m; the core evaluates them under π_θ, without importance weights.

use candle_core::{Device, Tensor};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Serialize, de::DeserializeOwned};

use crate::agent::{Agent, LearnerKind, Losses, Transition};
use crate::error::{Result, check_finite, check_len, check_spaces};
use crate::policy_gradient::{Common, GaussianActorCritic};
use crate::rollout::Rollout;
use crate::state::{AgentState, Parts};
use tag_envs::ActionBox;

/// What an on-policy learner supplies to [`OnPolicy`]. Actions are in [−1, 1]^m; the shell maps them to the
/// env's box. Every random draw comes from the shell's RNG, passed in, so one seed fixes the whole run.
pub trait OnPolicyCore: Send {
    /// The learner's config (saved in checkpoints; a resumed run must have the same).
    type Config: Serialize + DeserializeOwned + Clone + PartialEq;
    /// A short name for records and errors, e.g. `PPO`.
    fn name(&self) -> &'static str;
    /// The config.
    fn config(&self) -> &Self::Config;
    /// Transitions per update (Algorithm 1: one epoch's env steps).
    fn rollout_steps(&self) -> usize;
    /// The policy-gradient core: the Gaussian policy and the value baseline, which act and are saved alike for
    /// every on-policy learner; a learner differs in its `learn` only.
    fn actor_critic(&self) -> &GaussianActorCritic;
    /// A training action for a 1 × obs_dim observation, unclipped, in [−1, 1]^m units.
    fn sample(&self, obs: &Tensor, rng: &mut ChaCha8Rng) -> Result<Vec<f64>> {
        self.actor_critic().sample(obs, rng)
    }
    /// The deterministic action μ(s) for a 1 × obs_dim observation (evaluation), in [−1, 1]^m units.
    fn deterministic(&self, obs: &Tensor) -> Result<Vec<f64>> {
        self.actor_critic().mean_action(obs)
    }
    /// The policy's σ in [−1, 1]^m units (state-independent diagonal Gaussian: Lemma 1's check).
    fn unit_std(&self) -> Result<Option<Vec<f64>>> {
        let log_std = self.actor_critic().log_std_values()?;
        Ok(Some(log_std.into_iter().map(f64::exp).collect()))
    }
    /// One update on a non-empty rollout; the shell clears the rollout afterwards.
    fn learn(&mut self, rollout: &Rollout, rng: &mut ChaCha8Rng) -> Result<Losses>;
    /// Every network, parameter and optimiser, listed once: checkpoints save and load by walking it.
    fn parts(&mut self) -> Parts<'_>;
}

/// The loss side of a policy-gradient learner: its config, which names it and runs its update on the shared
/// [`GaussianActorCritic`] (VPG's −mean(log π Â), PPO's clipped surrogate). Everything else (acting, saving,
/// the shell's rollout) is [`PolicyGradient`]'s, the same for both.
pub trait PolicyLoss: Serialize + DeserializeOwned + Clone + PartialEq + Send {
    /// The learner's name in records and errors (`VPG`, `PPO`).
    const NAME: &'static str;
    /// The settings both learners have (networks, learning rate, γ, λ, rollout length, clip, seed).
    fn common(&self) -> Common<'_>;
    /// Every setting checked (the common ones included), before anything is built.
    fn validate(&self) -> Result<()>;
    /// One update of `ac` on a non-empty rollout (eq. 22: the guided policy's data, no importance weights).
    fn learn(
        &self,
        ac: &mut GaussianActorCritic,
        rollout: &Rollout,
        rng: &mut ChaCha8Rng,
    ) -> Result<Losses>;
}

/// The policy-gradient core of VPG and PPO: a [`GaussianActorCritic`] and the learner's config `L`, whose
/// [`PolicyLoss::learn`] is the only part that differs between them.
pub struct PolicyGradient<L> {
    cfg: L,
    ac: GaussianActorCritic,
}

impl<L: PolicyLoss> PolicyGradient<L> {
    pub(crate) fn new(ac: GaussianActorCritic, cfg: L) -> Self {
        Self { cfg, ac }
    }
}

impl<L: PolicyLoss> OnPolicyCore for PolicyGradient<L> {
    type Config = L;

    fn name(&self) -> &'static str {
        L::NAME
    }

    fn config(&self) -> &L {
        &self.cfg
    }

    fn rollout_steps(&self) -> usize {
        self.cfg.common().rollout_steps
    }

    fn actor_critic(&self) -> &GaussianActorCritic {
        &self.ac
    }

    fn learn(&mut self, rollout: &Rollout, rng: &mut ChaCha8Rng) -> Result<Losses> {
        self.cfg.learn(&mut self.ac, rollout, rng)
    }

    fn parts(&mut self) -> Parts<'_> {
        self.ac.parts()
    }
}

impl<L: PolicyLoss> OnPolicy<PolicyGradient<L>> {
    /// A fresh VPG or PPO learner for `obs_dim`-D observations and the action box [`low`, `high`]: the config
    /// checked, then the Gaussian actor-critic built from the learner's seeded RNG.
    pub fn new(obs_dim: usize, low: &[f64], high: &[f64], cfg: L) -> Result<Self> {
        cfg.validate()?;
        let common = cfg.common();
        Self::build(
            L::NAME,
            obs_dim,
            low,
            high,
            common.seed,
            |act_dim, rng, dev| {
                let ac = GaussianActorCritic::new(
                    L::NAME,
                    obs_dim,
                    act_dim,
                    common.hidden,
                    common.log_std_init,
                    common.lr,
                    rng,
                    dev,
                )?;
                Ok(PolicyGradient::new(ac, cfg.clone()))
            },
        )
    }
}

/// An on-policy learner: a core ([`OnPolicyCore`]) inside the shell that collects and saves.
pub struct OnPolicy<C> {
    pub(crate) core: C,
    dev: Device,
    action_box: ActionBox,
    rollout: Rollout,
    /// The last `select_action`: the env action it returned and the unclipped sample in [−1, 1] units.
    last: Option<(Vec<f64>, Vec<f64>)>,
    rng: ChaCha8Rng,
}

impl<C: OnPolicyCore> OnPolicy<C> {
    /// A shell around a core built by `build` from the learner's seeded RNG (network initialisation draws
    /// from it first, then action noise and minibatch shuffles continue the same stream). The spaces are
    /// checked first.
    pub(crate) fn build(
        learner: &'static str,
        obs_dim: usize,
        low: &[f64],
        high: &[f64],
        seed: u64,
        build: impl FnOnce(usize, &mut ChaCha8Rng, &Device) -> Result<C>,
    ) -> Result<Self> {
        let act_dim = check_spaces(learner, obs_dim, low, high)?;
        let dev = Device::Cpu;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let core = build(act_dim, &mut rng, &dev)?;
        Ok(Self {
            core,
            dev,
            action_box: ActionBox::new(low, high)?,
            rollout: Rollout::new(obs_dim, act_dim),
            last: None,
            rng,
        })
    }

    /// The current log σ of the policy, per action component (in [−1, 1] units).
    pub fn log_std(&self) -> Result<Vec<f64>> {
        self.core.actor_critic().log_std_values()
    }

    /// The learner's part inside the shell.
    pub fn core(&self) -> &C {
        &self.core
    }

    /// The learner's config.
    pub fn config(&self) -> &C::Config {
        self.core.config()
    }

    /// Transitions waiting in the rollout.
    pub fn rollout_len(&self) -> usize {
        self.rollout.len()
    }

    /// One update on the rollout held now (however many transitions it holds), then clears it. An empty
    /// rollout takes no step and gives no losses.
    pub fn learn(&mut self) -> Result<Losses> {
        if self.rollout.is_empty() {
            return Ok(Vec::new());
        }
        let losses = self.core.learn(&self.rollout, &mut self.rng)?;
        self.rollout.clear();
        Ok(losses)
    }

    fn obs_tensor(&self, obs: &[f64]) -> Result<Tensor> {
        check_len("observation", obs, self.rollout.obs_dim)?;
        check_finite("observation", obs)?;
        let v: Vec<f32> = obs.iter().map(|&x| x as f32).collect();
        Ok(Tensor::from_vec(v, (1, self.rollout.obs_dim), &self.dev)?)
    }
}

impl<C: OnPolicyCore> Agent for OnPolicy<C> {
    fn name(&self) -> &'static str {
        self.core.name()
    }

    fn kind(&self) -> LearnerKind {
        LearnerKind::PolicyBased
    }

    /// The core's sample (kept, unclipped), returned clipped and in env units.
    fn select_action(&mut self, obs: &[f64]) -> Result<Vec<f64>> {
        let x = self.obs_tensor(obs)?;
        let raw = self.core.sample(&x, &mut self.rng)?;
        let env = self.action_box.to_env(&raw);
        self.last = Some((env.clone(), raw));
        Ok(env)
    }

    fn act_deterministic(&self, obs: &[f64]) -> Result<Vec<f64>> {
        let x = self.obs_tensor(obs)?;
        Ok(self.action_box.to_env(&self.core.deterministic(&x)?))
    }

    /// σ in env units: the policy acts in [−1, 1]^m and the box map scales it.
    fn gaussian_std(&self) -> Result<Option<Vec<f64>>> {
        Ok(self.core.unit_std()?.map(|s| {
            s.iter()
                .zip(self.action_box.scale())
                .map(|(s, scale)| s * scale)
                .collect()
        }))
    }

    /// Appends a transition. The action kept is the unclipped sample of the last `select_action` when the
    /// transition is not guided and that sample's env action is the transition's; otherwise (a teacher action)
    /// the env action mapped into [−1, 1]^m.
    fn observe(&mut self, t: &Transition) -> Result<()> {
        let (obs_dim, act_dim) = (self.rollout.obs_dim, self.rollout.act_dim);
        check_len("transition observation", &t.obs, obs_dim)?;
        check_len("transition next observation", &t.next_obs, obs_dim)?;
        check_len("transition action", &t.action, act_dim)?;
        check_finite("transition observation", &t.obs)?;
        check_finite("transition next observation", &t.next_obs)?;
        check_finite("transition action", &t.action)?;
        check_finite("transition reward", &[t.reward])?;
        let a = match self.last.take() {
            Some((env, raw)) if !t.guided && env == t.action => raw,
            _ => self.action_box.to_unit(&t.action),
        };
        self.rollout.push(t, &a);
        Ok(())
    }

    /// One update once the rollout holds `rollout_steps` transitions.
    fn update(&mut self) -> Result<Option<Losses>> {
        if self.rollout.len() < self.core.rollout_steps() {
            return Ok(None);
        }
        self.learn().map(Some)
    }

    fn save_state(&mut self) -> Result<AgentState> {
        let (mut w, mut t) = (Vec::new(), Vec::new());
        let adam_steps = self.core.parts().save(&mut w, &mut t);
        let meta = serde_json::json!({
            "config": self.core.config(),
            "rng": self.rng,
            "last": self.last,
            "rollout": self.rollout.to_json()?,
            "adam_steps": adam_steps,
        });
        Ok(AgentState::new(w, t, meta))
    }

    fn load_state(&mut self, s: &AgentState) -> Result<()> {
        s.check_config(self.core.name(), self.core.config())?;
        let adam_steps: serde_json::Value = s.meta_field("adam_steps")?;
        self.core.parts().load(s, &adam_steps)?;
        self.rollout
            .load(self.core.name(), s.meta_field("rollout")?)?;
        self.last = s.meta_field("last")?;
        self.rng = s.meta_field("rng")?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Vpg, VpgConfig};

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
        let cfg = VpgConfig {
            hidden: vec![8],
            log_std_init: 1.5,
            seed: 3,
            ..VpgConfig::default()
        };
        let mut vpg = Vpg::new(2, &[-2.0, 0.0], &[2.0, 4.0], cfg).unwrap();
        let obs = [0.1, 0.2];
        // σ = e^1.5 ≈ 4.5: some sample falls outside [−1, 1] within a few draws.
        let (env, raw) = loop {
            let env = vpg.select_action(&obs).unwrap();
            let raw = vpg.last.clone().unwrap().1;
            if raw.iter().any(|x| x.abs() > 1.0) {
                break (env, raw);
            }
        };
        assert!(env[0] >= -2.0 && env[0] <= 2.0 && env[1] >= 0.0 && env[1] <= 4.0);
        vpg.observe(&transition(env.clone(), false)).unwrap();
        let stored: Vec<f64> = vpg.rollout.actions()[0..2]
            .iter()
            .map(|&x| f64::from(x))
            .collect();
        let want: Vec<f64> = raw.iter().map(|&x| f64::from(x as f32)).collect();
        assert_eq!(stored, want);
        // A teacher action: mapped, even if it equals the last sample's env action.
        vpg.select_action(&obs).unwrap();
        vpg.observe(&transition(vec![1.0, 4.0], true)).unwrap();
        assert_eq!(&vpg.rollout.actions()[2..4], &[0.5, 1.0]);
        // No pending sample (or a different action): mapped.
        vpg.observe(&transition(vec![-2.0, 1.0], false)).unwrap();
        assert_eq!(&vpg.rollout.actions()[4..6], &[-1.0, -0.5]);
        assert_eq!(vpg.rollout_len(), 3);
        vpg.learn().unwrap();
        assert_eq!(vpg.rollout_len(), 0);
    }
}
