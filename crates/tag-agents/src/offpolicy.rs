//! The off-policy shell (in the spirit of Stable-Baselines3's `OffPolicyAlgorithm`): [`OffPolicy`] owns the
//! replay memory, the warm-up, the update loop, the map between the env's action box and [−1, 1]^m, the RNG
//! and checkpointing; a learner ([`OffPolicyCore`]: SAC, DDPG, and the learning-from-demonstration learners
//! built on SAC) supplies only its networks, its actions and one gradient step.

use candle_core::{Device, Tensor};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Serialize, de::DeserializeOwned};

use crate::agent::{Agent, LearnerKind, Losses, Transition};
use crate::buffer::{Batch, ReplayBuffer};
use crate::error::{AgentError, Result, check_finite, check_len};
use crate::state::{AgentState, Parts};
use tag_envs::ActionBox;

/// When and how much an off-policy learner learns.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Schedule {
    /// Transitions observed before learning starts; actions are uniform over the box until then.
    pub warmup_steps: usize,
    /// Transitions needed before the first update (with `warmup_steps`): the minibatch size.
    pub batch_size: usize,
    /// Transitions drawn from the replay memory per gradient step (`batch_size`, unless the learner mixes
    /// in samples of its own, as SACfD mixes in demonstrations).
    pub replay_batch: usize,
    /// Gradient steps per observed transition once learning has started.
    pub updates_per_step: usize,
    /// Transitions observed before the first update (with `batch_size`); `warmup_steps` unless the learner
    /// starts learning while it still acts uniformly (Spinning Up: 1000 of 10 000).
    pub update_after: usize,
    /// Updates come every `update_every` transitions, `update_every × updates_per_step` gradient steps each
    /// (1: every transition; Spinning Up: 50). The update-to-data ratio is `updates_per_step` either way.
    pub update_every: usize,
}

/// Checks the update schedule of an off-policy config (SAC's, DDPG's): `updates_per_step` in 1..=
/// [`crate::MAX_UPDATES_PER_STEP`], `update_every` at least 1 (or left out: every transition), and their
/// product, the gradient steps of one update, representable.
pub(crate) fn check_update_every(
    updates_per_step: usize,
    update_every: Option<usize>,
) -> Result<()> {
    if !(1..=crate::MAX_UPDATES_PER_STEP).contains(&updates_per_step) {
        return Err(AgentError::InvalidConfig {
            name: "updates_per_step",
            value: updates_per_step.to_string(),
            hint: "updates_per_step must lie in 1..=1000 (gradient steps per transition; the tables use 1)",
        });
    }
    if update_every == Some(0) {
        return Err(AgentError::InvalidConfig {
            name: "update_every",
            value: "0".into(),
            hint: "update_every must be >= 1 (or left out: every transition)",
        });
    }
    if update_every.is_some_and(|u| u.checked_mul(updates_per_step).is_none()) {
        return Err(AgentError::InvalidConfig {
            name: "update_every",
            value: format!("{update_every:?}"),
            hint: "update_every × updates_per_step gradient steps per update overflows; give a smaller one",
        });
    }
    Ok(())
}

/// How an off-policy learner acts, in [−1, 1]^m units: written once per actor (SAC's squashed Gaussian,
/// DDPG's deterministic actor with noise) and lent by the learners that act through one
/// ([`OffPolicyCore::acting`]).
pub trait Acting {
    /// An exploration action for a 1 × obs_dim observation.
    fn explore(&self, obs: &Tensor, rng: &mut ChaCha8Rng) -> Result<Vec<f64>>;
    /// The deterministic action for a 1 × obs_dim observation (evaluation).
    fn deterministic(&self, obs: &Tensor) -> Result<Vec<f64>>;
}

/// A warm-up action, uniform on [−1, 1)^m, one `f32` draw per component: the precision of the actions the
/// learners' networks give, so every off-policy learner draws its warm-up the same way.
fn warmup_action(act_dim: usize, rng: &mut ChaCha8Rng) -> Vec<f64> {
    (0..act_dim)
        .map(|_| rng.random_range(-1.0f32..1.0) as f64)
        .collect()
}

/// What an off-policy learner supplies to [`OffPolicy`]. Actions are in [−1, 1]^m; the shell maps them to the
/// env's box. Every random draw comes from the shell's RNG, passed in, so one seed fixes the whole run.
pub trait OffPolicyCore: Send {
    /// A short name for records and errors, e.g. `SAC`.
    fn name(&self) -> &'static str;
    /// The learner's config (saved in checkpoints; a resumed run must have the same).
    type Config: Serialize + DeserializeOwned + Clone + PartialEq;
    /// The config.
    fn config(&self) -> &Self::Config;
    /// Warm-up, batch and update ratio.
    fn schedule(&self) -> Schedule;
    /// How it acts; SACfD, GAIL-SAC and VAIL-SAC lend their SAC's.
    fn acting(&self) -> &dyn Acting;
    /// One gradient step on a minibatch of `schedule().replay_batch` replay transitions.
    fn gradient_step(&mut self, batch: &Batch, rng: &mut ChaCha8Rng) -> Result<Losses>;
    /// Every network, parameter and optimiser, listed once: checkpoints save and load by walking it.
    fn parts(&mut self) -> Parts<'_>;
    /// State beyond [`OffPolicyCore::parts`] (e.g. a dual variable kept on the host); `Null` when none.
    fn extra_state(&self) -> serde_json::Value {
        serde_json::Value::Null
    }
    /// Restores [`OffPolicyCore::extra_state`].
    fn load_extra_state(&mut self, v: &serde_json::Value) -> Result<()> {
        let _ = v;
        Ok(())
    }
}

/// An off-policy learner: a core ([`OffPolicyCore`]) inside the shell that collects, replays and saves.
pub struct OffPolicy<C> {
    pub(crate) core: C,
    pub(crate) dev: Device,
    mem: OffPolicyMemory,
    rng: ChaCha8Rng,
}

impl<C: OffPolicyCore> OffPolicy<C> {
    /// The env's action box the learner maps its [−1, 1] actions onto.
    pub(crate) fn action_box(&self) -> &ActionBox {
        self.mem.action_box()
    }

    /// A shell around a core built by `build` from the learner's seeded RNG (network initialisation draws
    /// from it first, then exploration and minibatch sampling continue the same stream).
    pub(crate) fn build(
        obs_dim: usize,
        low: &[f64],
        high: &[f64],
        seed: u64,
        capacity: usize,
        build: impl FnOnce(&mut ChaCha8Rng, &Device) -> Result<C>,
    ) -> Result<Self> {
        let dev = Device::Cpu;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let core = build(&mut rng, &dev)?;
        Ok(Self {
            core,
            dev,
            mem: OffPolicyMemory::new(obs_dim, low, high, capacity)?,
            rng,
        })
    }

    /// The learner's part inside the shell.
    pub fn core(&self) -> &C {
        &self.core
    }

    /// The learner's config.
    pub fn config(&self) -> &C::Config {
        self.core.config()
    }

    /// The replay buffer.
    pub fn buffer(&self) -> &ReplayBuffer {
        self.mem.buffer()
    }

    /// One gradient step on a minibatch drawn from the replay memory (whether or not the warm-up is over).
    pub fn gradient_step(&mut self) -> Result<Losses> {
        let batch = self
            .mem
            .sample(self.core.schedule().replay_batch, &mut self.rng)?;
        self.core.gradient_step(&batch, &mut self.rng)
    }

    /// Env units → [−1, 1]^m.
    pub(crate) fn to_unit(&self, a: &[f64]) -> Vec<f64> {
        self.mem.action_box().to_unit(a)
    }

    /// One observation as a checked 1 × obs_dim tensor.
    pub(crate) fn obs_tensor(&self, obs: &[f64]) -> Result<Tensor> {
        self.mem.obs_tensor(obs, &self.dev)
    }
}

impl<C: OffPolicyCore> Agent for OffPolicy<C> {
    fn name(&self) -> &'static str {
        self.core.name()
    }

    fn kind(&self) -> LearnerKind {
        LearnerKind::ValueBased
    }

    fn select_action(&mut self, obs: &[f64]) -> Result<Vec<f64>> {
        let x = self.obs_tensor(obs)?;
        let a = if self.mem.warming_up(self.core.schedule().warmup_steps) {
            warmup_action(self.mem.act_dim(), &mut self.rng)
        } else {
            self.core.acting().explore(&x, &mut self.rng)?
        };
        Ok(self.mem.action_box().to_env(&a))
    }

    fn act_deterministic(&self, obs: &[f64]) -> Result<Vec<f64>> {
        let x = self.obs_tensor(obs)?;
        Ok(self
            .mem
            .action_box()
            .to_env(&self.core.acting().deterministic(&x)?))
    }

    fn observe(&mut self, t: &Transition) -> Result<()> {
        self.mem.observe(t)
    }

    /// Once `update_after` transitions are in, every `update_every`-th transition: `update_every ×
    /// updates_per_step` gradient steps; the losses are their means.
    fn update(&mut self) -> Result<Option<Losses>> {
        let s = self.core.schedule();
        if !self.mem.ready(s.update_after, s.batch_size)
            || !self.mem.observed().is_multiple_of(s.update_every.max(1))
        {
            return Ok(None);
        }
        let steps = s.updates_per_step * s.update_every.max(1);
        let mut sum: Losses = Vec::new();
        for _ in 0..steps {
            let losses = self.gradient_step()?;
            if sum.is_empty() {
                sum = losses;
            } else {
                for ((_, acc), (_, x)) in sum.iter_mut().zip(losses) {
                    *acc += x;
                }
            }
        }
        if steps > 1 {
            let n = steps as f64;
            sum.iter_mut().for_each(|(_, x)| *x /= n);
        }
        Ok(Some(sum))
    }

    fn save_state(&mut self) -> Result<AgentState> {
        let (mut w, mut t) = (Vec::new(), Vec::new());
        let memory = self.mem.save(&mut t)?;
        let extra = self.core.extra_state();
        let adam_steps = self.core.parts().save(&mut w, &mut t);
        let meta = serde_json::json!({
            "config": self.core.config(),
            "rng": self.rng,
            "adam_steps": adam_steps,
            "memory": memory,
            "extra": extra,
        });
        Ok(AgentState::new(w, t, meta))
    }

    fn load_state(&mut self, s: &AgentState) -> Result<()> {
        s.check_config(self.core.name(), self.core.config())?;
        let adam_steps: serde_json::Value = s.meta_field("adam_steps")?;
        self.core.parts().load(s, &adam_steps)?;
        self.core.load_extra_state(&s.meta_field("extra")?)?;
        self.mem.load(&s.tensors, &s.meta_field("memory")?)?;
        self.rng = s.meta_field("rng")?;
        Ok(())
    }
}

/// Replay memory of an off-policy learner, storing actions in [−1, 1]^m.
pub(crate) struct OffPolicyMemory {
    obs_dim: usize,
    action_box: ActionBox,
    buffer: ReplayBuffer,
    observed: usize,
}

impl OffPolicyMemory {
    /// Memory for `obs_dim`-D observations and the action box [`low`, `high`] (validated by the learner).
    pub(crate) fn new(obs_dim: usize, low: &[f64], high: &[f64], capacity: usize) -> Result<Self> {
        Ok(Self {
            obs_dim,
            action_box: ActionBox::new(low, high)?,
            buffer: ReplayBuffer::new(obs_dim, low.len(), capacity)?,
            observed: 0,
        })
    }

    /// The replay buffer.
    pub(crate) fn buffer(&self) -> &ReplayBuffer {
        &self.buffer
    }

    /// The action dimension m.
    pub(crate) fn act_dim(&self) -> usize {
        self.action_box.dim()
    }

    /// The env's action box.
    pub(crate) fn action_box(&self) -> &ActionBox {
        &self.action_box
    }

    /// One observation as a 1 × obs_dim `f32` tensor, after checking its length and values.
    pub(crate) fn obs_tensor(&self, obs: &[f64], dev: &Device) -> Result<Tensor> {
        check_len("observation", obs, self.obs_dim)?;
        check_finite("observation", obs)?;
        let v: Vec<f32> = obs.iter().map(|&x| x as f32).collect();
        Ok(Tensor::from_vec(v, (1, self.obs_dim), dev)?)
    }

    /// Stores a transition (action mapped to [−1, 1]^m; only termination is kept, truncation bootstraps).
    pub(crate) fn observe(&mut self, t: &Transition) -> Result<()> {
        check_len("transition action", &t.action, self.act_dim())?;
        check_finite("transition action", &t.action)?;
        // Teacher actions lie inside the box already; to_unit clamps for safety.
        let a = self.action_box.to_unit(&t.action);
        self.buffer
            .push(&t.obs, &a, t.reward, &t.next_obs, t.terminated)?;
        self.observed += 1;
        Ok(())
    }

    /// Whether fewer than `warmup` transitions were observed (actions are then uniform over the box).
    pub(crate) fn warming_up(&self, warmup: usize) -> bool {
        self.observed < warmup
    }

    /// Whether learning may start: at least max(`after`, `batch`) transitions observed.
    pub(crate) fn ready(&self, after: usize, batch: usize) -> bool {
        self.observed >= after.max(batch)
    }

    /// Transitions observed so far.
    pub(crate) fn observed(&self) -> usize {
        self.observed
    }

    /// A minibatch drawn with the learner's RNG.
    pub(crate) fn sample(&self, batch: usize, rng: &mut ChaCha8Rng) -> Result<Batch> {
        self.buffer.sample(batch, rng)
    }

    /// The replay contents (tensors under `replay.*`) and the counters, for a checkpoint.
    pub(crate) fn save(&self, out: &mut Vec<(String, Tensor)>) -> Result<serde_json::Value> {
        let pos = self.buffer.save("replay", out)?;
        Ok(serde_json::json!({ "observed": self.observed, "len": pos.0, "next": pos.1 }))
    }

    /// Restores what [`OffPolicyMemory::save`] wrote.
    pub(crate) fn load(
        &mut self,
        map: &crate::state::TensorMap,
        meta: &serde_json::Value,
    ) -> Result<()> {
        let field = |k: &str| {
            meta.get(k)
                .and_then(serde_json::Value::as_u64)
                .ok_or_else(|| {
                    AgentError::Checkpoint(format!("replay metadata lacks the counter {k:?}"))
                })
        };
        let (observed, len, next) = (field("observed")?, field("len")?, field("next")?);
        self.buffer
            .load("replay", map, (len as usize, next as usize))?;
        self.observed = observed as usize;
        Ok(())
    }
}

/// The value of a scalar loss, or `NonFiniteLoss` naming the learner and the loss.
#[cfg(test)]
pub(crate) fn finite_loss(learner: &'static str, loss: &'static str, t: &Tensor) -> Result<f64> {
    finite_value(learner, loss, t.to_scalar::<f32>()? as f64)
}

/// `v`, or `NonFiniteLoss` naming the learner and the loss (a loss computed on the host).
pub(crate) fn finite_value(learner: &'static str, loss: &'static str, v: f64) -> Result<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(AgentError::NonFiniteLoss {
            learner,
            loss,
            value: v,
        })
    }
}

/// The five tensors of a minibatch: obs, action, reward (n × 1), next obs, terminated (n × 1).
#[cfg(test)]
pub(crate) fn batch_tensors(b: &Batch, dev: &Device) -> Result<[Tensor; 5]> {
    let n = b.len;
    let o = b.obs.len() / n.max(1);
    let a = b.action.len() / n.max(1);
    Ok([
        Tensor::from_slice(&b.obs, (n, o), dev)?,
        Tensor::from_slice(&b.action, (n, a), dev)?,
        Tensor::from_slice(&b.reward, (n, 1), dev)?,
        Tensor::from_slice(&b.next_obs, (n, o), dev)?,
        Tensor::from_slice(&b.terminated, (n, 1), dev)?,
    ])
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_update_schedule_is_bounded_and_its_product_checked() {
        let ok = super::check_update_every;
        assert!(ok(1, None).is_ok() && ok(1000, Some(50)).is_ok());
        for (u, every, needle) in [
            (0, None, "updates_per_step must lie in 1..=1000"),
            (1_000_000_000, None, "updates_per_step must lie in 1..=1000"),
            (1, Some(0), "update_every must be >= 1"),
            (1000, Some(usize::MAX), "overflows"),
        ] {
            let e = ok(u, every).unwrap_err().to_string();
            assert!(e.contains(needle), "{u} {every:?}: {e}");
        }
    }
}
