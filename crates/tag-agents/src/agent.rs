//! Small Acme-style learner traits.

use crate::error::{AgentError, Result};
use crate::state::AgentState;

/// One environment transition as the learner sees it (after reward shaping, eq. 24, when it applies).
#[derive(Clone, Debug, PartialEq)]
pub struct Transition {
    /// s_t.
    pub obs: Vec<f64>,
    /// a_t, in the env's action units (the agent's own action or the teacher's).
    pub action: Vec<f64>,
    /// r_t (r⁺_t of eq. 24 for value-based learners under TAG).
    pub reward: f64,
    /// s_{t+1}.
    pub next_obs: Vec<f64>,
    /// s_{t+1} is terminal in the MDP: stop bootstrapping.
    pub terminated: bool,
    /// The episode was cut by a time limit: keep bootstrapping from s_{t+1}.
    pub truncated: bool,
    /// Whether a_t came from the teacher (eq. 16).
    pub guided: bool,
}

/// How a learner uses guided data (Section IV-D/E).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LearnerKind {
    /// Policy-gradient learners (VPG, PPO): eq. 22 on the guided data, no reward shaping.
    PolicyBased,
    /// Replay-buffer learners (DDPG, SAC): Algorithm 2, guided transitions with the shaped reward of eq. 24.
    ValueBased,
}

/// Named scalar losses of one update, e.g. `[("critic", 0.3), ("actor", -5.1)]`.
pub type Losses = Vec<(&'static str, f64)>;

/// A learner: acts, observes transitions, updates itself.
pub trait Agent {
    /// A short name for records and errors, e.g. `SAC`.
    fn name(&self) -> &'static str;
    /// Policy- or value-based: decides whether the loop shapes rewards (eq. 24).
    fn kind(&self) -> LearnerKind;
    /// A training action for `obs` (stochastic; random during a warm-up), in env units.
    fn select_action(&mut self, obs: &[f64]) -> Result<Vec<f64>>;
    /// The deterministic action for `obs` (evaluation), in env units.
    fn act_deterministic(&self, obs: &[f64]) -> Result<Vec<f64>>;
    /// The standard deviations, in env action units, of the policy when it is a state-independent diagonal
    /// Gaussian (VPG, PPO), for Lemma 1's check in the training loop; `None` for any other policy.
    fn gaussian_std(&self) -> Result<Option<Vec<f64>>> {
        Ok(None)
    }
    /// Records one transition.
    fn observe(&mut self, t: &Transition) -> Result<()>;
    /// Called after every env step; the learner decides whether to learn now. Returns the losses of the
    /// gradient steps taken, `None` when none was taken. A non-finite loss is an error.
    fn update(&mut self) -> Result<Option<Losses>>;
    /// Everything needed to continue exactly from here (weights, optimiser moments, buffers, RNG, counters,
    /// config), for [`crate::train`]'s checkpoints. The default says the learner cannot be checkpointed.
    /// (`&mut`: a learner lists its parts once, mutably, for both saving and loading.)
    fn save_state(&mut self) -> Result<AgentState> {
        Err(AgentError::CheckpointUnsupported {
            learner: self.name(),
        })
    }
    /// Restores a state from [`Agent::save_state`] into a learner built with the same config.
    fn load_state(&mut self, state: &AgentState) -> Result<()> {
        let _ = state;
        Err(AgentError::CheckpointUnsupported {
            learner: self.name(),
        })
    }
}
