//! The grid: a spec and a preset expand into cells (algorithm × env × seed), each with a stable id.

use std::collections::BTreeMap;

use std::path::Path;

use serde::{Deserialize, Serialize};
use tag_agents::TrainConfig;
use tag_envs::locomotion::Locomotion;
use tag_envs::{Demonstrations, Env, SparseReachOptions};
use tag_policy::{GpTeacherConfig, RewardShaping};

use crate::error::{BenchError, Result, check_finite, io_err};
use crate::spec::{ExperimentSpec, MAX_EPOCHS, MAX_SEEDS, Method, TeacherKind};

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
#[serde(deny_unknown_fields)]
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
    /// The learner's config as built, defaults included ([`crate::learner::resolve_config`]); none for the
    /// teacher alone.
    pub learner: Option<serde_json::Value>,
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
    /// A reading of the paper's setup ([`crate::spec::Reading`], `data/readings/<name>.toml`): its learner
    /// fields go over the spec's and the preset's, for every method (changes the cell ids of the learners it
    /// touches).
    pub reading: Option<String>,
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

/// The env of a cell: a sparse-reach family at size L (with its time limit of 2L steps), or a named env
/// (size 0): the paper's delayed MuJoCo robot, Gymnasium's v5 env with its 1000-step limit inside the paper's
/// `DelayedReward` h (Fig. 8), which needs the `mujoco` feature ([`BenchError::NotAvailable`] without it).
/// `options`: a reading's sparse-reach options (`None`: the tables' env); an error for a named env.
pub fn make_env(
    env: &str,
    size: u32,
    options: Option<&SparseReachOptions>,
) -> Result<Box<dyn Env>> {
    let env_err = |source| BenchError::Env {
        cell: row_of(env, size),
        source,
    };
    if let Some(robot) = Locomotion::parse_delayed(env) {
        if options.is_some() {
            return Err(BenchError::Invalid {
                file: row_of(env, size),
                message: "a reading's [env] options are sparse-reach's; a MuJoCo robot takes none"
                    .into(),
            });
        }
        return make_delayed(robot);
    }
    let family = tag_envs::SparseReachFamily::parse(env).map_err(env_err)?;
    let options = options.copied().unwrap_or_default();
    Ok(Box::new(family.make_with(size, &options).map_err(env_err)?))
}

#[cfg(feature = "mujoco")]
fn make_delayed(robot: Locomotion) -> Result<Box<dyn Env>> {
    let env = tag_envs::mujoco::delayed(robot).map_err(|source| BenchError::Env {
        cell: robot.delayed_id(),
        source,
    })?;
    Ok(Box::new(env))
}

#[cfg(not(feature = "mujoco"))]
fn make_delayed(robot: Locomotion) -> Result<Box<dyn Env>> {
    Err(BenchError::NotAvailable {
        what: robot.delayed_id(),
        reason: NO_MUJOCO.into(),
    })
}

/// Whether this build can run a cell's env: `Err(BenchError::NotAvailable)` for a MuJoCo cell in a build without
/// the `mujoco` feature. Cheap (builds no env): a cluster submission leaves such cells out.
pub fn runnable(cfg: &CellConfig) -> Result<()> {
    match Locomotion::parse_delayed(&cfg.env) {
        #[cfg(not(feature = "mujoco"))]
        Some(robot) => Err(BenchError::NotAvailable {
            what: robot.delayed_id(),
            reason: NO_MUJOCO.into(),
        }),
        _ => Ok(()),
    }
}

/// Why a build without the `mujoco` feature cannot run a MuJoCo cell, and what to do.
#[cfg(not(feature = "mujoco"))]
pub const NO_MUJOCO: &str = "this build has no MuJoCo; run `cargo xtask setup`, then the same command as \
                             `cargo xtask-mujoco reproduce-table ...`";

/// The max episode length of a cell's env: sparse-reach's `TimeLimit` of 2L steps (the same in both families),
/// Gymnasium's 1000 steps for a MuJoCo robot. Needs no MuJoCo.
pub fn max_episode_steps(
    env: &str,
    size: u32,
    options: Option<&SparseReachOptions>,
) -> Result<usize> {
    if Locomotion::parse_delayed(env).is_some() && options.is_none() {
        return Ok(tag_envs::locomotion::MAX_EPISODE_STEPS);
    }
    let e = make_env(env, size, options)?;
    e.max_episode_steps().ok_or_else(|| BenchError::Invalid {
        file: row_of(env, size),
        message: "the env has no time limit".into(),
    })
}

/// The observation and action dimensions of a cell's env. Needs no MuJoCo.
fn env_dims(env: &str, size: u32) -> Result<(usize, usize)> {
    if let Some(robot) = Locomotion::parse_delayed(env) {
        let spec = robot.spec();
        return Ok((spec.obs_dim, spec.action_dim));
    }
    let e = make_env(env, size, None)?;
    Ok((e.observation_space().dim(), e.action_space().dim()))
}

/// The most cells one grid may have: the `paper` preset of all tables is a few hundred; far more is almost surely
/// a wrong `--seeds`, and would build the grid (and hash and check it) before any output.
pub const MAX_CELLS: usize = 20_000;

/// Expands `spec` at `preset` into its cells, in spec order (algorithm, size, seed). `root` is the workspace
/// root: demonstration files are read (and checked) here, so that a cell id hashes their content.
pub fn expand(
    spec: &ExperimentSpec,
    preset: &str,
    over: &GridOverrides,
    root: &Path,
) -> Result<Vec<Cell>> {
    let p = spec.preset(preset)?;
    let algorithms = p.algorithms.as_ref().unwrap_or(&spec.algorithms);
    let rows = rows(spec, p, over)?;
    let seeds = over.seeds.unwrap_or(p.seeds);
    if seeds == 0 || seeds > MAX_SEEDS {
        return Err(BenchError::Invalid {
            file: "--seeds".into(),
            message: format!("{seeds}: give between 1 and {MAX_SEEDS} seeds"),
        });
    }
    let n_cells = algorithms.len() * rows.len() * seeds as usize;
    if n_cells > MAX_CELLS {
        return Err(BenchError::Invalid {
            file: "--seeds".into(),
            message: format!(
                "{} algorithms × {} rows × {seeds} seeds = {n_cells} cells, more than the {MAX_CELLS} a grid \
                 may have; ask for fewer seeds",
                algorithms.len(),
                rows.len()
            ),
        });
    }
    let epochs = over.epochs.unwrap_or(p.epochs);
    if epochs == 0 || epochs > MAX_EPOCHS {
        return Err(BenchError::Invalid {
            file: "--epochs".into(),
            message: format!("{epochs}: give between 1 and {MAX_EPOCHS} epochs"),
        });
    }
    let network = p.network.clone().unwrap_or_else(|| spec.network.clone());
    let reading = over
        .reading
        .as_deref()
        .map(|name| crate::spec::Reading::load(root, name))
        .transpose()?;
    let no_fields = BTreeMap::new();
    let reading_fields = reading.as_ref().map_or(&no_fields, |r| &r.learners);
    let mut demos = DemoDigests::default();
    let mut cells = Vec::with_capacity(n_cells);
    for a in algorithms {
        let method = Method::parse(a)?;
        let teacher_only = method == Method::TeacherOnly;
        let learner = method.trained();
        // The fields of the learner's spec tables (a SAC-based baseline: `sac`'s, then its own): spec, then
        // preset, then the reading.
        let mut fields: BTreeMap<String, serde_json::Value> = BTreeMap::new();
        if let Some(l) = learner {
            for source in [&spec.learners, &p.learners, reading_fields] {
                for table in l.tables.iter().filter_map(|t| source.get(*t)) {
                    for (k, v) in table {
                        let v = serde_json::to_value(v).map_err(|source| BenchError::Json {
                            what: format!("learners.{}.{k}", l.id),
                            source,
                        })?;
                        fields.insert(k.clone(), v);
                    }
                }
            }
        }
        for (env, size) in &rows {
            let (env, size) = (env.as_str(), *size);
            // A reading's env options apply to sparse-reach rows; a table of named envs keeps its robots.
            let env_options = reading.as_ref().and_then(|r| r.env).filter(|_| size > 0);
            let max_steps = max_episode_steps(env, size, env_options.as_ref())?;
            let steps_per_epoch = p.steps_per_epoch_factor * max_steps;
            for k in 0..seeds as u64 {
                let seed = p.first_seed + k;
                let label = format!("{} {} seed {seed}", method.name(), row_label(env, size));
                let demos_path = spec
                    .tag
                    .demos
                    .replace("{env}", env)
                    .replace("{size}", &size.to_string());
                let teacher = match method.teacher() {
                    Some(kind) => {
                        let path = demos_path.clone();
                        let file = demos.digest(root, &path, env, size)?;
                        Some(TeacherConfig {
                            kind,
                            demos: path,
                            demos_sha256: file.sha256.clone(),
                            beta: spec.tag.beta,
                            t_gp: spec.tag.t_gp,
                            t_r: t_r(&spec.tag, &file, &label)?,
                            delta: spec.tag.delta,
                            t_eu: (kind == TeacherKind::Euclidean).then_some(spec.tag.t_eu),
                            gp: (kind == TeacherKind::Gp).then(|| {
                                let mut gp = spec.tag.gp.clone();
                                if let Some(local) = reading.as_ref().and_then(|r| r.local_gp) {
                                    gp.local = Some(local);
                                }
                                if let Some(sigma2) = reading.as_ref().and_then(|r| r.sigma2) {
                                    gp.sigma2 = sigma2;
                                }
                                gp
                            }),
                        })
                    }
                    None => None,
                };
                // Eq. 24 shaping: value-based learners under a teacher only.
                let shaping = match learner {
                    Some(l) if l.value_based() && method.teacher().is_some() => {
                        Some(RewardShaping {
                            c: spec.tag.shaping_c,
                        })
                    }
                    _ => None,
                };
                let train = TrainConfig {
                    epochs: if teacher_only { 0 } else { epochs },
                    steps_per_epoch: if teacher_only { 0 } else { steps_per_epoch },
                    eval_episodes: p.eval_episodes,
                    train_seed: seed,
                    eval_seed: 1_000_000_000 + 1000 * seed,
                    shaping,
                    ..TrainConfig::default()
                };
                // On-policy rollouts: one epoch per update, or a reading's `updates_per_epoch` of them.
                let updates_per_epoch = reading
                    .as_ref()
                    .and_then(|r| r.updates_per_epoch)
                    .unwrap_or(1);
                let on_policy = learner.is_some_and(|l| !l.value_based());
                if on_policy && !steps_per_epoch.is_multiple_of(updates_per_epoch) {
                    return Err(BenchError::Invalid {
                        file: format!("--reading {}", over.reading.as_deref().unwrap_or("")),
                        message: format!(
                            "{label}: updates_per_epoch = {updates_per_epoch} does not divide the epoch's \
                             {steps_per_epoch} env steps; choose a divisor of every row's steps per epoch"
                        ),
                    });
                }
                let learner_config = match learner {
                    Some(l) => Some(l.resolve_config(&crate::learner::LearnerInputs {
                        network: &network,
                        seed,
                        rollout_steps: steps_per_epoch / updates_per_epoch,
                        fields: &fields,
                        label: &label,
                    })?),
                    None => None,
                };
                let lfd_demos = match learner.filter(|l| l.uses_demos) {
                    Some(_) => Some(DemoFile {
                        sha256: demos.digest(root, &demos_path, env, size)?.sha256,
                        path: demos_path.clone(),
                    }),
                    None => None,
                };
                cells.push(Cell::new(CellConfig {
                    algorithm: method,
                    env: env.to_string(),
                    size,
                    seed,
                    train,
                    learner: learner_config,
                    teacher,
                    demos: lfd_demos,
                    env_options,
                })?);
            }
        }
    }
    Ok(cells)
}

/// The rows of a spec at a preset, as (env, size): a table of sizes gives (its family, or the `--env`
/// override, L) per size; a table of named envs gives (env, 0) per env (the override is for sparse-reach
/// families and leaves it alone).
fn rows(
    spec: &ExperimentSpec,
    p: &crate::spec::PresetSpec,
    over: &GridOverrides,
) -> Result<Vec<(String, u32)>> {
    if !spec.envs.is_empty() {
        let envs = p.envs.as_ref().unwrap_or(&spec.envs);
        return Ok(envs.iter().map(|e| (e.clone(), 0)).collect());
    }
    let env = over.env.as_deref().unwrap_or(&spec.env);
    make_env(env, 2, None).map_err(|e| BenchError::Invalid {
        file: "--env".into(),
        message: e.to_string(),
    })?;
    let sizes = p.sizes.as_ref().unwrap_or(&spec.sizes);
    Ok(sizes.iter().map(|&l| (env.to_string(), l)).collect())
}

/// The row in a label ([`CellConfig::row_label`]).
fn row_label(env: &str, size: u32) -> String {
    if size == 0 {
        env.to_string()
    } else {
        format!("L={size}")
    }
}

/// T_r of eq. 16 for a cell: the spec's return, or its share of the demonstrations' r_max.
fn t_r(tag: &crate::spec::TagSpec, file: &DemoDigest, label: &str) -> Result<f64> {
    match (tag.t_r, tag.t_r_of_r_max) {
        (Some(t_r), _) => Ok(t_r),
        (None, Some(share)) => match file.r_max {
            Some(r_max) if r_max.is_finite() => Ok(share * r_max),
            _ => Err(BenchError::Invalid {
                file: file.path.clone(),
                message: format!(
                    "{label}: T_r is {share} × r_max, but the demonstrations record no episode return; \
                     record them again (`cargo xtask-mujoco demos`)"
                ),
            }),
        },
        (None, None) => Err(BenchError::Invalid {
            file: label.to_string(),
            message: "no T_r: give tag.t_r or tag.t_r_of_r_max".into(),
        }),
    }
}

/// A demonstrations file as a grid uses it.
#[derive(Clone)]
struct DemoDigest {
    /// Relative to the workspace root.
    path: String,
    /// SHA-256 (hex) of its bytes.
    sha256: String,
    /// The best episode return it records (the paper's r_max).
    r_max: Option<f64>,
}

/// Each demonstrations file a grid uses, each read and checked once.
#[derive(Default)]
struct DemoDigests(BTreeMap<String, DemoDigest>);

impl DemoDigests {
    /// The digest of `path` (relative to `root`), after checking that it parses as demonstrations whose
    /// dimensions fit the env `env` at size L.
    fn digest(&mut self, root: &Path, path: &str, env: &str, size: u32) -> Result<DemoDigest> {
        if let Some(d) = self.0.get(path) {
            return Ok(d.clone());
        }
        let full = root.join(path);
        let bytes = std::fs::read(&full).map_err(io_err(&full))?;
        let env_err = |source| BenchError::Env {
            cell: format!("demonstrations {}", full.display()),
            source,
        };
        let text = std::str::from_utf8(&bytes).map_err(|e| BenchError::Invalid {
            file: full.display().to_string(),
            message: format!("not UTF-8 text ({e}); demonstrations are JSON Lines"),
        })?;
        let demos = Demonstrations::parse(text, &full.display().to_string()).map_err(env_err)?;
        let (obs, act) = env_dims(env, size)?;
        if demos.state_dim != obs || demos.action_dim != act {
            return Err(BenchError::Invalid {
                file: full.display().to_string(),
                message: format!(
                    "demonstrations of state dim {} and action dim {}, but {} has {obs} and {act}; \
                     record them for this env (`cargo xtask demos --env {env}`)",
                    demos.state_dim,
                    demos.action_dim,
                    row_of(env, size)
                ),
            });
        }
        let d = DemoDigest {
            path: path.to_string(),
            sha256: sha256_hex(&bytes),
            r_max: demos.max_return(),
        };
        self.0.insert(path.to_string(), d.clone());
        Ok(d)
    }
}

pub use tag_io::sha256_hex;
