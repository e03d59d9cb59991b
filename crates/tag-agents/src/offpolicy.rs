//! What the off-policy learners (SAC, DDPG) share: the map between the env's action box and [−1, 1]^m, the
//! replay memory with its warm-up count, and the check that a loss is finite.

use candle_core::{Device, Tensor};

use crate::agent::Transition;
use crate::buffer::ReplayBuffer;
use crate::error::{AgentError, Result, check_finite, check_len};

/// Replay memory of an off-policy learner, storing actions in [−1, 1]^m.
pub(crate) struct OffPolicyMemory {
    obs_dim: usize,
    /// Env action = bias + scale · a for a ∈ [−1, 1]^m.
    scale: Vec<f64>,
    bias: Vec<f64>,
    buffer: ReplayBuffer,
    observed: usize,
}

impl OffPolicyMemory {
    /// Memory for `obs_dim`-D observations and the action box [`low`, `high`] (validated by the learner).
    pub(crate) fn new(obs_dim: usize, low: &[f64], high: &[f64], capacity: usize) -> Result<Self> {
        Ok(Self {
            obs_dim,
            scale: low.iter().zip(high).map(|(l, h)| 0.5 * (h - l)).collect(),
            bias: low.iter().zip(high).map(|(l, h)| 0.5 * (h + l)).collect(),
            buffer: ReplayBuffer::new(obs_dim, low.len(), capacity)?,
            observed: 0,
        })
    }

    /// The replay buffer.
    pub(crate) fn buffer(&self) -> &ReplayBuffer {
        &self.buffer
    }

    /// [−1, 1]^m → env units.
    pub(crate) fn to_env(&self, a: impl IntoIterator<Item = f64>) -> Vec<f64> {
        a.into_iter()
            .zip(self.scale.iter().zip(&self.bias))
            .map(|(x, (s, b))| b + s * x)
            .collect()
    }

    /// Env units → [−1, 1]^m (teacher actions lie inside the box already; clamped for safety).
    pub(crate) fn to_unit(&self, a: &[f64]) -> Vec<f64> {
        a.iter()
            .zip(self.scale.iter().zip(&self.bias))
            .map(|(&x, (s, b))| ((x - b) / s).clamp(-1.0, 1.0))
            .collect()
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
        check_len("transition action", &t.action, self.scale.len())?;
        check_finite("transition action", &t.action)?;
        let a = self.to_unit(&t.action);
        self.buffer
            .push(&t.obs, &a, t.reward, &t.next_obs, t.terminated)?;
        self.observed += 1;
        Ok(())
    }

    /// Whether fewer than `warmup` transitions were observed (actions are then uniform over the box).
    pub(crate) fn warming_up(&self, warmup: usize) -> bool {
        self.observed < warmup
    }

    /// Whether learning may start: at least max(`warmup`, `batch`) transitions observed.
    pub(crate) fn ready(&self, warmup: usize, batch: usize) -> bool {
        self.observed >= warmup.max(batch)
    }

    /// A minibatch drawn with the learner's RNG.
    pub(crate) fn sample(
        &self,
        batch: usize,
        rng: &mut rand_chacha::ChaCha8Rng,
    ) -> Result<crate::buffer::Batch> {
        self.buffer.sample(batch, rng)
    }
}

impl OffPolicyMemory {
    /// The replay contents (tensors under `replay.*`) and the counters, for a checkpoint.
    pub(crate) fn save(&self, out: &mut Vec<(String, Tensor)>) -> Result<serde_json::Value> {
        let pos = self.buffer.save("replay", out)?;
        Ok(serde_json::json!({ "observed": self.observed, "len": pos.0, "next": pos.1 }))
    }

    /// Restores what [`OffPolicyMemory::save`] wrote.
    pub(crate) fn load(
        &mut self,
        map: &crate::nn::TensorMap,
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
pub(crate) fn finite_loss(learner: &'static str, loss: &'static str, t: &Tensor) -> Result<f64> {
    let v = t.to_scalar::<f32>()? as f64;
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
