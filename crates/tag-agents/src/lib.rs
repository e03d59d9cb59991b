//! # tag-agents
//!
//! Learners on [candle](https://github.com/huggingface/candle) (CPU) and one training loop that wraps any of
//! them in TAG (Section IV-D/E, Algorithms 1 and 2). TAG-SAC on sparse-reach, from demonstrations to records:
//!
//! ```
//! use tag_agents::{Sac, SacConfig, TrainConfig, TrainOptions, train};
//! use tag_envs::{Demonstrations, Env, SparseReachExpert, sparse_reach};
//! use tag_policy::{GpTeacher, GpTeacherConfig, GuidedParams, GuidedPolicy, RewardShaping};
//!
//! // 50 expert state-action pairs, the GP teacher fitted on them (eqs. 9-14).
//! let mut env = sparse_reach(10)?;
//! let demos = Demonstrations::record(&mut env, &mut SparseReachExpert, 50, 0, "today", "doctest")?;
//! let teacher = GpTeacher::fit(&demos, &GpTeacherConfig::default())?;
//! // The guided policy of eq. 16 with the paper's β, T_gp, T_r, and δ = 0.1 (eq. 15).
//! let (low, high) = (env.action_space().low().to_vec(), env.action_space().high().to_vec());
//! let mut guided = GuidedPolicy::new(teacher, &GuidedParams::paper_sparse_reach(0.1), low, high, 0)?;
//!
//! let config = SacConfig { hidden: vec![64, 64], batch_size: 64, warmup_steps: 200, ..SacConfig::default() };
//! let space = env.action_space().clone();
//! let mut sac = Sac::new(env.observation_space().dim(), space.low(), space.high(), config)?;
//! let train_config = TrainConfig {
//!     epochs: 2,
//!     steps_per_epoch: 500,
//!     shaping: Some(RewardShaping { c: 1.0 }), // eq. 24, for value-based learners
//!     ..TrainConfig::default()
//! };
//! let (mut test_env, mut records) = (sparse_reach(10)?, Vec::new());
//! train(
//!     &mut sac,
//!     &mut env,
//!     TrainOptions::new(&mut test_env, &train_config, &mut records).guide(Some(&mut guided)),
//! )?;
//! assert_eq!(records.len(), 2);
//! assert!(records[0].guided_ratio > 0.0, "the teacher acted on some steps of the first epoch");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! What is here:
//!
//! * [`Agent`]: `select_action` (stochastic, training), `act_deterministic` (evaluation), `observe` a
//!   [`Transition`] (terminated and truncated kept apart), `update`;
//! * [`Ddpg`]: deterministic actor with Gaussian exploration noise, critic, Polyak targets;
//! * [`Sac`]: soft actor-critic with a tanh-squashed Gaussian actor, twin critics with Polyak targets and a
//!   learned temperature; [`ReplayBuffer`] with seeded sampling;
//! * [`Vpg`] and [`Ppo`]: policy-gradient learners ([`GaussianActorCritic`]: diagonal Gaussian policy with a
//!   state-independent log σ, state-value baseline, [`gae`]) trained on the guided policy's data without
//!   importance weights (eq. 22);
//! * two shells own collection, replay or rollout, the action box and checkpoints, so a learner writes only
//!   its networks and its gradient steps: [`OnPolicy`] ([`OnPolicyCore`]: VPG, PPO) and [`OffPolicy`]
//!   ([`OffPolicyCore`]: DDPG, SAC and the learning-from-demonstration baselines);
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
mod lfd;
pub mod nn;
mod offpolicy;
mod onpolicy;
mod policy_gradient;
mod ppo;
mod rollout;
mod sac;
mod sink;
mod train;
mod vpg;

pub use agent::{Agent, LearnerKind, Losses, Transition};
pub use buffer::{Batch, ReplayBuffer};
pub use checkpoint::{
    AgentState, CheckpointConfig, CheckpointInfo, Parts, StopFlag, checkpoint_epochs,
    inspect_checkpoint, peek_checkpoint,
};
pub use ddpg::{Ddpg, DdpgConfig, DdpgCore};
pub use error::{AgentError, MAX_LR, Result};
pub use expert::{PolicyMeta, SacPolicy};
pub use lfd::{
    AdversarialConfig, AdversarialCore, Bottleneck, DemoBuffer, Discriminator, DiscriminatorConfig,
    DiscriminatorStep, GailSac, SacFd, SacFdConfig, SacFdCore, VailSac, dual_step,
};
pub use offpolicy::{Acting, OffPolicy, OffPolicyCore, Schedule};
pub use onpolicy::{OnPolicy, OnPolicyCore, PolicyGradient, PolicyLoss};
pub use policy_gradient::{Common, GaussianActorCritic, gae};
pub use ppo::{Ppo, PpoConfig, PpoCore};
pub use rollout::{Rollout, RolloutTensors};
pub use sac::{Sac, SacConfig, SacCore};
pub use sink::{CSV_HEADER, RECORDS_CSV, RECORDS_JSONL, RecordFiles};
pub use train::{
    EpochHook, EpochRecord, Guide, RecordSink, TrainConfig, TrainOptions, evaluate, mean_std, train,
};
pub use vpg::{Vpg, VpgConfig, VpgCore};
