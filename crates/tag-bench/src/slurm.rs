//! The Slurm launcher: a grid's unfinished cells as one `sbatch` job array, one array task per cell, each
//! running the cell by id ([`crate::task::run_task`]) into the shared results directory; and the grid's status
//! from the results directory and `squeue`.
//!
//! A submission lives in `<out>/slurm/<name>/`: `job.sh` (the array script: `#!/bin/bash`, the `#SBATCH`
//! options, the submitting build's binary and commit), `cells.txt` (array index i runs the cell on line i),
//! `submission.json` (the job id and provenance) and `logs/<index>.out` (each task's stdout and stderr, appended
//! across requeues). The binary is copied to `<out>/slurm/bin/xtask-<sha256>` first, so that a rebuild after the
//! submission cannot change what its tasks run.

use std::ffi::OsStr;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use serde::{Deserialize, Serialize};

use crate::cell::{Cached, cached, cell_dir};
use crate::cell_config::Cell;
use crate::error::{BenchError, Result, io_err, write_atomic};
use crate::lock::{CellLock, ResultsLock, unix_now};
use crate::task_record::{TaskRecord, TaskState};

/// The directory of the submissions inside a results directory.
pub const SLURM_DIR: &str = "slurm";

/// Seconds before its time limit that Slurm sends a task SIGTERM (`--signal=B:TERM@<s>`) unless told otherwise:
/// the cell finishes the epoch under way, checkpoints and exits. A delayed-MuJoCo epoch of 5000 steps takes
/// about a minute on one core; five give room for a slower node.
pub const DEFAULT_SIGNAL_MARGIN_S: u32 = 300;

/// The `sbatch` options of a submission, checked once.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SlurmOptions {
    partition: Option<String>,
    time: Option<String>,
    cpus_per_task: u32,
    max_parallel: Option<u32>,
    signal_margin_s: u32,
}

impl SlurmOptions {
    /// Checks the options: a partition name Slurm could have, a time limit `HH:MM:SS` or `D-HH:MM:SS` longer
    /// than the signal margin, at least one CPU per task, a throttle of at least 1.
    pub fn new(
        partition: Option<String>,
        time: Option<String>,
        cpus_per_task: u32,
        max_parallel: Option<u32>,
        signal_margin_s: u32,
    ) -> Result<Self> {
        let bad = |flag: &str, message: String| BenchError::Invalid {
            file: flag.into(),
            message,
        };
        if let Some(p) = &partition
            && (p.is_empty()
                || !p
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || "_-.".contains(c)))
        {
            return Err(bad(
                "--partition",
                format!("{p:?} is not a partition name (letters, digits, `_`, `-`, `.`)"),
            ));
        }
        if let Some(t) = &time {
            let s = time_limit_s(t).ok_or_else(|| {
                bad(
                    "--time",
                    format!("{t:?} is not a time limit: give HH:MM:SS or D-HH:MM:SS"),
                )
            })?;
            if s <= u64::from(signal_margin_s) {
                return Err(bad(
                    "--time",
                    format!(
                        "{t} is not longer than the {signal_margin_s} s before the limit at which a task is told to \
                         checkpoint and stop; give a longer --time or a shorter --signal-margin"
                    ),
                ));
            }
        }
        if cpus_per_task == 0 {
            return Err(bad("--cpus-per-task", "give at least 1".into()));
        }
        if max_parallel == Some(0) {
            return Err(bad(
                "--max-parallel",
                "give at least 1 (or leave it out: no throttle)".into(),
            ));
        }
        Ok(Self {
            partition,
            time,
            cpus_per_task,
            max_parallel,
            signal_margin_s,
        })
    }
}

/// Seconds of a Slurm time limit written `HH:MM:SS` or `D-HH:MM:SS` (minutes and seconds below 60).
fn time_limit_s(t: &str) -> Option<u64> {
    let (days, hms) = match t.split_once('-') {
        Some((d, rest)) => (d.parse::<u64>().ok()?, rest),
        None => (0, t),
    };
    let parts: Vec<&str> = hms.split(':').collect();
    let [h, m, s] = parts.as_slice() else {
        return None;
    };
    let num = |x: &str| {
        (!x.is_empty() && x.chars().all(|c| c.is_ascii_digit()))
            .then(|| x.parse::<u64>().ok())
            .flatten()
    };
    let (h, m, s) = (num(h)?, num(m)?, num(s)?);
    (m < 60 && s < 60).then_some(((days * 24 + h) * 60 + m) * 60 + s)
}

/// The Slurm commands, found on the `PATH`.
#[derive(Clone, Debug)]
pub struct Slurm {
    sbatch: PathBuf,
    squeue: PathBuf,
    scontrol: PathBuf,
}

/// One array task in `squeue`'s list.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Queued {
    /// The array's job id.
    pub job: String,
    /// The task's index in the array.
    pub index: usize,
    /// Slurm's state (`PENDING`, `RUNNING`, …).
    pub state: String,
}

impl Slurm {
    /// Finds `sbatch`, `squeue` and `scontrol` on the `PATH`.
    pub fn find() -> Result<Self> {
        Self::find_in(&std::env::var_os("PATH").unwrap_or_default())
    }

    /// Finds them in the directories of `path` (a `PATH`-like list).
    pub fn find_in(path: &OsStr) -> Result<Self> {
        let which = |name: &str| {
            std::env::split_paths(path)
                .map(|d| d.join(name))
                .find(|p| p.is_file())
                .ok_or_else(|| BenchError::Slurm {
                    message: format!(
                        "`{name}` is not on the PATH: run on a machine of the Slurm cluster (its login node), \
                         or leave out --launcher slurm to run the cells here"
                    ),
                })
        };
        Ok(Self {
            sbatch: which("sbatch")?,
            squeue: which("squeue")?,
            scontrol: which("scontrol")?,
        })
    }

    fn run(&self, prog: &Path, args: &[&str]) -> Result<String> {
        let out = Command::new(prog)
            .args(args)
            .output()
            .map_err(|e| BenchError::Slurm {
                message: format!("could not run {}: {e}", prog.display()),
            })?;
        if !out.status.success() {
            return Err(BenchError::Slurm {
                message: format!(
                    "`{} {}` failed ({}): {}",
                    prog.display(),
                    args.join(" "),
                    out.status,
                    String::from_utf8_lossy(&out.stderr).trim()
                ),
            });
        }
        Ok(String::from_utf8_lossy(&out.stdout).into_owned())
    }

    /// Refuses a partition the cluster does not have.
    pub fn check_partition(&self, partition: &str) -> Result<()> {
        self.run(&self.scontrol, &["show", "partition", partition])
            .map(|_| ())
            .map_err(|e| BenchError::Slurm {
                message: format!(
                    "the cluster has no partition {partition:?} (`sinfo -s` lists them): {e}"
                ),
            })
    }

    /// Submits a batch script; returns the job id.
    pub fn sbatch(&self, script: &Path) -> Result<String> {
        let s = script.display().to_string();
        parse_job_id(&self.run(&self.sbatch, &["--parsable", &s])?)
    }

    /// This user's array tasks still in the queue, one line per task.
    pub fn queue(&self) -> Result<Vec<Queued>> {
        Ok(parse_queue(&self.run(
            &self.squeue,
            &["--me", "-h", "-r", "-o", "%F %K %T"],
        )?))
    }
}

/// The job id of `sbatch --parsable`'s output (`<id>` or `<id>;<cluster>`).
pub fn parse_job_id(text: &str) -> Result<String> {
    let id = text.trim().split(';').next().unwrap_or("").trim();
    if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
        return Err(BenchError::Slurm {
            message: format!("sbatch printed {text:?}, not a job id"),
        });
    }
    Ok(id.to_string())
}

/// `squeue -h -r -o "%F %K %T"`'s lines as array tasks (lines of jobs that are not array tasks are left out).
pub fn parse_queue(text: &str) -> Vec<Queued> {
    text.lines()
        .filter_map(|l| {
            let mut w = l.split_whitespace();
            let (job, index, state) = (w.next()?, w.next()?, w.next()?);
            Some(Queued {
                job: job.to_string(),
                index: index.parse().ok()?,
                state: state.to_string(),
            })
        })
        .collect()
}

/// A submission's record, `<out>/slurm/<name>/submission.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Submission {
    /// Its directory's name under `<out>/slurm/`.
    pub name: String,
    /// Slurm's job id of the array (`None` if `sbatch` refused it).
    pub job_id: Option<String>,
    /// The cell of each array index.
    pub cells: Vec<String>,
    /// The commit of the submitting checkout (the build its tasks run).
    pub git_commit: String,
    /// The binary the tasks run.
    pub binary: PathBuf,
    /// The submitting command line.
    pub command: String,
    /// Seconds since the Unix epoch.
    pub submitted_unix_s: u64,
}

impl Submission {
    /// A task's log file.
    pub fn log(&self, out: &Path, index: usize) -> PathBuf {
        out.join(SLURM_DIR)
            .join(&self.name)
            .join("logs")
            .join(format!("{index}.out"))
    }
}

/// The submissions made into `out`, oldest first.
pub fn submissions(out: &Path) -> Result<Vec<Submission>> {
    let dir = out.join(SLURM_DIR);
    let entries = match std::fs::read_dir(&dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(io_err(&dir)(e)),
    };
    let mut v = Vec::new();
    for e in entries {
        let p = e.map_err(io_err(&dir))?.path().join("submission.json");
        if let Ok(text) = std::fs::read_to_string(&p) {
            let s: Submission = serde_json::from_str(&text).map_err(|source| BenchError::Json {
                what: p.display().to_string(),
                source,
            })?;
            v.push(s);
        }
    }
    v.sort_by(|a, b| a.name.cmp(&b.name));
    Ok(v)
}

/// Where a cell of the grid stands.
#[derive(Clone, Debug, PartialEq)]
pub enum CellState {
    /// Finished on disk (its files check out).
    Finished,
    /// A task (a cluster task or a local run's worker) holds it now.
    Running {
        /// The task, as the scheduler names it (`None`: a local run).
        job: Option<String>,
        /// Where.
        host: String,
        /// Epochs recorded so far, of the cell's epochs, and the time the rest would take at the mean pace
        /// of those recorded (from `records.jsonl`; `None` before its first epoch).
        progress: Option<Progress>,
    },
    /// Not running, not finished, and a checkpoint is on disk that passes every check a resume makes: the next
    /// run resumes it from there.
    Checkpointed {
        /// Epochs the checkpoint holds.
        epochs_done: usize,
        /// The cell's epochs.
        epochs: usize,
    },
    /// Not running, not finished, and a checkpoint is on disk that a resume would refuse: the next run
    /// starts the cell again from epoch 0.
    Restarts {
        /// Which check failed.
        why: String,
    },
    /// Waiting in the queue (or starting).
    Queued {
        /// `<array job>_<index>`.
        job: String,
        /// Slurm's state.
        state: String,
    },
    /// Stopped on a signal (time limit, preemption), checkpointed: a resubmission resumes it.
    Stopped {
        /// What the task said.
        message: String,
    },
    /// The last task that ran it failed.
    Failed {
        /// The error.
        message: String,
        /// The last lines of its log.
        log_tail: Vec<String>,
    },
    /// Submitted, neither running, queued nor finished, and no task said why: killed (the time limit's
    /// SIGKILL, `scancel`, a node lost) or failed before it could write a word (its log says).
    Lost {
        /// The last lines of its log.
        log_tail: Vec<String>,
    },
    /// Never submitted (or never run locally).
    NotStarted,
    /// This build cannot run it.
    Unavailable(String),
}

impl CellState {
    /// A short word for a table of states.
    pub fn word(&self) -> &'static str {
        match self {
            CellState::Finished => "finished",
            CellState::Running { .. } => "running",
            CellState::Checkpointed { .. } => "checkpointed",
            CellState::Restarts { .. } => "restarts",
            CellState::Queued { .. } => "pending",
            CellState::Stopped { .. } => "stopped",
            CellState::Failed { .. } => "failed",
            CellState::Lost { .. } => "lost",
            CellState::NotStarted => "not started",
            CellState::Unavailable(_) => "not available",
        }
    }

    /// Whether a submission should leave the cell out: done, or in Slurm's hands now.
    fn taken(&self) -> bool {
        matches!(
            self,
            CellState::Finished | CellState::Running { .. } | CellState::Queued { .. }
        )
    }
}

/// How far a running cell is.
#[derive(Clone, Debug, PartialEq)]
pub struct Progress {
    /// Epochs recorded.
    pub epochs: usize,
    /// Of the cell's epochs.
    pub of: usize,
    /// Seconds the remaining epochs would take at the mean wall time of those recorded.
    pub eta_s: f64,
}

/// A cell's progress from its `records.jsonl` (lines and their `wall_time_s`); `None` when it has none. A line
/// being written (no newline yet) or unreadable is not counted.
fn progress(out: &Path, cell: &Cell) -> Option<Progress> {
    let text =
        std::fs::read_to_string(cell_dir(out, &cell.id).join(tag_agents::RECORDS_JSONL)).ok()?;
    let walls: Vec<f64> = text
        .split_inclusive('\n')
        .filter(|l| l.ends_with('\n'))
        .filter_map(|l| serde_json::from_str::<tag_agents::EpochRecord>(l).ok())
        .map(|r| r.wall_time_s)
        .collect();
    if walls.is_empty() {
        return None;
    }
    let of = cell.config.expected_records();
    let mean = walls.iter().sum::<f64>() / walls.len() as f64;
    Some(Progress {
        epochs: walls.len(),
        of,
        eta_s: mean * of.saturating_sub(walls.len()) as f64,
    })
}

/// The last `n` lines of a file (none when it cannot be read).
fn tail(path: &Path, n: usize) -> Vec<String> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..]
        .iter()
        .map(|l| l.to_string())
        .collect()
}

/// Lines of a failed or lost task's log shown by the status.
pub const LOG_TAIL_LINES: usize = 8;

/// Where each cell stands: from its files and lock under `out`, the tasks' records, the submissions and (when
/// given) Slurm's queue.
pub fn status(out: &Path, cells: &[Cell], queue: Option<&[Queued]>) -> Result<Vec<CellState>> {
    let subs = submissions(out)?;
    // The latest submission of each cell, with its index there.
    let mut latest: std::collections::HashMap<&str, (&Submission, usize)> = Default::default();
    for s in &subs {
        for (i, id) in s.cells.iter().enumerate() {
            latest.insert(id.as_str(), (s, i));
        }
    }
    let queued = |id: &str| -> Option<CellState> {
        let q = queue?;
        subs.iter().rev().find_map(|s| {
            let job = s.job_id.as_deref()?;
            let i = s.cells.iter().position(|c| c == id)?;
            q.iter()
                .find(|t| t.job == job && t.index == i)
                .map(|t| CellState::Queued {
                    job: format!("{job}_{i}"),
                    state: t.state.clone(),
                })
        })
    };
    cells
        .iter()
        .map(|c| {
            if matches!(cached(out, c), Cached::Finished(_)) {
                return Ok(CellState::Finished);
            }
            if let Err(BenchError::NotAvailable { reason, .. }) =
                crate::cell_env::runnable(&c.config)
            {
                return Ok(CellState::Unavailable(reason));
            }
            if CellLock::is_held(out, &c.id)? {
                // Read after the lock was seen held: the record of the task that holds it (a holder writes
                // its record just after taking the lock).
                let record = TaskRecord::load(out, &c.id)?;
                return Ok(CellState::Running {
                    job: record.as_ref().and_then(|r| r.job.clone()),
                    host: record.map(|r| r.host).unwrap_or_default(),
                    progress: progress(out, c),
                });
            }
            // What a rerun would do with the checkpoint on disk: every check a resume makes, read-only (the
            // tensor files' digests included, so a damaged one shows here, not at the next run).
            let dir = cell_dir(out, &c.id);
            let checkpointed =
                match crate::runner::resumable(&crate::runner::checkpoint_dir(&dir), &c.id, &dir) {
                    Ok(Some(i)) => Some(CellState::Checkpointed {
                        epochs_done: i.epochs_done,
                        epochs: c.config.expected_records(),
                    }),
                    Ok(None) => None,
                    Err(why) => Some(CellState::Restarts { why }),
                };
            if let Some(q) = queued(&c.id) {
                return Ok(q);
            }
            let record = TaskRecord::load(out, &c.id)?;
            let log_of = |r: &TaskRecord| {
                r.log
                    .clone()
                    .or_else(|| latest.get(c.id.as_str()).map(|(s, i)| s.log(out, *i)))
            };
            Ok(match record {
                Some(r) => match r.state {
                    TaskState::Stopped => match checkpointed {
                        Some(restarts @ CellState::Restarts { .. }) => restarts,
                        _ => CellState::Stopped { message: r.message },
                    },
                    TaskState::Failed => CellState::Failed {
                        log_tail: log_of(&r)
                            .map(|p| tail(&p, LOG_TAIL_LINES))
                            .unwrap_or_default(),
                        message: r.message,
                    },
                    // Its record says running or finished, yet the cell is neither held nor finished on disk: a
                    // local run killed with a checkpoint to resume from, or a task lost.
                    TaskState::Running | TaskState::Finished => match checkpointed {
                        Some(c) if r.job.is_none() => c,
                        _ => CellState::Lost {
                            log_tail: log_of(&r)
                                .map(|p| tail(&p, LOG_TAIL_LINES))
                                .unwrap_or_default(),
                        },
                    },
                },
                None => match latest.get(c.id.as_str()) {
                    Some((s, i)) if s.job_id.is_some() => CellState::Lost {
                        log_tail: tail(&s.log(out, *i), LOG_TAIL_LINES),
                    },
                    _ => checkpointed.unwrap_or(CellState::NotStarted),
                },
            })
        })
        .collect()
}

/// What [`submit`] needs besides the grid.
#[derive(Clone, Debug)]
pub struct SubmitRequest<'a> {
    /// The results directory (shared with the compute nodes).
    pub out: &'a Path,
    /// The checked `sbatch` options.
    pub options: &'a SlurmOptions,
    /// The binary that runs a task: the submitting one.
    pub exe: &'a Path,
    /// The arguments of a task's command after the binary, up to the cell: the task appends
    /// `--cells-file <file> --index $SLURM_ARRAY_TASK_ID`.
    pub task_args: Vec<String>,
    /// The commit of the submitting checkout.
    pub git_commit: &'a str,
    /// The submitting command line, for provenance.
    pub command: String,
    /// Environment variables the tasks are given (name, value), e.g. `TAG_CHECKPOINT_EVERY_S`.
    pub env: Vec<(String, String)>,
}

/// What a submission did.
#[derive(Clone, Debug, PartialEq)]
pub struct SubmitOutcome {
    /// The submission (`None` when every cell was finished, running or queued already).
    pub submission: Option<Submission>,
    /// Cells finished on disk already.
    pub finished: usize,
    /// Cells running or queued from an earlier submission, left out.
    pub in_flight: usize,
    /// Cells this build cannot run, left out.
    pub unavailable: usize,
}

/// Submits the cells of `cells` that are neither finished, running nor queued as one job array. Holds `lock`
/// (the results directory's exclusive lock) while it decides and writes the submission, and lets it go before
/// `sbatch`, so that the tasks can take it shared.
pub fn submit(
    req: &SubmitRequest<'_>,
    cells: &[Cell],
    slurm: &Slurm,
    lock: ResultsLock,
) -> Result<SubmitOutcome> {
    lock.guards(req.out)?;
    if let Some(p) = &req.options.partition {
        slurm.check_partition(p)?;
    }
    let queue = slurm.queue()?;
    let states = status(req.out, cells, Some(&queue))?;
    let (mut finished, mut in_flight, mut unavailable) = (0, 0, 0);
    let mut todo = Vec::new();
    for (c, s) in cells.iter().zip(&states) {
        match s {
            CellState::Finished => finished += 1,
            CellState::Unavailable(_) => unavailable += 1,
            s if s.taken() => in_flight += 1,
            _ => {
                // Files that cannot be trusted lose their checkpoint now, as a local run's would.
                crate::runner::prepare(req.out, c)?;
                todo.push(c.id.clone());
            }
        }
    }
    if todo.is_empty() {
        return Ok(SubmitOutcome {
            submission: None,
            finished,
            in_flight,
            unavailable,
        });
    }
    let root = req.out.join(SLURM_DIR);
    let binary = install_binary(req.exe, &root.join("bin"))?;
    let n = submissions(req.out)?.len() + 1;
    let name = format!("{n:04}-{}", unix_now());
    let dir = root.join(&name);
    std::fs::create_dir_all(dir.join("logs")).map_err(io_err(&dir))?;
    let cells_file = dir.join("cells.txt");
    write_atomic(&cells_file, format!("{}\n", todo.join("\n")).as_bytes())?;
    let script = dir.join("job.sh");
    write_atomic(
        &script,
        job_script(req, &binary, &cells_file, &dir, todo.len()).as_bytes(),
    )?;
    let mut sub = Submission {
        name,
        job_id: None,
        cells: todo,
        git_commit: req.git_commit.to_string(),
        binary,
        command: req.command.clone(),
        submitted_unix_s: unix_now(),
    };
    let save = |s: &Submission| {
        let text = serde_json::to_string_pretty(s).map_err(|source| BenchError::Json {
            what: "submission.json".into(),
            source,
        })?;
        write_atomic(&dir.join("submission.json"), text.as_bytes())
    };
    save(&sub)?;
    drop(lock);
    sub.job_id = Some(slurm.sbatch(&script)?);
    save(&sub)?;
    Ok(SubmitOutcome {
        submission: Some(sub),
        finished,
        in_flight,
        unavailable,
    })
}

/// Copies the binary to `bin/xtask-<first 16 hex of its SHA-256>` (once per content) and returns the copy.
fn install_binary(exe: &Path, bin: &Path) -> Result<PathBuf> {
    let bytes = std::fs::read(exe).map_err(io_err(exe))?;
    let digest = tag_io::sha256_hex(&bytes);
    let dest = bin.join(format!("xtask-{}", &digest[..16]));
    if !dest.is_file() {
        write_atomic(&dest, &bytes)?;
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(&dest, std::fs::Permissions::from_mode(0o755))
                .map_err(io_err(&dest))?;
        }
    }
    Ok(dest)
}

/// A word for a shell: single-quoted, with `'` written `'\''`.
fn sh_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// The array script.
fn job_script(
    req: &SubmitRequest<'_>,
    binary: &Path,
    cells_file: &Path,
    dir: &Path,
    n: usize,
) -> String {
    let o = req.options;
    let mut s = String::from("#!/bin/bash\n");
    let _ = writeln!(
        s,
        "# tag-rs: {n} cell(s) of `{}`, at commit {}.",
        req.command, req.git_commit
    );
    let _ = writeln!(s, "#SBATCH --job-name=tag-rs");
    let throttle = o.max_parallel.map(|k| format!("%{k}")).unwrap_or_default();
    let _ = writeln!(s, "#SBATCH --array=0-{}{throttle}", n - 1);
    let _ = writeln!(
        s,
        "#SBATCH --output={}",
        dir.join("logs").join("%a.out").display()
    );
    let _ = writeln!(s, "#SBATCH --open-mode=append");
    let _ = writeln!(s, "#SBATCH --cpus-per-task={}", o.cpus_per_task);
    let _ = writeln!(s, "#SBATCH --ntasks=1");
    if let Some(t) = &o.time {
        let _ = writeln!(s, "#SBATCH --time={t}");
    }
    if let Some(p) = &o.partition {
        let _ = writeln!(s, "#SBATCH --partition={p}");
    }
    // A preempted task goes back to the queue; SIGTERM to this shell (exec'd into the binary) ahead of the time
    // limit lets the cell checkpoint at its epoch's end.
    let _ = writeln!(s, "#SBATCH --requeue");
    let _ = writeln!(s, "#SBATCH --signal=B:TERM@{}", o.signal_margin_s);
    let _ = writeln!(s, "set -eu");
    for (k, v) in &req.env {
        let _ = writeln!(s, "export {k}={}", sh_quote(v));
    }
    let _ = writeln!(
        s,
        "export TAG_SUBMITTED_COMMIT={}",
        sh_quote(req.git_commit)
    );
    let mut cmd = vec![sh_quote(&binary.display().to_string())];
    cmd.extend(req.task_args.iter().map(|a| sh_quote(a)));
    cmd.push("--cells-file".into());
    cmd.push(sh_quote(&cells_file.display().to_string()));
    cmd.push("--index".into());
    cmd.push("\"$SLURM_ARRAY_TASK_ID\"".into());
    let _ = writeln!(s, "exec {}", cmd.join(" "));
    s
}

/// The cell on line `index` of a submission's `cells.txt`.
pub fn cell_of_index(cells_file: &Path, index: usize) -> Result<String> {
    let text = crate::error::read_to_string(cells_file)?;
    text.lines()
        .nth(index)
        .map(|l| l.trim().to_string())
        .filter(|l| !l.is_empty())
        .ok_or_else(|| BenchError::Invalid {
            file: cells_file.display().to_string(),
            message: format!(
                "no cell on line {index} ({} lines): the array has more tasks than the file",
                text.lines().count()
            ),
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_limits_are_read_as_slurm_writes_them() {
        assert_eq!(time_limit_s("01:30:00"), Some(5400));
        assert_eq!(time_limit_s("2-00:00:05"), Some(2 * 86400 + 5));
        assert_eq!(time_limit_s("100:00:00"), Some(360_000));
        for bad in [
            "90",
            "1:60:00",
            "00:00:60",
            "a-01:00:00",
            "1:2",
            "",
            "01:00:00 ",
        ] {
            assert_eq!(time_limit_s(bad), None, "{bad:?}");
        }
    }

    #[test]
    fn options_are_checked_once() {
        assert!(
            SlurmOptions::new(
                Some("gpu-a100".into()),
                Some("04:00:00".into()),
                1,
                Some(8),
                300
            )
            .is_ok()
        );
        let err = |r: Result<SlurmOptions>| r.unwrap_err().to_string();
        assert!(
            err(SlurmOptions::new(Some("a b".into()), None, 1, None, 300)).contains("--partition")
        );
        assert!(err(SlurmOptions::new(None, Some("4h".into()), 1, None, 300)).contains("HH:MM:SS"));
        assert!(
            err(SlurmOptions::new(
                None,
                Some("00:05:00".into()),
                1,
                None,
                300
            ))
            .contains("--signal-margin")
        );
        assert!(err(SlurmOptions::new(None, None, 0, None, 300)).contains("--cpus-per-task"));
        assert!(err(SlurmOptions::new(None, None, 1, Some(0), 300)).contains("--max-parallel"));
    }

    #[test]
    fn sbatch_and_squeue_output_is_parsed() {
        assert_eq!(parse_job_id("1234\n").unwrap(), "1234");
        assert_eq!(parse_job_id("77;cluster-a\n").unwrap(), "77");
        assert!(parse_job_id("sbatch: error: nope").is_err());
        let q = parse_queue("12 3 PENDING\n12 0 RUNNING\n13 N/A RUNNING\n");
        assert_eq!(
            q,
            vec![
                Queued {
                    job: "12".into(),
                    index: 3,
                    state: "PENDING".into()
                },
                Queued {
                    job: "12".into(),
                    index: 0,
                    state: "RUNNING".into()
                },
            ]
        );
    }

    #[test]
    fn no_sbatch_on_the_path_says_where_to_run() {
        let dir = std::env::temp_dir().join(format!("tag-slurm-nopath-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let e = Slurm::find_in(dir.as_os_str()).unwrap_err().to_string();
        assert!(
            e.contains("`sbatch` is not on the PATH") && e.contains("--launcher"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_job_script_is_an_array_with_its_throttle_signal_and_quoted_command() {
        let o = SlurmOptions::new(
            Some("long".into()),
            Some("1-00:00:00".into()),
            2,
            Some(4),
            300,
        )
        .unwrap();
        let req = SubmitRequest {
            out: Path::new("/shared/res"),
            options: &o,
            exe: Path::new("/x"),
            task_args: vec!["run-cell".into(), "--out".into(), "/shared/it's".into()],
            git_commit: "abc",
            command: "reproduce-table --preset paper".into(),
            env: vec![("TAG_CHECKPOINT_EVERY_S".into(), "60".into())],
        };
        let s = job_script(
            &req,
            Path::new("/shared/res/slurm/bin/xtask-1"),
            Path::new("/c.txt"),
            Path::new("/d"),
            5,
        );
        assert!(s.starts_with("#!/bin/bash\n"));
        for line in [
            "#SBATCH --array=0-4%4",
            "#SBATCH --output=/d/logs/%a.out",
            "#SBATCH --cpus-per-task=2",
            "#SBATCH --time=1-00:00:00",
            "#SBATCH --partition=long",
            "#SBATCH --requeue",
            "#SBATCH --signal=B:TERM@300",
            "export TAG_CHECKPOINT_EVERY_S='60'",
            "exec '/shared/res/slurm/bin/xtask-1' 'run-cell' '--out' '/shared/it'\\''s' --cells-file '/c.txt' --index \"$SLURM_ARRAY_TASK_ID\"",
        ] {
            assert!(s.lines().any(|l| l == line), "missing {line:?} in\n{s}");
        }
    }
}
