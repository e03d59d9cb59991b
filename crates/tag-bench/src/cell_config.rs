//! A cell's config (everything that determines its result, resolved) and its stable id: the SHA-256 of the
//! config's canonical JSON.

use serde::{Deserialize, Serialize};
use tag_agents::TrainConfig;
use tag_envs::SparseReachOptions;
use tag_policy::GpTeacherConfig;

use crate::error::{BenchError, Result, check_finite};
use crate::learner::LearnerConfig;
use crate::method::{Method, TeacherKind};
use tag_io::sha256_hex;

/// The teacher part of a cell's config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TeacherConfig {
    /// GP or Euclidean.
    pub kind: TeacherKind,
    /// Demonstrations, relative to the workspace root.
    pub demos: String,
    /// SHA-256 (hex) of the demonstrations file's bytes: a cell id follows the file's content, not its name,
    /// and a cell refuses to run when the file changed after the grid was expanded.
    pub demos_sha256: String,
    /// β of eq. 16.
    pub beta: f64,
    /// T_gp of eq. 16.
    pub t_gp: f64,
    /// T_r of eq. 16.
    pub t_r: f64,
    /// δ of eq. 15.
    pub delta: f64,
    /// T_eu of eq. 25 (Euclidean teacher only).
    pub t_eu: Option<f64>,
    /// How the GP teacher is built and fitted (GP teacher only).
    pub gp: Option<GpTeacherConfig>,
}

/// Everything that determines a cell's result, resolved: defaults filled in, input files by content. Its
/// canonical JSON is hashed into the cell id, so a cell on disk is reused only when all of it is unchanged.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, try_from = "StoredCellConfig")]
pub struct CellConfig {
    /// The method, serialised as its algorithm id (e.g. `tag-sac`).
    pub algorithm: Method,
    /// Env: a sparse-reach family (`sparse-reach`, `sparse-reach-fixed`) at `size`, or a named env
    /// (`delayed-hopper`, …).
    pub env: String,
    /// Arena size L of a sparse-reach cell; 0, and then outside the hash, for a named env.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub size: u32,
    /// Seed of the learner, the guided policy and the training env (`train.train_seed`).
    pub seed: u64,
    /// The training loop's config as run, every field (`epochs = 0` for the teacher alone, which only
    /// evaluates: it uses `eval_episodes` and `eval_seed`). Eq. 24's c is `train.shaping`.
    pub train: TrainConfig,
    /// The learner's config as built, defaults included ([`crate::learner::LearnerEntry::resolve_config`]);
    /// none for the teacher alone.
    pub learner: Option<LearnerConfig>,
    /// The teacher, when the method has one.
    pub teacher: Option<TeacherConfig>,
    /// The demonstrations a learning-from-demonstration learner learns from (absent, and so outside the
    /// hash, for every other method).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub demos: Option<DemoFile>,
    /// Sparse-reach options of a reading (observation, time limit, reach radius); absent, and so outside the
    /// hash, for the tables' env.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub env_options: Option<SparseReachOptions>,
}

/// A [`CellConfig`] as a `summary.json` stores it: the learner's config is read by the entry of the cell's
/// algorithm, which knows its type.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct StoredCellConfig {
    algorithm: Method,
    env: String,
    #[serde(default)]
    size: u32,
    seed: u64,
    train: TrainConfig,
    learner: Option<serde_json::Value>,
    teacher: Option<TeacherConfig>,
    #[serde(default)]
    demos: Option<DemoFile>,
    #[serde(default)]
    env_options: Option<SparseReachOptions>,
}

impl TryFrom<StoredCellConfig> for CellConfig {
    type Error = String;

    fn try_from(c: StoredCellConfig) -> std::result::Result<Self, String> {
        let learner = match (c.learner, c.algorithm.trained()) {
            (None, _) => None,
            (Some(v), Some(entry)) => Some(
                entry
                    .read_config(v)
                    .map_err(|e| format!("the learner's config is not {}'s: {e}", entry.name))?,
            ),
            (Some(_), None) => return Err(format!("{} trains no learner", c.algorithm.name())),
        };
        Ok(CellConfig {
            algorithm: c.algorithm,
            env: c.env,
            size: c.size,
            seed: c.seed,
            train: c.train,
            learner,
            teacher: c.teacher,
            demos: c.demos,
            env_options: c.env_options,
        })
    }
}

/// A demonstrations file, by path and content.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DemoFile {
    /// Relative to the workspace root.
    pub path: String,
    /// SHA-256 (hex) of its bytes.
    pub sha256: String,
}

impl CellConfig {
    /// The canonical JSON: object keys sorted, no whitespace. `Err` when a float is not finite (JSON would
    /// hold it as `null`, and two different configs would hash alike).
    pub fn canonical_json(&self) -> Result<String> {
        self.check()?;
        let v = serde_json::to_value(self).map_err(|source| BenchError::Json {
            what: "cell config".into(),
            source,
        })?;
        let mut out = String::new();
        write_canonical(&v, &mut out);
        Ok(out)
    }

    /// The stable id: the first 16 hex digits of SHA-256 over the canonical JSON.
    pub fn id(&self) -> Result<String> {
        let mut digest = sha256_hex(self.canonical_json()?.as_bytes());
        digest.truncate(16);
        Ok(digest)
    }

    /// The method.
    pub fn method(&self) -> Method {
        self.algorithm
    }

    /// Env steps of the whole run.
    pub fn total_steps(&self) -> usize {
        self.train.epochs * self.train.steps_per_epoch
    }

    /// Epoch records a finished cell has: one per epoch, one for the teacher alone's evaluation.
    pub fn expected_records(&self) -> usize {
        self.train.epochs.max(1)
    }

    /// The table row the cell belongs to, as the paper's table files name it (`data/paper/table-N.toml`):
    /// `sparse-reach-L` for a sparse-reach cell of either family, the env id for a named env.
    pub fn row(&self) -> String {
        row_of(&self.env, self.size)
    }

    /// The row in a label: `L=10`, or the named env.
    pub fn row_label(&self) -> String {
        row_label(&self.env, self.size)
    }

    /// Checks what the id cannot see: non-finite floats in the typed parts, a learner config that is not a JSON
    /// object of finite numbers, and `seed` equal to the loop's `train_seed`.
    fn check(&self) -> Result<()> {
        let what = format!(
            "cell {} {} seed {}",
            self.algorithm,
            self.row_label(),
            self.seed
        );
        check_finite(&format!("{what}: train"), &self.train)?;
        if let Some(t) = &self.teacher {
            check_finite(&format!("{what}: teacher"), t)?;
        }
        if self.train.train_seed != self.seed {
            return Err(BenchError::Invalid {
                file: what,
                message: format!(
                    "train.train_seed {} differs from the cell's seed {}",
                    self.train.train_seed, self.seed
                ),
            });
        }
        Ok(())
    }
}

fn is_zero(n: &u32) -> bool {
    *n == 0
}

fn write_canonical(v: &serde_json::Value, out: &mut String) {
    match v {
        serde_json::Value::Object(m) => {
            let mut keys: Vec<&String> = m.keys().collect();
            keys.sort();
            out.push('{');
            for (i, k) in keys.iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                out.push_str(&serde_json::Value::String((*k).clone()).to_string());
                out.push(':');
                write_canonical(&m[*k], out);
            }
            out.push('}');
        }
        serde_json::Value::Array(a) => {
            out.push('[');
            for (i, x) in a.iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                write_canonical(x, out);
            }
            out.push(']');
        }
        other => out.push_str(&other.to_string()),
    }
}

/// One cell of a grid.
#[derive(Clone, Debug, PartialEq)]
pub struct Cell {
    /// The stable id ([`CellConfig::id`]).
    pub id: String,
    /// The config.
    pub config: CellConfig,
}

impl Cell {
    /// Wraps a config; `Err` when it cannot be hashed ([`CellConfig::id`]).
    pub fn new(config: CellConfig) -> Result<Self> {
        Ok(Self {
            id: config.id()?,
            config,
        })
    }

    /// A short label, e.g. `TAG-SAC L=10 seed 0` or `SAC delayed-hopper seed 1`.
    pub fn label(&self) -> String {
        let name = self.config.algorithm.name();
        format!(
            "{name} {} seed {}",
            self.config.row_label(),
            self.config.seed
        )
    }
}

/// The row of a table an (env, size) belongs to: `sparse-reach-L` for either sparse-reach family, the env id
/// for a named env (size 0). The paper's table files key their rows so.
pub fn row_of(env: &str, size: u32) -> String {
    if size == 0 {
        env.to_string()
    } else {
        format!("sparse-reach-{size}")
    }
}

/// The row in a label ([`CellConfig::row_label`]).
pub(crate) fn row_label(env: &str, size: u32) -> String {
    if size == 0 {
        env.to_string()
    } else {
        format!("L={size}")
    }
}
