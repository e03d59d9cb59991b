//! The crate's one error type.

use thiserror::Error;

/// Everything that can go wrong in `tag-agents`. Each message says what was wrong and how to fix it.
#[derive(Debug, Error)]
pub enum AgentError {
    /// A loss came out NaN or ±inf: the run stops (lower the learning rate, clip gradients, check rewards).
    #[error(
        "{learner}: the {loss} loss is {value} (not finite); lower the learning rate, set max_grad_norm, \
         or check the rewards and observations for huge or non-finite values"
    )]
    NonFiniteLoss {
        /// The learner, e.g. `SAC`.
        learner: &'static str,
        /// The loss, e.g. `critic`.
        loss: &'static str,
        /// The offending value.
        value: f64,
    },
    /// The run stopped because its [`crate::StopFlag`] was raised; the checkpoint of the epochs done is written.
    #[error(
        "stopped on request after {epochs_done} epochs, its checkpoint written; run it again to resume from there"
    )]
    Stopped {
        /// Epochs finished and checkpointed.
        epochs_done: usize,
    },
    /// An error raised during a given epoch of the training loop.
    #[error("epoch {epoch}: {source}")]
    InEpoch {
        /// The 0-based epoch.
        epoch: usize,
        /// What went wrong.
        #[source]
        source: Box<AgentError>,
    },
    /// A vector had the wrong length.
    #[error(
        "{what}: expected {expected} values, got {got}; pass one value per component of the space"
    )]
    Dimension {
        /// What was passed.
        what: &'static str,
        /// The expected length.
        expected: usize,
        /// The length received.
        got: usize,
    },
    /// A NaN or ±inf where a finite number is needed.
    #[error("{what} contains NaN or inf; pass finite numbers")]
    NonFinite {
        /// What was passed.
        what: &'static str,
    },
    /// A configuration value outside its allowed range.
    #[error("invalid configuration {name} = {value}: {hint}")]
    InvalidConfig {
        /// The field.
        name: &'static str,
        /// Its value, printed.
        value: String,
        /// What is allowed.
        hint: &'static str,
    },
    /// The replay buffer holds fewer transitions than were asked for.
    #[error(
        "replay buffer holds {len} transitions, cannot sample a batch of {batch}; observe more first"
    )]
    BufferTooSmall {
        /// Transitions stored.
        len: usize,
        /// Batch asked for.
        batch: usize,
    },
    /// An evaluation episode did not end.
    #[error(
        "an evaluation episode of {env} did not end within {limit} steps; wrap the test env in \
         tag_envs::TimeLimit or raise TrainConfig::max_eval_episode_steps"
    )]
    EvalEpisodeTooLong {
        /// The test env's id.
        env: String,
        /// The step limit.
        limit: usize,
    },
    /// A checkpoint was malformed or does not fit the learner.
    #[error("checkpoint: {0}")]
    Checkpoint(String),
    /// A learner that cannot be checkpointed was asked to.
    #[error("{learner} does not support checkpoints; train without a checkpoint directory")]
    CheckpointUnsupported {
        /// The learner's name.
        learner: &'static str,
    },
    /// A checkpoint file could not be read or written.
    #[error("{path}: {source}; check that the directory exists and is writable")]
    Io {
        /// The path involved.
        path: std::path::PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A record sink failed.
    #[error("record sink failed: {0}")]
    Sink(String),
    /// A tensor operation failed (a shape bug or an allocation failure).
    #[error("tensor operation failed: {0}")]
    Candle(#[from] candle_core::Error),
    /// The environment refused a reset or a step.
    #[error(transparent)]
    Env(#[from] tag_envs::EnvError),
    /// The guided policy refused a decision.
    #[error(transparent)]
    Policy(#[from] tag_policy::PolicyError),
}

/// `Result` with [`AgentError`].
pub type Result<T> = std::result::Result<T, AgentError>;

/// `Err(NonFinite)` when any value of `xs` is NaN or ±inf.
pub(crate) fn check_finite(what: &'static str, xs: &[f64]) -> Result<()> {
    if xs.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(AgentError::NonFinite { what })
    }
}

/// `Err(InvalidConfig)` naming the first field of `fields` (name, value) that is not finite and ≥ 0.
pub(crate) fn check_non_negative(fields: &[(&'static str, f64)]) -> Result<()> {
    match fields.iter().find(|(_, x)| !(x.is_finite() && *x >= 0.0)) {
        Some(&(name, x)) => Err(AgentError::InvalidConfig {
            name,
            value: x.to_string(),
            hint: "must be finite and >= 0",
        }),
        None => Ok(()),
    }
}

/// `Err(Dimension)` when `xs.len() != expected`.
pub(crate) fn check_len(what: &'static str, xs: &[f64], expected: usize) -> Result<()> {
    if xs.len() == expected {
        Ok(())
    } else {
        Err(AgentError::Dimension {
            what,
            expected,
            got: xs.len(),
        })
    }
}

/// The spaces every learner needs: `obs_dim ≥ 1` and a bounded action box with `low < high` in every component.
/// Returns the action dimension.
pub(crate) fn check_spaces(
    learner: &str,
    obs_dim: usize,
    low: &[f64],
    high: &[f64],
) -> Result<usize> {
    let act_dim = low.len();
    check_len("action space high", high, act_dim)?;
    check_finite("action space low", low)?;
    check_finite("action space high", high)?;
    if act_dim == 0 || obs_dim == 0 || low.iter().zip(high).any(|(l, h)| l >= h) {
        return Err(AgentError::InvalidConfig {
            name: "spaces",
            value: format!("{learner}: obs_dim {obs_dim}, low {low:?}, high {high:?}"),
            hint: "a learner needs obs_dim >= 1 and a bounded action box with low < high in every component",
        });
    }
    Ok(act_dim)
}

/// The largest learning rate a learner takes. Adam's step is about `lr` per parameter whatever the gradient's
/// scale, so above 1 the weights leave the range any loss here stays finite in within a few updates (the paper
/// uses 1e-3); refusing it at construction beats a non-finite loss mid-run.
pub const MAX_LR: f64 = 1.0;
/// The widest hidden layer a learner builds: the tables use 64 and 256. A width-w layer's weights are w² f32s
/// and Adam keeps two more copies, so 65 536 is 48 GiB a layer, past any machine this runs on, while a typo
/// such as 1e8 would abort on allocation instead of failing with a message.
pub const MAX_HIDDEN_WIDTH: usize = 65_536;
/// The most hidden layers a learner builds: the tables use 2.
pub const MAX_HIDDEN_LAYERS: usize = 64;
/// The most gradient steps per observed transition (and per `update_every` transitions, each): the tables use
/// 1, ensemble methods such as REDQ 20; 10⁹ would run for ever without a word.
pub const MAX_UPDATES_PER_STEP: usize = 1000;

/// A learner's config whose every field can be checked before any learner is built: a grid checks its cells'
/// configs as it expands, so a bad value fails before any cell runs rather than when its cell starts.
pub trait CheckedConfig {
    /// Every field in range (what the learner's constructor checks first), the error naming the field.
    fn validate(&self) -> Result<()>;
}

/// The hyperparameters every learner shares: Adam's learning rate (in (0, [`MAX_LR`]]), γ ∈ [0, 1], at least one
/// hidden width, each ≥ 1, and an optional gradient-norm clip (finite, > 0).
pub(crate) fn check_network(
    lr: f64,
    gamma: f64,
    hidden: &[usize],
    max_grad_norm: Option<f64>,
) -> Result<()> {
    let bad = |name, value: f64, hint| AgentError::InvalidConfig {
        name,
        value: value.to_string(),
        hint,
    };
    if !(lr > 0.0 && lr <= MAX_LR) {
        return Err(bad(
            "lr",
            lr,
            "the learning rate must lie in (0, 1]; above 1 Adam's steps make the losses overflow (the paper uses \
             1e-3)",
        ));
    }
    if !(0.0..=1.0).contains(&gamma) {
        return Err(bad("gamma", gamma, "gamma must lie in [0, 1]"));
    }
    if hidden.is_empty() || hidden.contains(&0) {
        return Err(AgentError::InvalidConfig {
            name: "hidden",
            value: format!("{hidden:?}"),
            hint: "give at least one hidden width, each >= 1",
        });
    }
    if hidden.len() > MAX_HIDDEN_LAYERS || hidden.iter().any(|w| *w > MAX_HIDDEN_WIDTH) {
        return Err(AgentError::InvalidConfig {
            name: "hidden",
            value: format!("{hidden:?}"),
            hint: "at most 64 hidden layers, each at most 65536 wide (MAX_HIDDEN_LAYERS, MAX_HIDDEN_WIDTH: \
                   a wider layer's weights and Adam's moments pass 48 GiB; the tables use 64-64 and 256-256)",
        });
    }
    if let Some(g) = max_grad_norm
        && !(g.is_finite() && g > 0.0)
    {
        return Err(bad("max_grad_norm", g, "the clip must be finite and > 0"));
    }
    Ok(())
}
