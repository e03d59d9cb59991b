//! The crate's one error type.

use std::path::PathBuf;

/// Everything that can go wrong in `tag-envs`. Each message says what was wrong and how to fix it.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    /// An action (or state) had the wrong number of components.
    #[error(
        "{what} has {got} components but {expected} were expected; pass a slice of length {expected}"
    )]
    Dimension {
        /// What was being checked (e.g. "action for SparseReach-L10").
        what: String,
        /// The length the space requires.
        expected: usize,
        /// The length that was passed.
        got: usize,
    },
    /// An action (or state) component was NaN or infinite.
    #[error(
        "{what}: component {index} is {value}, not a finite number; pass finite values (check the policy output for NaN/inf)"
    )]
    NonFinite {
        /// What was being checked.
        what: String,
        /// Index of the offending component.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// `step` was called before the first `reset` or after the episode ended.
    #[error("{env}: step called {when}; call reset() to start a new episode first")]
    NeedsReset {
        /// The environment's id.
        env: String,
        /// "before the first reset" or "after the episode ended (terminated or truncated)".
        when: &'static str,
    },
    /// A constructor argument was out of range.
    #[error("invalid configuration: {0}")]
    Config(String),
    /// A demonstrations file could not be parsed or failed validation.
    #[error("{path}: line {line}: {message}")]
    Demo {
        /// The file, or the `origin` name given to `Demonstrations::parse`.
        path: String,
        /// 1-based line number of the bad record (0 when the problem is the file as a whole).
        line: usize,
        /// What was wrong and how to fix it.
        message: String,
    },
    /// A file could not be read or written.
    #[error("{path}: {source}; check that the path exists and is readable/writable")]
    Io {
        /// The path involved.
        path: PathBuf,
        /// The underlying I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A state snapshot could not be taken or restored (checkpoints).
    #[error("{env}: snapshot: {message}")]
    Snapshot {
        /// The environment's id.
        env: String,
        /// What was wrong and how to fix it.
        message: String,
    },
    /// MuJoCo could not load or run a model.
    #[error("MuJoCo: {0}")]
    Mujoco(String),
}

/// Shorthand for `Result<T, EnvError>`.
pub type Result<T> = std::result::Result<T, EnvError>;

/// Checks that `values` has `expected` finite components.
pub(crate) fn check_vector(
    what: &dyn Fn() -> String,
    values: &[f64],
    expected: usize,
) -> Result<()> {
    if values.len() != expected {
        return Err(EnvError::Dimension {
            what: what(),
            expected,
            got: values.len(),
        });
    }
    if let Some((index, &value)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(EnvError::NonFinite {
            what: what(),
            index,
            value,
        });
    }
    Ok(())
}
