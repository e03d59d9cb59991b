#![doc = include_str!("../README.md")]
//!
//! ## What is here
//!
//! - [`Env`]: `reset(seed)` → observation, `step(action)` → [`StepResult`] (observation, reward,
//!   `terminated`, `truncated`, [`Info`]), with [`BoxSpace`] observation and action spaces.
//! - Wrappers: [`TimeLimit`], [`DelayedReward`] (delayed-MuJoCo rule), [`EpisodeStatistics`].
//! - [`SparseReach`] (Section V-A; our specification in `docs/environments.md`) and its scripted expert.
//! - [`Pendulum`] with Gymnasium's Pendulum-v1 dynamics.
//! - With the `mujoco` feature: Hopper, Walker2d and HalfCheetah with Gymnasium v5 semantics ([`mujoco`]).
//! - [`Demonstrations`]: state–action pairs with episode boundaries, returns and provenance, on disk as
//!   JSON Lines.

pub mod demos;
pub mod env;
pub mod error;
pub mod locomotion;
#[cfg(feature = "mujoco")]
pub mod mujoco;
pub mod pendulum;
pub mod space;
pub mod sparse_reach;
pub mod wrappers;

pub use demos::{DemoEpisode, Demonstrations, Expert, Provenance};
pub use env::{Env, EpisodeStats, Info, StepResult};
pub use error::{EnvError, Result};
pub use pendulum::{Pendulum, pendulum};
pub use space::{ActionBox, BoxSpace};
pub use sparse_reach::{
    Observation, SparseReach, SparseReachExpert, SparseReachFamily, SparseReachOptions,
    sparse_reach,
};
pub use wrappers::{DelayedReward, EpisodeStatistics, TimeLimit};
