//! The runner: one cell = one training run (or the teacher's evaluation); a local worker pool runs cells in
//! parallel, one thread each, and skips cells whose result file already matches their id.

use std::collections::HashSet;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde::{Deserialize, Serialize, de::DeserializeOwned};
use tag_agents::{
    Agent, Ddpg, DdpgConfig, EpochRecord, Guide, Ppo, PpoConfig, RecordSink, Sac, SacConfig, Vpg,
    VpgConfig,
};
use tag_envs::{Demonstrations, Env};
use tag_policy::{
    EuclideanTeacher, GpTeacher, GpTeacherConfig, GuidedParams, GuidedPolicy, RewardShaping,
    Teacher,
};

use crate::error::{BenchError, Result, io_err, write_atomic};
use crate::grid::{Cell, CellConfig, TeacherConfig};
use crate::spec::{Learner, Method};

/// `Ok` when `learner` is in this build; otherwise why not. One arm per learner.
pub fn learner_available(learner: Learner) -> std::result::Result<(), String> {
    match learner {
        Learner::Vpg | Learner::Ppo | Learner::Sac | Learner::Ddpg => Ok(()),
    }
}

/// Whether the loop shapes its rewards under TAG (eq. 24): the replay-buffer learners.
pub fn value_based(learner: Learner) -> bool {
    matches!(learner, Learner::Ddpg | Learner::Sac)
}

/// A learner's config: its `Default`, then the cell's network sizes and seed (for the fields the config
/// has), then the cell's extra learner fields (each must be a field of the config).
fn learner_config<C: Serialize + DeserializeOwned + Default>(
    cfg: &CellConfig,
    type_name: &str,
    label: &str,
) -> Result<(C, serde_json::Value)> {
    let json_err = |source| BenchError::Json {
        what: format!("{label}: {type_name}"),
        source,
    };
    let mut v = serde_json::to_value(C::default()).map_err(json_err)?;
    let obj = v.as_object_mut().ok_or_else(|| BenchError::Invalid {
        file: label.to_string(),
        message: format!("{type_name} does not serialize to an object"),
    })?;
    let mut set = |k: &str, x: serde_json::Value| {
        if obj.contains_key(k) {
            obj.insert(k.to_string(), x);
        }
    };
    if let Some(n) = &cfg.network {
        set("hidden", serde_json::json!(n.hidden));
        set("lr", serde_json::json!(n.lr));
        set("gamma", serde_json::json!(n.gamma));
    }
    set("seed", serde_json::json!(cfg.seed));
    // On-policy learners collect one epoch per update (paper: steps per epoch = 10 × the max episode length).
    set("rollout_steps", serde_json::json!(cfg.steps_per_epoch));
    for (k, x) in &cfg.learner {
        if !obj.contains_key(k) {
            return Err(BenchError::Invalid {
                file: label.to_string(),
                message: format!(
                    "learner field `{k}` is not a field of {type_name}; its fields: {}",
                    obj.keys().cloned().collect::<Vec<_>>().join(", ")
                ),
            });
        }
        obj.insert(k.clone(), x.clone());
    }
    let c: C = serde_json::from_value(v.clone()).map_err(json_err)?;
    Ok((c, v))
}

type BoxedAgent = Box<dyn Agent + Send>;

/// Builds the learner of a cell. One match arm per learner.
fn build_agent(
    learner: Learner,
    cfg: &CellConfig,
    obs_dim: usize,
    low: &[f64],
    high: &[f64],
    label: &str,
) -> Result<(BoxedAgent, serde_json::Value)> {
    let agent_err = |source| BenchError::Agent {
        cell: label.to_string(),
        source,
    };
    learner_available(learner).map_err(|reason| BenchError::NotAvailable {
        algorithm: learner.name().into(),
        reason,
    })?;
    Ok(match learner {
        Learner::Sac => {
            let (c, v) = learner_config::<SacConfig>(cfg, "SacConfig", label)?;
            (
                Box::new(Sac::new(obs_dim, low, high, c).map_err(agent_err)?),
                v,
            )
        }
        Learner::Ddpg => {
            let (c, v) = learner_config::<DdpgConfig>(cfg, "DdpgConfig", label)?;
            (
                Box::new(Ddpg::new(obs_dim, low, high, c).map_err(agent_err)?),
                v,
            )
        }
        Learner::Vpg => {
            let (c, v) = learner_config::<VpgConfig>(cfg, "VpgConfig", label)?;
            (
                Box::new(Vpg::new(obs_dim, low, high, c).map_err(agent_err)?),
                v,
            )
        }
        Learner::Ppo => {
            let (c, v) = learner_config::<PpoConfig>(cfg, "PpoConfig", label)?;
            (
                Box::new(Ppo::new(obs_dim, low, high, c).map_err(agent_err)?),
                v,
            )
        }
    })
}

/// What a finished cell wrote to `summary.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CellSummary {
    /// The cell id.
    pub id: String,
    /// e.g. `TAG-SAC L=10 seed 0`.
    pub label: String,
    /// The full config (hashed into the id).
    pub config: CellConfig,
    /// The learner's full config as built (defaults included), when there is a learner.
    pub learner_config: Option<serde_json::Value>,
    /// `git rev-parse HEAD` of the workspace, with `-dirty` when the tree had changes.
    pub git_commit: String,
    /// Seconds since the Unix epoch when the cell started.
    pub started_unix_s: u64,
    /// Wall time of the cell, seconds.
    pub wall_time_s: f64,
    /// Epochs run.
    pub epochs: usize,
    /// Env steps taken.
    pub env_steps: usize,
    /// The mean test return of the last epoch (the paper's final return).
    pub final_return: f64,
    /// The population std of the last epoch's test returns.
    pub final_std: f64,
    /// The last epoch's test returns.
    pub final_returns: Vec<f64>,
    /// The guided ratio over the whole run (share of env steps whose action came from the teacher).
    pub guided_ratio: f64,
    /// The fitted GP teacher's hyperparameters per output (length-scales, noise σ_n², amplitude, log
    /// marginal likelihood), for cells with a GP teacher.
    #[serde(default)]
    pub teacher: Option<serde_json::Value>,
}

/// The fitted hyperparameters of a GP teacher, per output, as JSON.
fn teacher_json(t: &GpTeacher) -> serde_json::Value {
    let outputs: Vec<serde_json::Value> = t
        .model()
        .gps()
        .iter()
        .map(|gp| {
            serde_json::json!({
                "length_scales": gp.kernel().length_scales(),
                "amplitude": gp.kernel().amplitude(),
                "noise": gp.noise(),
                "jitter": gp.jitter(),
                "log_marginal_likelihood": gp.log_marginal_likelihood(),
            })
        })
        .collect();
    serde_json::json!({ "kind": "gp", "outputs": outputs })
}

/// How a cell of a run ended.
#[derive(Clone, Debug, PartialEq)]
pub enum CellStatus {
    /// Run now.
    Ran(CellSummary),
    /// Found finished on disk (same id), not run again.
    Cached(CellSummary),
    /// This build cannot run it.
    Unavailable(String),
    /// It failed; the message says why.
    Failed(String),
}

impl CellStatus {
    /// The summary, when the cell has one.
    pub fn summary(&self) -> Option<&CellSummary> {
        match self {
            CellStatus::Ran(s) | CellStatus::Cached(s) => Some(s),
            _ => None,
        }
    }
}

/// A cell and how it ended.
#[derive(Clone, Debug, PartialEq)]
pub struct CellOutcome {
    /// The cell.
    pub cell: Cell,
    /// How it ended.
    pub status: CellStatus,
}

/// Runner settings.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// The workspace root (demonstration paths are relative to it).
    pub root: PathBuf,
    /// The output directory (`results/<preset>/`); cells go to `cells/<id>/`.
    pub out: PathBuf,
    /// Worker threads (cells in parallel).
    pub jobs: usize,
    /// Draw progress bars on stderr.
    pub progress: bool,
    /// The commit recorded in each summary.
    pub git_commit: String,
}

/// The directory of a cell's files.
pub fn cell_dir(out: &Path, id: &str) -> PathBuf {
    out.join("cells").join(id)
}

/// The summary of a finished cell, when `summary.json` exists, parses and matches the cell's id and config.
pub fn finished(out: &Path, cell: &Cell) -> Option<CellSummary> {
    let text = std::fs::read_to_string(cell_dir(out, &cell.id).join("summary.json")).ok()?;
    let s: CellSummary = serde_json::from_str(&text).ok()?;
    (s.id == cell.id && s.config == cell.config).then_some(s)
}

/// The commit of the workspace at `root` (`unknown` without git).
pub fn git_commit(root: &Path) -> String {
    let run = |args: &[&str]| {
        std::process::Command::new("git")
            .arg("-C")
            .arg(root)
            .args(args)
            .output()
            .ok()
    };
    let Some(out) = run(&["rev-parse", "HEAD"]).filter(|o| o.status.success()) else {
        return "unknown".into();
    };
    let head = String::from_utf8_lossy(&out.stdout).trim().to_string();
    let dirty = run(&["status", "--porcelain", "--untracked-files=no"])
        .map(|o| !o.stdout.is_empty())
        .unwrap_or(false);
    if dirty { format!("{head}-dirty") } else { head }
}

/// Writes each epoch record to `records.csv` and `records.jsonl` as it comes.
struct CellSink<'a> {
    csv: BufWriter<File>,
    jsonl: BufWriter<File>,
    records: Vec<EpochRecord>,
    error: Option<BenchError>,
    csv_path: PathBuf,
    on_epoch: &'a (dyn Fn(&EpochRecord) + Sync),
}

/// The header of `records.csv`.
pub const CSV_HEADER: &str =
    "epoch,env_steps,eval_mean,eval_std,train_episodes,train_return_mean,guided_ratio,wall_time_s";

impl<'a> CellSink<'a> {
    fn create(dir: &Path, on_epoch: &'a (dyn Fn(&EpochRecord) + Sync)) -> Result<Self> {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
        let open = |name: &str| {
            let p = dir.join(name);
            File::create(&p).map(BufWriter::new).map_err(io_err(&p))
        };
        let mut csv = open("records.csv")?;
        let csv_path = dir.join("records.csv");
        writeln!(csv, "{CSV_HEADER}").map_err(io_err(&csv_path))?;
        Ok(Self {
            csv,
            jsonl: open("records.jsonl")?,
            records: Vec::new(),
            error: None,
            csv_path,
            on_epoch,
        })
    }

    fn write(&mut self, r: &EpochRecord) -> Result<()> {
        let (train_mean, _) = tag_agents::mean_std(&r.train_returns);
        writeln!(
            self.csv,
            "{},{},{},{},{},{},{},{}",
            r.epoch,
            r.env_steps,
            r.eval_mean,
            r.eval_std,
            r.train_returns.len(),
            train_mean,
            r.guided_ratio,
            r.wall_time_s
        )
        .and_then(|_| self.csv.flush())
        .map_err(io_err(&self.csv_path))?;
        let line = serde_json::to_string(r).map_err(|source| BenchError::Json {
            what: "epoch record".into(),
            source,
        })?;
        writeln!(self.jsonl, "{line}")
            .and_then(|_| self.jsonl.flush())
            .map_err(io_err(&self.csv_path))
    }
}

impl RecordSink for CellSink<'_> {
    fn record(&mut self, r: &EpochRecord) -> tag_agents::Result<()> {
        if self.error.is_none()
            && let Err(e) = self.write(r)
        {
            self.error = Some(e);
        }
        self.records.push(r.clone());
        (self.on_epoch)(r);
        Ok(())
    }
}

fn load_demos(root: &Path, t: &TeacherConfig, label: &str) -> Result<Demonstrations> {
    Demonstrations::load(&root.join(&t.demos)).map_err(|e| BenchError::Env {
        cell: label.to_string(),
        source: e,
    })
}

fn guided<T: Teacher>(
    teacher: T,
    t: &TeacherConfig,
    low: &[f64],
    high: &[f64],
    seed: u64,
    label: &str,
) -> Result<GuidedPolicy<T>> {
    let params = GuidedParams {
        beta: t.beta,
        t_gp: t.t_gp,
        t_r: t.t_r,
        delta: vec![t.delta],
    };
    GuidedPolicy::new(teacher, &params, low.to_vec(), high.to_vec(), seed).map_err(|e| {
        BenchError::Policy {
            cell: label.to_string(),
            source: e,
        }
    })
}

/// Evaluates the GP teacher alone: its mean action f(s), clipped to the action box, as a deterministic
/// policy, for `cfg.eval_episodes` episodes (episode i reset with `eval_seed + i`). One record, epoch 0.
fn evaluate_teacher<E: Env>(
    teacher: &mut GpTeacher,
    env: &mut E,
    cfg: &CellConfig,
    label: &str,
) -> Result<EpochRecord> {
    let start = Instant::now();
    let env_err = |e| BenchError::Env {
        cell: label.to_string(),
        source: e,
    };
    let (low, high) = (
        env.action_space().low().to_vec(),
        env.action_space().high().to_vec(),
    );
    let mut returns = Vec::with_capacity(cfg.eval_episodes);
    let mut action = vec![0.0; low.len()];
    for i in 0..cfg.eval_episodes {
        let mut obs = env
            .reset(Some(cfg.eval_seed.wrapping_add(i as u64)))
            .map_err(env_err)?;
        let mut ret = 0.0;
        for _ in 0..10_000_000usize {
            let advised =
                teacher
                    .advise_into(&obs, &mut action)
                    .map_err(|e| BenchError::Policy {
                        cell: label.to_string(),
                        source: e,
                    })?;
            if advised.is_none() {
                action.iter_mut().for_each(|a| *a = 0.0);
            }
            for (k, a) in action.iter_mut().enumerate() {
                *a = a.clamp(low[k], high[k]);
            }
            let step = env.step(&action).map_err(env_err)?;
            ret += step.dense_reward();
            if step.done() {
                break;
            }
            obs = step.obs;
        }
        returns.push(ret);
    }
    let (eval_mean, eval_std) = tag_agents::mean_std(&returns);
    Ok(EpochRecord {
        epoch: 0,
        env_steps: 0,
        eval_returns: returns,
        eval_mean,
        eval_std,
        train_returns: Vec::new(),
        guided_ratio: 1.0,
        losses: Vec::new(),
        wall_time_s: start.elapsed().as_secs_f64(),
    })
}

/// Runs one cell and writes `records.csv`, `records.jsonl` and (last) `summary.json` under
/// `cell_dir(out, id)`. `on_epoch` is called after every epoch. Runs on the calling thread; the caller
/// decides the rayon pool (the runner uses a one-thread pool per worker, so that a seed fixes the GP fit).
pub fn run_cell(
    cell: &Cell,
    root: &Path,
    out: &Path,
    git_commit: &str,
    on_epoch: &(dyn Fn(&EpochRecord) + Sync),
) -> Result<CellSummary> {
    let cfg = &cell.config;
    let label = format!("{} ({})", cell.label(), cell.id);
    let method = cfg.method()?;
    method
        .availability()
        .map_err(|reason| BenchError::NotAvailable {
            algorithm: method.name(),
            reason,
        })?;
    let started_unix_s = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let start = Instant::now();
    let env_err = |e| BenchError::Env {
        cell: label.clone(),
        source: e,
    };
    let agent_err = |e| BenchError::Agent {
        cell: label.clone(),
        source: e,
    };
    let policy_err = |e| BenchError::Policy {
        cell: label.clone(),
        source: e,
    };
    let mut env = crate::grid::make_env(&cfg.env, cfg.size).map_err(env_err)?;
    let mut test_env = crate::grid::make_env(&cfg.env, cfg.size).map_err(env_err)?;
    let space = env.action_space().clone();
    let obs_dim = env.observation_space().dim();
    let dir = cell_dir(out, &cell.id);
    let mut sink = CellSink::create(&dir, on_epoch)?;
    let mut learner_json = None;
    let mut teacher_info = None;
    match method {
        Method::TeacherOnly => {
            let t = cfg.teacher.as_ref().ok_or_else(|| BenchError::Invalid {
                file: label.clone(),
                message: "the teacher alone needs a teacher config".into(),
            })?;
            let demos = load_demos(root, t, &label)?;
            let mut teacher =
                GpTeacher::fit(&demos, &GpTeacherConfig::default()).map_err(policy_err)?;
            teacher_info = Some(teacher_json(&teacher));
            let r = evaluate_teacher(&mut teacher, &mut test_env, cfg, &label)?;
            sink.record(&r).map_err(agent_err)?;
        }
        Method::Plain(l) | Method::Tag(l) | Method::Tae(l) => {
            let (mut agent, json) =
                build_agent(l, cfg, obs_dim, space.low(), space.high(), &label)?;
            learner_json = Some(json);
            let train_cfg = tag_agents::TrainConfig {
                epochs: cfg.epochs,
                steps_per_epoch: cfg.steps_per_epoch,
                eval_episodes: cfg.eval_episodes,
                train_seed: cfg.seed,
                eval_seed: cfg.eval_seed,
                shaping: cfg
                    .teacher
                    .as_ref()
                    .and_then(|t| t.shaping_c)
                    .map(|c| RewardShaping { c }),
                ..tag_agents::TrainConfig::default()
            };
            let mut gp_guide;
            let mut eu_guide;
            let guide: Option<&mut dyn Guide> = match (method, &cfg.teacher) {
                (Method::Tag(_), Some(t)) => {
                    let demos = load_demos(root, t, &label)?;
                    let teacher =
                        GpTeacher::fit(&demos, &GpTeacherConfig::default()).map_err(policy_err)?;
                    teacher_info = Some(teacher_json(&teacher));
                    gp_guide = guided(teacher, t, space.low(), space.high(), cfg.seed, &label)?;
                    Some(&mut gp_guide)
                }
                (Method::Tae(_), Some(t)) => {
                    let demos = load_demos(root, t, &label)?;
                    let t_eu = t.t_eu.ok_or_else(|| BenchError::Invalid {
                        file: label.clone(),
                        message: "TAE needs t_eu".into(),
                    })?;
                    let teacher = EuclideanTeacher::new(&demos, t_eu).map_err(policy_err)?;
                    eu_guide = guided(teacher, t, space.low(), space.high(), cfg.seed, &label)?;
                    Some(&mut eu_guide)
                }
                (Method::Plain(_), _) => None,
                _ => {
                    return Err(BenchError::Invalid {
                        file: label.clone(),
                        message: "a TAG or TAE cell needs a teacher config".into(),
                    });
                }
            };
            tag_agents::train(
                &mut *agent,
                &mut env,
                &mut test_env,
                guide,
                &train_cfg,
                &mut sink,
            )
            .map_err(agent_err)?;
        }
        Method::SacFd | Method::GailSac | Method::VailSac => {
            return Err(BenchError::NotAvailable {
                algorithm: method.name(),
                reason: "comes in a later issue".into(),
            });
        }
    }
    if let Some(e) = sink.error.take() {
        return Err(e);
    }
    let last = sink.records.last().ok_or_else(|| BenchError::Invalid {
        file: label.clone(),
        message: "the run produced no epoch record (epochs = 0?)".into(),
    })?;
    let steps: usize = sink.records.iter().map(|_| cfg.steps_per_epoch).sum();
    let guided_steps: f64 = sink
        .records
        .iter()
        .map(|r| r.guided_ratio * cfg.steps_per_epoch as f64)
        .sum();
    let summary = CellSummary {
        id: cell.id.clone(),
        label: cell.label(),
        config: cfg.clone(),
        learner_config: learner_json,
        git_commit: git_commit.to_string(),
        started_unix_s,
        wall_time_s: start.elapsed().as_secs_f64(),
        epochs: sink.records.len(),
        env_steps: last.env_steps,
        final_return: last.eval_mean,
        final_std: last.eval_std,
        final_returns: last.eval_returns.clone(),
        guided_ratio: if steps == 0 {
            if method == Method::TeacherOnly {
                1.0
            } else {
                0.0
            }
        } else {
            guided_steps / steps as f64
        },
        teacher: teacher_info,
    };
    let text = serde_json::to_string_pretty(&summary).map_err(|source| BenchError::Json {
        what: "summary".into(),
        source,
    })?;
    write_atomic(&dir.join("summary.json"), text.as_bytes())?;
    Ok(summary)
}

/// Runs `cells` (duplicates by id once) on `opts.jobs` worker threads, skipping finished ones. Returns one
/// outcome per distinct cell, in the order given. Cells that fail or are unavailable do not stop the others.
pub fn run_grid(cells: &[Cell], opts: &RunOptions) -> Result<Vec<CellOutcome>> {
    let mut seen = HashSet::new();
    let cells: Vec<&Cell> = cells.iter().filter(|c| seen.insert(c.id.clone())).collect();
    let mut outcomes: Vec<Option<CellStatus>> = vec![None; cells.len()];
    let mut pending = Vec::new();
    for (i, c) in cells.iter().enumerate() {
        let method = c.config.method()?;
        if let Err(reason) = method.availability() {
            tracing::info!(cell = %c.id, "{}: not available: {reason}", c.label());
            outcomes[i] = Some(CellStatus::Unavailable(reason));
        } else if let Some(s) = finished(&opts.out, c) {
            tracing::info!(cell = %c.id, "{}: finished earlier, skipped", c.label());
            outcomes[i] = Some(CellStatus::Cached(s));
        } else {
            pending.push(i);
        }
    }
    // Longest first: better packing of the pool.
    let cost = |i: &usize| {
        let c = &cells[*i].config;
        c.total_steps() * c.size as usize
    };
    pending.sort_by_key(|i| std::cmp::Reverse(cost(i)));

    let mp = MultiProgress::with_draw_target(if opts.progress {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    });
    let total_steps: u64 = pending
        .iter()
        .map(|i| cells[*i].config.total_steps().max(1) as u64)
        .sum();
    let overall = mp.add(ProgressBar::new(total_steps.max(1)));
    overall.set_style(
        ProgressStyle::with_template(
            "all    [{elapsed_precise}] {wide_bar} {percent:>3}% env steps, ETA {eta_precise} {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    overall.set_message(format!("0/{} cells", pending.len()));
    overall.enable_steady_tick(Duration::from_millis(500));
    let cell_style = ProgressStyle::with_template(
        "{prefix:<28} [{elapsed_precise}] {bar:30} {pos}/{len} epochs, ETA {eta_precise} {msg}",
    )
    .unwrap_or_else(|_| ProgressStyle::default_bar());

    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let results: Mutex<Vec<(usize, CellStatus)>> = Mutex::new(Vec::new());
    let jobs = opts.jobs.max(1).min(pending.len().max(1));
    tracing::info!(
        "running {} cells on {jobs} workers ({} skipped or unavailable)",
        pending.len(),
        cells.len() - pending.len()
    );
    std::thread::scope(|scope| -> Result<()> {
        let mut handles = Vec::new();
        for w in 0..jobs {
            let (next, done, results, pending, cells, mp, overall, cell_style) = (
                &next,
                &done,
                &results,
                &pending,
                &cells,
                &mp,
                &overall,
                &cell_style,
            );
            let h = std::thread::Builder::new()
                .name(format!("tag-bench-worker-{w}"))
                .spawn_scoped(scope, move || -> Result<()> {
                    let pool = rayon::ThreadPoolBuilder::new()
                        .num_threads(1)
                        .build()
                        .map_err(|e| BenchError::Runner(e.to_string()))?;
                    loop {
                        let k = next.fetch_add(1, Ordering::SeqCst);
                        let Some(&i) = pending.get(k) else {
                            return Ok(());
                        };
                        let cell = cells[i];
                        let bar = mp.add(ProgressBar::new(cell.config.epochs.max(1) as u64));
                        bar.set_style(cell_style.clone());
                        bar.set_prefix(cell.label());
                        let steps = cell.config.steps_per_epoch as u64;
                        let on_epoch = |r: &EpochRecord| {
                            bar.inc(1);
                            bar.set_message(format!("last eval {:.1}", r.eval_mean));
                            overall.inc(steps.max(1));
                        };
                        tracing::info!(cell = %cell.id, "{}: started", cell.label());
                        let t0 = Instant::now();
                        let res = pool.install(|| {
                            run_cell(cell, &opts.root, &opts.out, &opts.git_commit, &on_epoch)
                        });
                        let status = match res {
                            Ok(s) => {
                                tracing::info!(
                                    cell = %cell.id,
                                    "{}: final return {:.2} in {:.1} s",
                                    cell.label(),
                                    s.final_return,
                                    s.wall_time_s
                                );
                                CellStatus::Ran(s)
                            }
                            Err(BenchError::NotAvailable { reason, .. }) => {
                                CellStatus::Unavailable(reason)
                            }
                            Err(e) => {
                                tracing::error!(cell = %cell.id, "{}: failed after {:.1} s: {e}", cell.label(), t0.elapsed().as_secs_f64());
                                CellStatus::Failed(e.to_string())
                            }
                        };
                        bar.finish_and_clear();
                        mp.remove(&bar);
                        let n = done.fetch_add(1, Ordering::SeqCst) + 1;
                        overall.set_message(format!("{n}/{} cells", pending.len()));
                        results
                            .lock()
                            .map_err(|_| BenchError::Runner("results lock poisoned".into()))?
                            .push((i, status));
                    }
                })
                .map_err(|e| BenchError::Runner(format!("could not start a worker: {e}")))?;
            handles.push(h);
        }
        for h in handles {
            h.join()
                .map_err(|_| BenchError::Runner("a worker panicked".into()))??;
        }
        Ok(())
    })?;
    overall.finish_and_clear();
    for (i, s) in results
        .into_inner()
        .map_err(|_| BenchError::Runner("results lock poisoned".into()))?
    {
        outcomes[i] = Some(s);
    }
    Ok(cells
        .iter()
        .zip(outcomes)
        .map(|(c, s)| CellOutcome {
            cell: (*c).clone(),
            status: s.unwrap_or_else(|| CellStatus::Failed("not run".into())),
        })
        .collect())
}

/// Reads the epoch records of a finished cell.
pub fn load_records(out: &Path, id: &str) -> Result<Vec<EpochRecord>> {
    let p = cell_dir(out, id).join("records.jsonl");
    let text = crate::error::read_to_string(&p)?;
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            serde_json::from_str(l).map_err(|source| BenchError::Json {
                what: p.display().to_string(),
                source,
            })
        })
        .collect()
}
