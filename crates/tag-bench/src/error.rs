//! The crate's error type.

use std::path::PathBuf;

/// Everything that can go wrong in `tag-bench`. Messages say what was wrong and how to fix it.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// A TOML file did not parse (syntax, an unknown field, a wrong type).
    #[error("{path}: {source}")]
    Toml {
        /// The file.
        path: PathBuf,
        /// The cause (it names the line and the field).
        #[source]
        source: toml::de::Error,
    },
    /// A JSON file or value did not parse.
    #[error("{what}: {source}")]
    Json {
        /// What was parsed.
        what: String,
        /// The cause.
        #[source]
        source: serde_json::Error,
    },
    /// A spec, preset or paper table is inconsistent.
    #[error("{file}: {message}")]
    Invalid {
        /// The file (or the option) at fault.
        file: String,
        /// What is wrong and how to fix it.
        message: String,
    },
    /// An unknown preset name.
    #[error("unknown preset `{name}`; the spec defines {known}")]
    UnknownPreset {
        /// The name asked for.
        name: String,
        /// The names the spec has, comma-separated.
        known: String,
    },
    /// An unknown algorithm id.
    #[error(
        "unknown algorithm `{0}`; known: vpg, ppo, ddpg, sac, tag-<learner>, tae-<learner>, gp, sacfd, gail-sac, vail-sac"
    )]
    UnknownAlgorithm(String),
    /// An algorithm that this build cannot run yet.
    #[error("{algorithm} is not available yet: {reason}")]
    NotAvailable {
        /// The algorithm's display name.
        algorithm: String,
        /// Why, and which issue brings it.
        reason: String,
    },
    /// A learner or the training loop failed.
    #[error("cell {cell}: {source}")]
    Agent {
        /// The cell id and label.
        cell: String,
        /// The cause.
        #[source]
        source: tag_agents::AgentError,
    },
    /// A teacher could not be built or asked.
    #[error("cell {cell}: {source}")]
    Policy {
        /// The cell id and label.
        cell: String,
        /// The cause.
        #[source]
        source: tag_policy::PolicyError,
    },
    /// An environment or the demonstrations failed.
    #[error("cell {cell}: {source}")]
    Env {
        /// The cell id and label.
        cell: String,
        /// The cause.
        #[source]
        source: tag_envs::EnvError,
    },
    /// A figure could not be drawn.
    #[error("figure {path}: {message}")]
    Plot {
        /// The PNG.
        path: PathBuf,
        /// The cause.
        message: String,
    },
    /// A worker thread panicked or could not be started.
    #[error("runner: {0}")]
    Runner(String),
}

/// `Result` with [`BenchError`].
pub type Result<T> = std::result::Result<T, BenchError>;

pub(crate) fn io_err(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> BenchError {
    let path = path.into();
    move |source| BenchError::Io { path, source }
}

pub(crate) fn read_to_string(path: &std::path::Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(io_err(path))
}

pub(crate) fn read_toml<T: serde::de::DeserializeOwned>(path: &std::path::Path) -> Result<T> {
    let text = read_to_string(path)?;
    toml::from_str(&text).map_err(|source| BenchError::Toml {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes `contents` to `path` through a temporary file and a rename, so that a killed run never leaves a
/// half-written file under the final name.
pub(crate) fn write_atomic(path: &std::path::Path, contents: &[u8]) -> Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    }
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, contents).map_err(io_err(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io_err(path))
}
