//! The grid: a spec and a preset expand into cells (algorithm × env × seed), each with a stable id.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::error::{BenchError, Result};
use crate::spec::{ExperimentSpec, Method, NetworkSpec, TeacherKind};

/// The teacher part of a cell's config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TeacherConfig {
    /// GP or Euclidean.
    pub kind: TeacherKind,
    /// Demonstrations, relative to the workspace root.
    pub demos: String,
    /// β.
    pub beta: f64,
    /// T_gp.
    pub t_gp: f64,
    /// T_r.
    pub t_r: f64,
    /// δ.
    pub delta: f64,
    /// T_eu (Euclidean teacher only).
    pub t_eu: Option<f64>,
    /// c of eq. 24 (value-based learners only).
    pub shaping_c: Option<f64>,
}

/// Everything that determines a cell's result. Its canonical JSON is hashed into the cell id.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CellConfig {
    /// Algorithm id, e.g. `tag-sac`.
    pub algorithm: String,
    /// Env family, `sparse-reach`.
    pub env: String,
    /// Arena size L.
    pub size: u32,
    /// Seed of the learner, the guided policy and the training env.
    pub seed: u64,
    /// Epochs (0 for the teacher alone, which only evaluates).
    pub epochs: usize,
    /// Env steps per epoch.
    pub steps_per_epoch: usize,
    /// Evaluation episodes per epoch.
    pub eval_episodes: usize,
    /// Evaluation episode i is reset with `eval_seed + i`.
    pub eval_seed: u64,
    /// Network sizes (none for the teacher alone).
    pub network: Option<NetworkSpec>,
    /// Extra learner fields (merged into the learner's config).
    pub learner: BTreeMap<String, serde_json::Value>,
    /// The teacher, when the method has one.
    pub teacher: Option<TeacherConfig>,
}

impl CellConfig {
    /// The canonical JSON: object keys sorted, no whitespace.
    pub fn canonical_json(&self) -> String {
        let v = serde_json::to_value(self).unwrap_or(serde_json::Value::Null);
        let mut out = String::new();
        write_canonical(&v, &mut out);
        out
    }

    /// The stable id: the first 16 hex digits of SHA-256 over the canonical JSON.
    pub fn id(&self) -> String {
        let digest = Sha256::digest(self.canonical_json().as_bytes());
        digest[..8].iter().map(|b| format!("{b:02x}")).collect()
    }

    /// The method.
    pub fn method(&self) -> Result<Method> {
        Method::parse(&self.algorithm)
    }

    /// Env steps of the whole run.
    pub fn total_steps(&self) -> usize {
        self.epochs * self.steps_per_epoch
    }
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
    /// Wraps a config.
    pub fn new(config: CellConfig) -> Self {
        Self {
            id: config.id(),
            config,
        }
    }

    /// A short label, e.g. `TAG-SAC L=10 seed 0`.
    pub fn label(&self) -> String {
        let name = Method::parse(&self.config.algorithm)
            .map(|m| m.name())
            .unwrap_or_else(|_| self.config.algorithm.clone());
        format!("{name} L={} seed {}", self.config.size, self.config.seed)
    }
}

/// Options that change a grid without a spec edit.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GridOverrides {
    /// Replaces the preset's number of seeds.
    pub seeds: Option<u32>,
    /// Replaces the preset's epochs (timing probes; changes the cell ids).
    pub epochs: Option<usize>,
    /// Replaces the spec's env family (`sparse-reach-fixed`: the fixed-target reading; changes the cell ids and,
    /// through `{env}` in `tag.demos`, the demonstrations).
    pub env: Option<String>,
}

/// The env of a cell: family (`sparse-reach` or `sparse-reach-fixed`) and size L, with its time limit.
pub fn make_env(
    family: &str,
    size: u32,
) -> std::result::Result<tag_envs::TimeLimit<tag_envs::SparseReach>, tag_envs::EnvError> {
    tag_envs::SparseReachFamily::parse(family)?.make(size)
}

/// The max episode length of sparse-reach L (its `TimeLimit`, 2L steps; the same in both families).
pub fn sparse_reach_max_steps(size: u32) -> Result<usize> {
    use tag_envs::Env;
    let env = tag_envs::sparse_reach(size).map_err(|e| BenchError::Env {
        cell: format!("sparse-reach L={size}"),
        source: e,
    })?;
    env.max_episode_steps().ok_or_else(|| BenchError::Invalid {
        file: "sparse-reach".into(),
        message: format!("L={size} has no time limit"),
    })
}

/// Expands `spec` at `preset` into its cells, in spec order (algorithm, size, seed).
pub fn expand(spec: &ExperimentSpec, preset: &str, over: &GridOverrides) -> Result<Vec<Cell>> {
    let p = spec.preset(preset)?;
    let algorithms = p.algorithms.as_ref().unwrap_or(&spec.algorithms);
    let sizes = p.sizes.as_ref().unwrap_or(&spec.sizes);
    let seeds = over.seeds.unwrap_or(p.seeds);
    if seeds == 0 {
        return Err(BenchError::Invalid {
            file: "--seeds".into(),
            message: "give at least 1 seed".into(),
        });
    }
    let network = p.network.clone().unwrap_or_else(|| spec.network.clone());
    let env = over.env.as_deref().unwrap_or(&spec.env);
    make_env(env, 2).map_err(|e| BenchError::Invalid {
        file: "--env".into(),
        message: e.to_string(),
    })?;
    let mut cells = Vec::new();
    for a in algorithms {
        let method = Method::parse(a)?;
        for &size in sizes {
            let max_steps = sparse_reach_max_steps(size)?;
            for k in 0..seeds as u64 {
                let seed = p.first_seed + k;
                let teacher = method.teacher().map(|kind| TeacherConfig {
                    kind,
                    demos: spec
                        .tag
                        .demos
                        .replace("{env}", env)
                        .replace("{size}", &size.to_string()),
                    beta: spec.tag.beta,
                    t_gp: spec.tag.t_gp,
                    t_r: spec.tag.t_r,
                    delta: spec.tag.delta,
                    t_eu: (kind == TeacherKind::Euclidean).then_some(spec.tag.t_eu),
                    shaping_c: match method.learner() {
                        Some(l)
                            if crate::runner::value_based(l) && method != Method::TeacherOnly =>
                        {
                            Some(spec.tag.shaping_c)
                        }
                        _ => None,
                    },
                });
                let learner = match method.learner() {
                    Some(l) if method != Method::TeacherOnly => {
                        let mut m: BTreeMap<String, serde_json::Value> = BTreeMap::new();
                        for table in [spec.learners.get(l.id()), p.learners.get(l.id())]
                            .into_iter()
                            .flatten()
                        {
                            for (k, v) in table {
                                let v =
                                    serde_json::to_value(v).map_err(|source| BenchError::Json {
                                        what: format!("learners.{}.{k}", l.id()),
                                        source,
                                    })?;
                                m.insert(k.clone(), v);
                            }
                        }
                        m
                    }
                    _ => BTreeMap::new(),
                };
                let teacher_only = method == Method::TeacherOnly;
                cells.push(Cell::new(CellConfig {
                    algorithm: method.id(),
                    env: env.to_string(),
                    size,
                    seed,
                    epochs: if teacher_only {
                        0
                    } else {
                        over.epochs.unwrap_or(p.epochs)
                    },
                    steps_per_epoch: if teacher_only {
                        0
                    } else {
                        p.steps_per_epoch_factor * max_steps
                    },
                    eval_episodes: p.eval_episodes,
                    eval_seed: 1_000_000_000 + 1000 * seed,
                    network: (!teacher_only).then(|| network.clone()),
                    learner,
                    teacher,
                }));
            }
        }
    }
    Ok(cells)
}
