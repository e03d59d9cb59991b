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
        "unknown algorithm `{given}`; an algorithm is `gp`, a learner, or `tag-` or `tae-` and a learner; the \
         learners: {learners}"
    )]
    UnknownAlgorithm {
        /// The id given.
        given: String,
        /// The registry's learner ids, comma-separated.
        learners: String,
    },
    /// Something a cell needs that this build cannot run (a MuJoCo env without the `mujoco` feature).
    #[error("{what} is not available in this build: {reason}")]
    NotAvailable {
        /// What: a method's display name, or an env (`delayed-hopper`).
        what: String,
        /// Why.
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
    /// Another run holds the results directory.
    #[error(
        "{}: another reproduce-table run is writing here, {holder}; wait for it to finish, or give this run \
         another --out",
        dir.display()
    )]
    Locked {
        /// The results directory.
        dir: std::path::PathBuf,
        /// Who holds it.
        holder: String,
    },
    /// A worker thread panicked or could not be started.
    #[error("runner: {0}")]
    Runner(String),
    /// Slurm is missing, refused a request, or said something unexpected.
    #[error("slurm: {message}")]
    Slurm {
        /// What went wrong and what to do.
        message: String,
    },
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

/// Reads a TOML file into `T`. Every float in it must be finite: TOML allows `nan` and `inf`, but no spec,
/// paper table or expected file has a use for them, and JSON (the cell ids, `summary.json`) cannot hold them.
pub(crate) fn read_toml<T: serde::de::DeserializeOwned>(path: &std::path::Path) -> Result<T> {
    let text = read_to_string(path)?;
    let toml_err = |source| BenchError::Toml {
        path: path.to_path_buf(),
        source,
    };
    let doc: toml::Table = toml::from_str(&text).map_err(toml_err)?;
    if let Some((field, x)) = non_finite(&doc, "") {
        return Err(BenchError::Invalid {
            file: path.display().to_string(),
            message: format!("{field} = {x}: every number must be finite; give a finite value"),
        });
    }
    toml::from_str(&text).map_err(toml_err)
}

/// The first non-finite float of a TOML table, with its dotted path (`tag.shaping_c`, `rows[2].mean[1]`).
pub(crate) fn non_finite(t: &toml::Table, prefix: &str) -> Option<(String, f64)> {
    fn walk(v: &toml::Value, path: String) -> Option<(String, f64)> {
        match v {
            toml::Value::Float(x) if !x.is_finite() => Some((path, *x)),
            toml::Value::Table(t) => non_finite(t, &path),
            toml::Value::Array(a) => a
                .iter()
                .enumerate()
                .find_map(|(i, x)| walk(x, format!("{path}[{i}]"))),
            _ => None,
        }
    }
    t.iter().find_map(|(k, v)| {
        let path = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        walk(v, path)
    })
}

/// `Err` naming `what` when a value serialised from `x` holds a non-finite float (checked through TOML, which,
/// unlike JSON, keeps NaN and ±inf). Used before a value is hashed or written as JSON, where NaN would become
/// `null`.
pub(crate) fn check_finite<T: serde::Serialize>(what: &str, x: &T) -> Result<()> {
    let v = toml::Value::try_from(x).map_err(|e| BenchError::Invalid {
        file: what.to_string(),
        message: format!("could not check the value for non-finite numbers: {e}"),
    })?;
    let found = match &v {
        toml::Value::Table(t) => non_finite(t, what),
        toml::Value::Float(x) if !x.is_finite() => Some((what.to_string(), *x)),
        _ => None,
    };
    match found {
        Some((field, x)) => Err(BenchError::Invalid {
            file: what.to_string(),
            message: format!("{field} = {x}: must be a finite number"),
        }),
        None => Ok(()),
    }
}

/// Writes `contents` to `path` atomically ([`tag_io::write_atomic`]: temporary file, fsync, rename, fsync
/// of the directory), so that a killed run or a full disk never leaves a half-written file under the final
/// name.
pub(crate) fn write_atomic(path: &std::path::Path, contents: &[u8]) -> Result<()> {
    tag_io::write_atomic(path, contents).map_err(io_err(path))
}
