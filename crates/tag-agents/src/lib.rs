#![doc = include_str!("../README.md")]
//!
//! ## What is here
//!
//! * [`Agent`]: `select_action` (stochastic, training), `act_deterministic` (evaluation), `observe` a
//!   [`Transition`] (terminated and truncated kept apart), `update`;
//! * [`Ddpg`]: deterministic actor with Gaussian exploration noise, critic, Polyak targets; [`Td3`]: DDPG with
//!   twin critics, target policy smoothing and delayed actor updates (not in the paper);
//! * [`Sac`]: soft actor-critic with a tanh-squashed Gaussian actor, twin critics with Polyak targets and a
//!   learned temperature; [`ReplayBuffer`] with seeded sampling;
//! * [`Vpg`] and [`Ppo`]: policy-gradient learners ([`GaussianActorCritic`]: diagonal Gaussian policy with a
//!   state-independent log σ, state-value baseline, [`gae`]) trained on the guided policy's data without
//!   importance weights (eq. 22);
//! * two shells own collection, replay or rollout, the action box and checkpoints, so a learner writes only
//!   its networks and its gradient steps: [`OnPolicy`] ([`OnPolicyCore`]: VPG, PPO) and [`OffPolicy`]
//!   ([`OffPolicyCore`]: DDPG, TD3, SAC and the learning-from-demonstration baselines);
//! * [`train`]: epochs of N env steps, an optional [`Guide`] (`tag_policy::GuidedPolicy`, eq. 16), reward
//!   shaping (eq. 24) for value-based learners, deterministic evaluation after every epoch (κ for the T_r gate),
//!   one [`EpochRecord`] per epoch to a [`RecordSink`], all set in one [`TrainOptions`];
//! * with [`TrainOptions::checkpoint`] the same loop is resumable: weights as safetensors, optimiser moments, replay
//!   buffer, RNG states, loop position and the training env's snapshot beside them, written atomically
//!   ([`CheckpointConfig`]); [`RecordFiles`] writes the records (`records.csv`, `records.jsonl`) and drops those past a checkpoint on resume;
//! * [`nn`]: MLPs initialised from a seeded `ChaCha8Rng` (candle's CPU RNG cannot be seeded), Polyak averaging,
//!   gradient-norm clipping.
//!
//! Choices the paper leaves open are in `docs/agents.md`.

mod agent;
mod buffer;
mod checkpoint;
mod ddpg;
mod error;
mod expert;
mod host;
/// The host path's matrix products, public only for the measurements that time them: not a stable API.
#[doc(hidden)]
pub mod kernels;
mod lfd;
pub mod nn;
mod offpolicy;
mod onpolicy;
mod policy_gradient;
mod ppo;
mod rollout;
mod sac;
mod sink;
mod state;
mod td3;
#[cfg(test)]
mod testing;
mod train;
mod train_config;
mod vpg;

pub use agent::{Agent, LearnerKind, Losses, Transition};
pub use buffer::{Batch, ReplayBuffer};
pub use checkpoint::{
    CheckpointConfig, CheckpointInfo, StopFlag, checkpoint_epochs, inspect_checkpoint,
    peek_checkpoint,
};
pub use ddpg::{Ddpg, DdpgConfig, DdpgCore};
pub use error::{
    AgentError, CheckedConfig, MAX_HIDDEN_LAYERS, MAX_HIDDEN_WIDTH, MAX_LR, MAX_UPDATES_PER_STEP,
    Result,
};
pub use expert::{PolicyMeta, SacPolicy};
pub use lfd::{
    AdversarialConfig, AdversarialCore, AdversarialSac, Bottleneck, DemoBuffer, Discriminator,
    DiscriminatorConfig, DiscriminatorStep, SacFd, SacFdConfig, SacFdCore, dual_step,
};
pub use offpolicy::{Acting, OffPolicy, OffPolicyCore, Schedule};
pub use onpolicy::{OnPolicy, OnPolicyCore, PolicyGradient, PolicyLoss};
pub use policy_gradient::{Common, GaussianActorCritic, gae};
pub use ppo::{Ppo, PpoConfig, PpoCore};
pub use rollout::{Rollout, RolloutTensors};
pub use sac::{Sac, SacConfig, SacCore};
pub use sink::{
    CSV_HEADER, EpochRecord, RECORDS_CSV, RECORDS_JSONL, RecordFiles, RecordSink, mean_std,
    records_sha256,
};
pub use state::{AgentState, Parts, TensorMap};
pub use td3::{Td3, Td3Config, Td3Core};
pub use train::{EpochHook, Guide, TrainOptions, evaluate, train};
pub use train_config::TrainConfig;
pub use vpg::{Vpg, VpgConfig, VpgCore};
