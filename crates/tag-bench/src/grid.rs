//! The grid: a spec and a preset expand into cells (algorithm × env × seed), each with a stable id
//! (`crate::cell_config`) and an env this build can make or say why not (`crate::cell_env`).

use std::collections::BTreeMap;

use std::path::Path;

use tag_agents::TrainConfig;
use tag_envs::Demonstrations;
use tag_policy::RewardShaping;

use crate::error::{BenchError, Result, io_err};
use crate::method::{Method, TeacherKind};
use crate::spec::{ExperimentSpec, MAX_EPOCHS, MAX_SEEDS};

use crate::cell_config::{Cell, CellConfig, DemoFile, TeacherConfig, row_label, row_of};
use crate::cell_env::{env_dims, make_env, max_episode_steps};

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
    /// A reading of the paper's setup ([`crate::reading::Reading`], `data/readings/<name>.toml`): its learner
    /// fields go over the spec's and the preset's, for every method (changes the cell ids of the learners it
    /// touches).
    pub reading: Option<String>,
    /// Only these methods of the preset's list: a run of part of a table. The cells and their ids are the full
    /// grid's.
    pub algorithms: Option<Vec<Method>>,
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
    let all = p.algorithms.as_ref().unwrap_or(&spec.algorithms);
    let algorithms: Vec<Method> = match &over.algorithms {
        None => all.clone(),
        Some(only) => {
            // A table keeps those of its own list (a run of several tables takes each table's part), and one
            // that keeps none is an error.
            let kept: Vec<Method> = all.iter().copied().filter(|a| only.contains(a)).collect();
            if kept.is_empty() {
                let ids = |ms: &[Method]| ms.iter().map(|m| m.id()).collect::<Vec<_>>().join(", ");
                return Err(BenchError::Invalid {
                    file: "--algorithms".into(),
                    message: format!(
                        "none of {} is a method of table {} at preset `{preset}`; its methods are: {}",
                        ids(only),
                        spec.table,
                        ids(all)
                    ),
                });
            }
            kept
        }
    };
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
        .map(|name| crate::reading::Reading::load(root, name))
        .transpose()?;
    let no_fields = BTreeMap::new();
    let reading_fields = reading.as_ref().map_or(&no_fields, |r| &r.learners);
    let mut demos = DemoDigests::default();
    let mut cells = Vec::with_capacity(n_cells);
    for method in algorithms {
        let teacher_only = method == Method::TeacherOnly;
        let learner = method.trained();
        // The fields of the learner's spec tables (a SAC-based baseline: `sac`'s, then its own): spec, then
        // preset, then the reading.
        let mut fields = toml::Table::new();
        if let Some(l) = learner {
            for source in [&spec.learners, &p.learners, reading_fields] {
                for table in l.tables.iter().filter_map(|t| source.get(*t)) {
                    fields.extend(table.iter().map(|(k, v)| (k.clone(), v.clone())));
                }
            }
        }
        for (env, size) in &rows {
            let (env, size) = (env.as_str(), *size);
            // A reading's env options apply to sparse-reach rows; a table of named envs keeps its robots.
            let env_options = reading.as_ref().and_then(|r| r.env).filter(|_| size > 0);
            let max_steps = max_episode_steps(env, size, env_options.as_ref())?;
            // Checked: the factor is bounded when the spec loads, the product is checked here.
            let steps_per_epoch =
                p.steps_per_epoch_factor
                    .checked_mul(max_steps)
                    .ok_or_else(|| BenchError::Invalid {
                        file: format!("presets.{preset}"),
                        message: format!(
                            "steps_per_epoch_factor {} x {max_steps} steps per episode overflows",
                            p.steps_per_epoch_factor
                        ),
                    })?;
            for k in 0..seeds as u64 {
                let seed = p.first_seed + k;
                let label = format!("{} {} seed {seed}", method.name(), row_label(env, size));
                // A reading's row settings (demonstrations, T_gp, local GP) go over the spec's for that row.
                let row_reading = reading.as_ref().and_then(|r| r.rows.get(env));
                let demos_path = match row_reading.and_then(|r| r.demos.as_ref()) {
                    Some(path) => path.clone(),
                    None => spec
                        .tag
                        .demos
                        .replace("{env}", env)
                        .replace("{size}", &size.to_string()),
                };
                let teacher = match method.teacher() {
                    Some(kind) => {
                        let path = demos_path.clone();
                        let file = demos.digest(root, &path, env, size)?;
                        Some(TeacherConfig {
                            kind,
                            demos: path,
                            demos_sha256: file.sha256.clone(),
                            beta: spec.tag.beta,
                            t_gp: row_reading.and_then(|r| r.t_gp).unwrap_or(spec.tag.t_gp),
                            t_r: t_r(&spec.tag, &file, &label)?,
                            delta: spec.tag.delta,
                            t_eu: (kind == TeacherKind::Euclidean).then_some(spec.tag.t_eu),
                            gp: (kind == TeacherKind::Gp).then(|| {
                                let mut gp = spec.tag.gp.clone();
                                if let Some(local) = row_reading
                                    .and_then(|r| r.local_gp)
                                    .or(reading.as_ref().and_then(|r| r.local_gp))
                                {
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
                // The exact GP's n × n matrices and n³ fits bound its pairs: more go to the local GP, refused
                // here rather than when the cell's fit would run out of memory or time.
                if let Some(t) = &teacher
                    && t.gp.as_ref().is_some_and(|g| g.local.is_none())
                {
                    let pairs = demos.digest(root, &t.demos, env, size)?.pairs;
                    if pairs > tag_gp::MAX_EXACT_POINTS {
                        return Err(BenchError::Invalid {
                            file: t.demos.clone(),
                            message: format!(
                                "{pairs} demonstration pairs for {label}'s exact GP teacher, which takes at most \
                                 {}: give the teacher a local GP (`[local_gp]` in a reading, `tag.gp.local` in \
                                 the spec; docs/gp.md) or fewer pairs",
                                tag_gp::MAX_EXACT_POINTS
                            ),
                        });
                    }
                }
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
                    Some(l) => Some(
                        l.resolve_config(&crate::learner::LearnerInputs {
                            network: &network,
                            seed,
                            rollout_steps: steps_per_epoch / updates_per_epoch,
                            fields: &fields,
                            label: &label,
                        })
                        // The fields come from the spec's `[learners.*]` and its preset's `learners`: name the file.
                        .map_err(|e| BenchError::Invalid {
                            file: format!("data/experiments/table-{}.toml", spec.table),
                            message: e.to_string(),
                        })?,
                    ),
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
    /// Its (state, action) pairs.
    pairs: usize,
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
            sha256: tag_io::sha256_hex(&bytes),
            r_max: demos.max_return(),
            pairs: demos.len(),
        };
        self.0.insert(path.to_string(), d.clone());
        Ok(d)
    }
}
