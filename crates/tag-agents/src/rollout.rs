//! The rollout of an on-policy update (Algorithm 1's trajectories): transitions in time order, terminated and
//! truncated kept apart, flat `f32` arrays for the host kernels and tensors for candle.

use candle_core::{Device, Tensor};
use serde::Serialize;

use crate::agent::Transition;
use crate::error::{AgentError, Result};

/// The transitions of one update, in time order; observations and [−1, 1]^m actions flat in `f32`.
#[derive(Debug)]
pub struct Rollout {
    pub(crate) obs_dim: usize,
    pub(crate) act_dim: usize,
    steps: Steps,
}

/// A rollout's arrays (also its form in a checkpoint's manifest).
#[derive(Debug, Default, Serialize, serde::Deserialize)]
pub(crate) struct Steps {
    obs: Vec<f32>,
    act: Vec<f32>,
    rewards: Vec<f64>,
    next_obs: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
}

/// A rollout's observations, actions and next observations as n × dim tensors.
pub struct RolloutTensors {
    /// Transitions.
    pub n: usize,
    /// n × obs_dim.
    pub obs: Tensor,
    /// n × m, in [−1, 1]^m units (unclipped samples or mapped teacher actions).
    pub act: Tensor,
    /// n × obs_dim.
    pub next_obs: Tensor,
}

impl Rollout {
    pub(crate) fn new(obs_dim: usize, act_dim: usize) -> Self {
        Self {
            obs_dim,
            act_dim,
            steps: Steps::default(),
        }
    }

    /// Transitions held.
    pub fn len(&self) -> usize {
        self.steps.rewards.len()
    }

    /// Whether it holds none.
    pub fn is_empty(&self) -> bool {
        self.steps.rewards.is_empty()
    }

    /// Rewards r_t.
    pub fn rewards(&self) -> &[f64] {
        &self.steps.rewards
    }

    /// Whether the episode terminated at t (no bootstrap).
    pub fn terminated(&self) -> &[bool] {
        &self.steps.terminated
    }

    /// Whether the episode was truncated at t (bootstrap from V(s′_t)).
    pub fn truncated(&self) -> &[bool] {
        &self.steps.truncated
    }

    /// The observations, actions and next observations as tensors.
    pub fn tensors(&self, dev: &Device) -> Result<RolloutTensors> {
        let (n, s) = (self.len(), &self.steps);
        Ok(RolloutTensors {
            n,
            obs: Tensor::from_slice(&s.obs, (n, self.obs_dim), dev)?,
            act: Tensor::from_slice(&s.act, (n, self.act_dim), dev)?,
            next_obs: Tensor::from_slice(&s.next_obs, (n, self.obs_dim), dev)?,
        })
    }

    /// The [−1, 1]^m actions, flat, `len() × m` row-major.
    pub fn actions(&self) -> &[f32] {
        &self.steps.act
    }

    /// The observations s_t, flat, `len() × obs_dim` row-major.
    pub fn obs(&self) -> &[f32] {
        &self.steps.obs
    }

    /// The next observations s′_t, flat, `len() × obs_dim` row-major.
    pub fn next_obs(&self) -> &[f32] {
        &self.steps.next_obs
    }

    pub(crate) fn push(&mut self, t: &Transition, unit_action: &[f64]) {
        let s = &mut self.steps;
        s.obs.extend(t.obs.iter().map(|&x| x as f32));
        s.act.extend(unit_action.iter().map(|&x| x as f32));
        s.rewards.push(t.reward);
        s.next_obs.extend(t.next_obs.iter().map(|&x| x as f32));
        s.terminated.push(t.terminated);
        s.truncated.push(t.truncated);
    }

    /// Empties it, keeping the arrays' capacity for the next update.
    pub(crate) fn clear(&mut self) {
        let s = &mut self.steps;
        s.obs.clear();
        s.act.clear();
        s.rewards.clear();
        s.next_obs.clear();
        s.terminated.clear();
        s.truncated.clear();
    }

    pub(crate) fn to_json(&self) -> Result<serde_json::Value> {
        serde_json::to_value(&self.steps)
            .map_err(|e| AgentError::Checkpoint(format!("could not serialise the rollout: {e}")))
    }

    pub(crate) fn load(&mut self, learner: &str, r: Steps) -> Result<()> {
        let n = r.rewards.len();
        if r.obs.len() != n * self.obs_dim
            || r.next_obs.len() != n * self.obs_dim
            || r.act.len() != n * self.act_dim
            || r.terminated.len() != n
            || r.truncated.len() != n
        {
            return Err(AgentError::Checkpoint(format!(
                "{learner}: the saved rollout's arrays do not fit {n} transitions of obs_dim {} and act_dim {}",
                self.obs_dim, self.act_dim
            )));
        }
        self.steps = r;
        Ok(())
    }
}
