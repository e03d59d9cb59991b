//! The Gymnasium-shaped environment interface.

use crate::error::Result;
use crate::space::BoxSpace;

/// What one step reports besides observation, reward and flags.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Info {
    /// Named reward terms of this step in the environment's own order (e.g. `reward_forward`,
    /// `reward_ctrl`, `reward_survive`); their sum is the environment's (undelayed) reward.
    pub reward_components: Vec<(&'static str, f64)>,
    /// Named diagnostics that are not reward terms (e.g. `x_position`, `distance`).
    pub extras: Vec<(&'static str, f64)>,
    /// Whether the task was accomplished on this step (sparse-reach: the target was reached).
    pub success: bool,
    /// The undelayed per-step reward, set by [`crate::DelayedReward`]; `None` when the reward is not delayed.
    pub dense_reward: Option<f64>,
    /// Set by [`crate::EpisodeStatistics`] on the last step of an episode.
    pub episode: Option<EpisodeStats>,
}

/// Statistics of one finished episode (set in [`Info::episode`] by [`crate::EpisodeStatistics`]).
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeStats {
    /// Sum of the rewards paid (delayed, when a delay wrapper sits inside).
    pub ret: f64,
    /// Sum of the undelayed rewards: the ordinary episode return, used for evaluation.
    pub dense_return: f64,
    /// Number of steps.
    pub length: usize,
    /// Whether the last step terminated.
    pub terminated: bool,
    /// Whether the last step was truncated.
    pub truncated: bool,
    /// Whether any step reported success.
    pub success: bool,
}

impl Info {
    /// The reward component called `name`, if present.
    pub fn component(&self, name: &str) -> Option<f64> {
        self.reward_components
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, v)| *v)
    }

    /// The diagnostic called `name`, if present.
    pub fn extra(&self, name: &str) -> Option<f64> {
        self.extras
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, v)| *v)
    }
}

/// The outcome of [`Env::step`].
#[derive(Debug, Clone, PartialEq)]
pub struct StepResult {
    /// The observation after the step.
    pub obs: Vec<f64>,
    /// The reward paid for this step (delayed when a [`crate::DelayedReward`] wraps the env).
    pub reward: f64,
    /// The episode ended in a terminal state of the MDP (target reached, robot fell).
    pub terminated: bool,
    /// The episode was cut short by something outside the MDP (a time limit). Both flags may be set.
    pub truncated: bool,
    /// Reward components, success and wrapper records.
    pub info: Info,
}

impl StepResult {
    /// Whether the episode is over (terminated or truncated).
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }

    /// The undelayed reward of this step: `info.dense_reward` when a delay wrapper set it, else `reward`.
    pub fn dense_reward(&self) -> f64 {
        self.info.dense_reward.unwrap_or(self.reward)
    }
}

/// A Gymnasium-style environment with box observation and action spaces.
///
/// `reset(Some(seed))` re-seeds the environment's own RNG (a `ChaCha8Rng`) and starts an episode;
/// `reset(None)` starts an episode continuing the RNG stream (a fresh environment's stream is seeded with 0).
/// `step` rejects actions of the wrong length or with NaN/inf components with an error, and errors when
/// called before the first reset or after the episode ended.
pub trait Env {
    /// A short identifier, e.g. `SparseReach-L10` or `Hopper-v5`.
    fn id(&self) -> &str;
    /// The observation space.
    fn observation_space(&self) -> &BoxSpace;
    /// The action space.
    fn action_space(&self) -> &BoxSpace;
    /// Starts a new episode and returns its first observation.
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>>;
    /// Applies `action` for one step.
    fn step(&mut self, action: &[f64]) -> Result<StepResult>;
    /// The time limit, when a [`crate::TimeLimit`] is in the stack.
    fn max_episode_steps(&self) -> Option<usize> {
        None
    }
    /// The env's whole dynamic state (position, RNG, step counters, …) for checkpoints, so that
    /// [`Env::restore`] on a freshly built env of the same kind continues the same stream of steps.
    ///
    /// The default says the env cannot be snapshotted (`EnvError::Snapshot`); every env of this crate
    /// implements it.
    fn snapshot(&self) -> Result<serde_json::Value> {
        Err(crate::EnvError::Snapshot {
            env: self.id().to_string(),
            message:
                "this environment does not support snapshots; checkpoint at episode boundaries or \
                      use an env that implements Env::snapshot"
                    .to_string(),
        })
    }
    /// Restores a state from [`Env::snapshot`] of an env built with the same constructor arguments.
    fn restore(&mut self, state: &serde_json::Value) -> Result<()> {
        let _ = state;
        Err(crate::EnvError::Snapshot {
            env: self.id().to_string(),
            message: "this environment does not support snapshots".to_string(),
        })
    }
}

/// Gymnasium's `reset(seed=…)`: a given seed restarts the env's generator from it, `None` continues its stream.
pub(crate) fn reseed(rng: &mut rand_chacha::ChaCha8Rng, seed: Option<u64>) {
    if let Some(s) = seed {
        *rng = rand::SeedableRng::seed_from_u64(s);
    }
}

/// Serialises `value` into a snapshot.
pub(crate) fn to_snapshot<T: serde::Serialize>(env: &str, value: &T) -> Result<serde_json::Value> {
    serde_json::to_value(value).map_err(|e| crate::EnvError::Snapshot {
        env: env.to_string(),
        message: format!("could not serialise the state: {e}"),
    })
}

/// Reads a snapshot back.
pub(crate) fn from_snapshot<T: serde::de::DeserializeOwned>(
    env: &str,
    state: &serde_json::Value,
) -> Result<T> {
    T::deserialize(state).map_err(|e| crate::EnvError::Snapshot {
        env: env.to_string(),
        message: format!(
            "the snapshot does not fit this env ({e}); restore a snapshot taken from an env built the same way"
        ),
    })
}

impl<E: Env + ?Sized> Env for Box<E> {
    fn id(&self) -> &str {
        (**self).id()
    }
    fn observation_space(&self) -> &BoxSpace {
        (**self).observation_space()
    }
    fn action_space(&self) -> &BoxSpace {
        (**self).action_space()
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>> {
        (**self).reset(seed)
    }
    fn step(&mut self, action: &[f64]) -> Result<StepResult> {
        (**self).step(action)
    }
    fn max_episode_steps(&self) -> Option<usize> {
        (**self).max_episode_steps()
    }
    fn snapshot(&self) -> Result<serde_json::Value> {
        (**self).snapshot()
    }
    fn restore(&mut self, state: &serde_json::Value) -> Result<()> {
        (**self).restore(state)
    }
}

/// Where an episode stands; used by the environments to refuse `step` outside an episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub(crate) enum Phase {
    NeverReset,
    Running,
    Over,
}

impl Phase {
    pub(crate) fn check(self, env: &str) -> Result<()> {
        match self {
            Phase::Running => Ok(()),
            Phase::NeverReset => Err(crate::EnvError::NeedsReset {
                env: env.to_string(),
                when: "before the first reset",
            }),
            Phase::Over => Err(crate::EnvError::NeedsReset {
                env: env.to_string(),
                when: "after the episode ended (terminated or truncated)",
            }),
        }
    }
}
