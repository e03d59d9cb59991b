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
use serde::{Deserialize, Serialize};
use tag_agents::{EpochRecord, Guide, RecordSink};
use tag_envs::{Demonstrations, Env};
use tag_policy::{EuclideanTeacher, GpTeacher, GuidedParams, GuidedPolicy, Teacher};

use crate::error::{BenchError, Result, io_err, write_atomic};
use crate::grid::{Cell, CellConfig, TeacherConfig, sha256_hex};
use crate::spec::Method;

/// What a finished cell wrote to `summary.json`. (No `deny_unknown_fields`: serde does not combine it with
/// `flatten`; a summary of another schema fails on its `config`, which denies them.)
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CellSummary {
    /// The cell id.
    pub id: String,
    /// e.g. `TAG-SAC L=10 seed 0`.
    pub label: String,
    /// The full config (hashed into the id).
    pub config: CellConfig,
    /// `git rev-parse HEAD` of the workspace, with `-dirty` when the tree had changes.
    pub git_commit: String,
    /// Seconds since the Unix epoch when the cell started.
    pub started_unix_s: u64,
    /// Wall time of the cell, seconds.
    pub wall_time_s: f64,
    /// What the records say, and their files' digests (checked before the cell is reused).
    #[serde(flatten)]
    pub outcome: RecordsSummary,
    /// The fitted GP teacher's hyperparameters per output (length-scales, noise σ_n², amplitude, log
    /// marginal likelihood), for cells with a GP teacher.
    #[serde(default)]
    pub teacher: Option<serde_json::Value>,
    /// Set when the cell was not run under this id but carried over from a results directory of an older id
    /// scheme, after checking that it ran the same config on the same input files: how, and from which id.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub migrated: Option<String>,
}

/// What a cell's epoch records say, derived from them alone ([`RecordsSummary::of`]): a summary is trusted
/// only while its records still give the same numbers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RecordsSummary {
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
    /// SHA-256 of `records.csv`.
    pub records_csv_sha256: String,
    /// SHA-256 of `records.jsonl`.
    pub records_jsonl_sha256: String,
}

impl RecordsSummary {
    /// The summary of `records` (the cell's records, in order) and its two records files' bytes.
    pub fn of(cfg: &CellConfig, records: &[EpochRecord], csv: &[u8], jsonl: &[u8]) -> Result<Self> {
        let last = records.last().ok_or_else(|| BenchError::Invalid {
            file: format!("cell {} L={} seed {}", cfg.algorithm, cfg.size, cfg.seed),
            message: "the run produced no epoch record".into(),
        })?;
        let steps = records.len() * cfg.train.steps_per_epoch;
        let guided_steps: f64 = records
            .iter()
            .map(|r| r.guided_ratio * cfg.train.steps_per_epoch as f64)
            .sum();
        Ok(Self {
            epochs: records.len(),
            env_steps: last.env_steps,
            final_return: last.eval_mean,
            final_std: last.eval_std,
            final_returns: last.eval_returns.clone(),
            guided_ratio: if steps == 0 {
                // The teacher alone takes every action; a learner with no steps had no guidance.
                if cfg.method().ok() == Some(Method::TeacherOnly) {
                    1.0
                } else {
                    0.0
                }
            } else {
                guided_steps / steps as f64
            },
            records_csv_sha256: sha256_hex(csv),
            records_jsonl_sha256: sha256_hex(jsonl),
        })
    }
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
    /// Why files found on disk for it were not reused ([`Cached::Stale`]), when they were not.
    pub rerun_because: Option<String>,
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

/// What a results directory holds for a cell.
#[derive(Clone, Debug, PartialEq)]
pub enum Cached {
    /// Finished, and its records still give its summary: reuse it.
    Finished(Box<CellSummary>),
    /// Never finished here (no `summary.json`; a cell killed mid-run has records but no summary).
    Absent,
    /// Something is on disk but cannot be trusted; the cell runs again. Why.
    Stale(String),
}

/// Whether the cell's files under `out` can be reused: `summary.json` parses and matches the cell's id and
/// config, both records files are there with the digests the summary recorded, `records.jsonl` parses into one
/// record per epoch, and the records give the summary's numbers again.
pub fn cached(out: &Path, cell: &Cell) -> Cached {
    let dir = cell_dir(out, &cell.id);
    let text = match std::fs::read_to_string(dir.join("summary.json")) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Cached::Absent,
        Err(e) => return Cached::Stale(format!("summary.json cannot be read: {e}")),
    };
    let s: CellSummary = match serde_json::from_str(&text) {
        Ok(s) => s,
        Err(e) => {
            return Cached::Stale(format!(
                "summary.json does not parse as this version's summary ({e})"
            ));
        }
    };
    if s.id != cell.id || s.config != cell.config {
        return Cached::Stale("summary.json is of another cell config".into());
    }
    let read = |name: &str| std::fs::read(dir.join(name)).map_err(|e| format!("{name}: {e}"));
    let (csv, jsonl) = match (read("records.csv"), read("records.jsonl")) {
        (Ok(c), Ok(j)) => (c, j),
        (Err(e), _) | (_, Err(e)) => return Cached::Stale(format!("cannot read {e}")),
    };
    let records = match parse_records(&jsonl, "records.jsonl") {
        Ok(r) => r,
        Err(e) => return Cached::Stale(e.to_string()),
    };
    if records.len() != cell.config.expected_records() {
        return Cached::Stale(format!(
            "records.jsonl has {} epoch records, the config has {} epochs",
            records.len(),
            cell.config.expected_records()
        ));
    }
    match RecordsSummary::of(&cell.config, &records, &csv, &jsonl) {
        Ok(derived) if derived == s.outcome => Cached::Finished(Box::new(s)),
        Ok(derived) => Cached::Stale(summary_mismatch(&s.outcome, &derived)),
        Err(e) => Cached::Stale(e.to_string()),
    }
}

/// Says which of a summary's numbers its records do not give.
fn summary_mismatch(saved: &RecordsSummary, derived: &RecordsSummary) -> String {
    let mut what = Vec::new();
    if saved.records_csv_sha256 != derived.records_csv_sha256 {
        what.push("records.csv's digest".to_string());
    }
    if saved.records_jsonl_sha256 != derived.records_jsonl_sha256 {
        what.push("records.jsonl's digest".to_string());
    }
    if saved.final_return != derived.final_return || saved.final_returns != derived.final_returns {
        what.push(format!(
            "the final return ({} in summary.json, {} in the records)",
            saved.final_return, derived.final_return
        ));
    }
    if saved.final_std != derived.final_std
        || saved.epochs != derived.epochs
        || saved.env_steps != derived.env_steps
        || saved.guided_ratio != derived.guided_ratio
    {
        what.push("the epochs, env steps, final std or guided ratio".to_string());
    }
    format!(
        "summary.json and the records disagree on {}",
        what.join(", ")
    )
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
        // A summary left from an earlier, untrusted run must not outlive the records it described.
        let summary = dir.join("summary.json");
        if summary.exists() {
            std::fs::remove_file(&summary).map_err(io_err(&summary))?;
        }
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
        (self.on_epoch)(r);
        Ok(())
    }
}

/// The teacher's demonstrations of a cell ([`load_demo_file`]).
fn load_demos(root: &Path, t: &TeacherConfig, label: &str) -> Result<Demonstrations> {
    load_demo_file(root, &t.demos, &t.demos_sha256, label)
}

/// A cell's demonstrations, refused when the file's content is not the one the cell id hashed.
fn load_demo_file(root: &Path, rel: &str, sha256: &str, label: &str) -> Result<Demonstrations> {
    let path = root.join(rel);
    let bytes = std::fs::read(&path).map_err(io_err(&path))?;
    if sha256_hex(&bytes) != sha256 {
        return Err(BenchError::Invalid {
            file: path.display().to_string(),
            message: format!(
                "{label}: the file changed since the grid was expanded (its SHA-256 is not the cell's \
                 {sha256}); run again to expand the grid on its new content"
            ),
        });
    }
    let text = String::from_utf8_lossy(&bytes);
    Demonstrations::parse(&text, &path.display().to_string()).map_err(|e| BenchError::Env {
        cell: label.to_string(),
        source: e,
    })
}

/// The GP teacher's config of a GP cell.
fn gp_config<'a>(t: &'a TeacherConfig, label: &str) -> Result<&'a tag_policy::GpTeacherConfig> {
    t.gp.as_ref().ok_or_else(|| BenchError::Invalid {
        file: label.to_string(),
        message: "a GP teacher cell needs `teacher.gp`".into(),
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

/// Evaluates the GP teacher alone ([`tag_policy::teacher_episode`]: f(s) clipped to the box, as a
/// deterministic policy) for `cfg.eval_episodes` episodes (episode i reset with `eval_seed + i`). One record,
/// epoch 0.
fn evaluate_teacher<E: Env>(
    teacher: &mut GpTeacher,
    env: &mut E,
    cfg: &CellConfig,
    label: &str,
) -> Result<EpochRecord> {
    let start = Instant::now();
    let t = &cfg.train;
    let returns = (0..t.eval_episodes)
        .map(|i| {
            let seed = t.eval_seed.wrapping_add(i as u64);
            tag_policy::teacher_episode(teacher, env, Some(seed), t.max_eval_episode_steps, |o| {
                o.to_vec()
            })
            .map(|ep| ep.ret)
            .map_err(|e| BenchError::Policy {
                cell: label.to_string(),
                source: e,
            })
        })
        .collect::<Result<Vec<f64>>>()?;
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
    let mut teacher_info = None;
    match method {
        Method::TeacherOnly => {
            let t = cfg.teacher.as_ref().ok_or_else(|| BenchError::Invalid {
                file: label.clone(),
                message: "the teacher alone needs a teacher config".into(),
            })?;
            let demos = load_demos(root, t, &label)?;
            let mut teacher = GpTeacher::fit(&demos, gp_config(t, &label)?).map_err(policy_err)?;
            teacher_info = Some(teacher_json(&teacher));
            let r = evaluate_teacher(&mut teacher, &mut test_env, cfg, &label)?;
            sink.record(&r).map_err(agent_err)?;
        }
        _ => {
            let entry = method.trained().ok_or_else(|| BenchError::NotAvailable {
                algorithm: method.name(),
                reason: "not in the learner registry".into(),
            })?;
            let learner_cfg = cfg.learner.as_ref().ok_or_else(|| BenchError::Invalid {
                file: label.clone(),
                message: "a learner cell needs a learner config".into(),
            })?;
            let own_demos = match (&cfg.demos, entry.uses_demos) {
                (Some(d), true) => Some(load_demo_file(root, &d.path, &d.sha256, &label)?),
                (None, false) => None,
                _ => {
                    return Err(BenchError::Invalid {
                        file: label.clone(),
                        message: format!(
                            "{} {} demonstrations of its own",
                            entry.name,
                            if entry.uses_demos {
                                "needs"
                            } else {
                                "takes no"
                            }
                        ),
                    });
                }
            };
            let mut agent = entry.build(
                learner_cfg,
                &crate::learner::BuildInputs {
                    obs_dim,
                    low: space.low(),
                    high: space.high(),
                    demos: own_demos.as_ref(),
                    label: &label,
                },
            )?;
            let mut gp_guide;
            let mut eu_guide;
            let guide: Option<&mut dyn Guide> = match (method, &cfg.teacher) {
                (Method::Tag(_), Some(t)) => {
                    let demos = load_demos(root, t, &label)?;
                    let teacher =
                        GpTeacher::fit(&demos, gp_config(t, &label)?).map_err(policy_err)?;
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
                (Method::Tag(_) | Method::Tae(_), None) => {
                    return Err(BenchError::Invalid {
                        file: label.clone(),
                        message: "a TAG or TAE cell needs a teacher config".into(),
                    });
                }
                _ => None,
            };
            tag_agents::train(
                &mut *agent,
                &mut env,
                &mut test_env,
                guide,
                &cfg.train,
                &mut sink,
            )
            .map_err(agent_err)?;
        }
    }
    if let Some(e) = sink.error.take() {
        return Err(e);
    }
    drop(sink);
    // The summary is derived from the records as written, exactly as a later run's reuse check derives it.
    let read = |name: &str| {
        let p = dir.join(name);
        std::fs::read(&p).map_err(io_err(&p))
    };
    let (csv, jsonl) = (read("records.csv")?, read("records.jsonl")?);
    let records = parse_records(&jsonl, &dir.join("records.jsonl").display().to_string())?;
    let summary = CellSummary {
        id: cell.id.clone(),
        label: cell.label(),
        config: cfg.clone(),
        git_commit: git_commit.to_string(),
        started_unix_s,
        wall_time_s: start.elapsed().as_secs_f64(),
        outcome: RecordsSummary::of(cfg, &records, &csv, &jsonl)?,
        teacher: teacher_info,
        migrated: None,
    };
    write_summary(&dir, &summary)?;
    Ok(summary)
}

/// Writes a cell's `summary.json` (atomically: it marks the cell finished).
pub fn write_summary(dir: &Path, summary: &CellSummary) -> Result<()> {
    let text = serde_json::to_string_pretty(summary).map_err(|source| BenchError::Json {
        what: "summary".into(),
        source,
    })?;
    write_atomic(&dir.join("summary.json"), text.as_bytes())
}

/// Runs `cells` (duplicates by id once) on `opts.jobs` worker threads, reusing finished ones ([`cached`]).
/// `lock` must be the lock of `opts.out`: one writer per results directory. Returns one outcome per distinct
/// cell, in the order given. Cells that fail or are unavailable do not stop the others.
pub fn run_grid(
    cells: &[Cell],
    opts: &RunOptions,
    lock: &crate::lock::ResultsLock,
) -> Result<Vec<CellOutcome>> {
    if lock.dir() != opts.out {
        return Err(BenchError::Runner(format!(
            "the lock held is on {}, the results go to {}; lock the results directory",
            lock.dir().display(),
            opts.out.display()
        )));
    }
    let mut seen = HashSet::new();
    let cells: Vec<&Cell> = cells.iter().filter(|c| seen.insert(c.id.clone())).collect();
    let mut outcomes: Vec<Option<CellStatus>> = vec![None; cells.len()];
    let mut rerun_because: Vec<Option<String>> = vec![None; cells.len()];
    let mut pending = Vec::new();
    for (i, c) in cells.iter().enumerate() {
        let method = c.config.method()?;
        if let Err(reason) = method.availability() {
            tracing::info!(cell = %c.id, "{}: not available: {reason}", c.label());
            outcomes[i] = Some(CellStatus::Unavailable(reason));
            continue;
        }
        match cached(&opts.out, c) {
            Cached::Finished(s) => {
                tracing::info!(cell = %c.id, "{}: finished earlier, skipped", c.label());
                outcomes[i] = Some(CellStatus::Cached(*s));
            }
            Cached::Absent => pending.push(i),
            Cached::Stale(why) => {
                tracing::warn!(cell = %c.id, "{}: found on disk but rerun: {why}", c.label());
                rerun_because[i] = Some(why);
                pending.push(i);
            }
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
                        let bar = mp.add(ProgressBar::new(cell.config.expected_records() as u64));
                        bar.set_style(cell_style.clone());
                        bar.set_prefix(cell.label());
                        let steps = cell.config.train.steps_per_epoch as u64;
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
                                    s.outcome.final_return,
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
        .zip(rerun_because)
        .map(|((c, s), rerun_because)| CellOutcome {
            cell: (*c).clone(),
            status: s.unwrap_or_else(|| CellStatus::Failed("not run".into())),
            rerun_because,
        })
        .collect())
}

/// Reads the epoch records of a cell.
pub fn load_records(out: &Path, id: &str) -> Result<Vec<EpochRecord>> {
    let p = cell_dir(out, id).join("records.jsonl");
    let bytes = std::fs::read(&p).map_err(io_err(&p))?;
    parse_records(&bytes, &p.display().to_string())
}

/// Parses `records.jsonl` bytes, one epoch record per line; `origin` names them in errors.
fn parse_records(bytes: &[u8], origin: &str) -> Result<Vec<EpochRecord>> {
    let text = std::str::from_utf8(bytes).map_err(|e| BenchError::Invalid {
        file: origin.to_string(),
        message: format!("not UTF-8 text: {e}"),
    })?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            serde_json::from_str(l).map_err(|source| BenchError::Json {
                what: format!("{origin} line {}", i + 1),
                source,
            })
        })
        .collect()
}
