//! The training loop's settings, saved in every checkpoint's manifest (a resumed run must be the same run).

use serde::{Deserialize, Serialize};
use tag_policy::RewardShaping;

/// Loop settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Epochs to run.
    pub epochs: usize,
    /// Env steps per epoch N (paper: 10 × the max episode length on sparse-reach; 5000 on MuJoCo).
    pub steps_per_epoch: usize,
    /// Evaluation episodes after each epoch (paper protocol, Fig. 5: 10).
    pub eval_episodes: usize,
    /// Seed of the training env's first reset (later resets continue its stream).
    pub train_seed: u64,
    /// Evaluation episode i of every epoch is reset with `eval_seed + i` (the same starts every epoch).
    pub eval_seed: u64,
    /// Guard against test envs without a time limit.
    pub max_eval_episode_steps: usize,
    /// Eq. 24 bonus c, applied only for value-based learners and only when a guide is given.
    pub shaping: Option<RewardShaping>,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            epochs: 10,
            steps_per_epoch: 1000,
            eval_episodes: 10,
            train_seed: 0,
            eval_seed: 1_000_000_000,
            max_eval_episode_steps: 100_000,
            shaping: None,
        }
    }
}
