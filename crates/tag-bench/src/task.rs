//! One cell run by its id, as a cluster's array task runs it: the same files a local run writes
//! ([`crate::runner::run_cell`]: records, checkpoints, `summary.json` last), so that a cluster run and a local
//! run of one grid give the same tables bit for bit, and a task killed or stopped mid-run is resumed from its
//! checkpoint by the next one.
//!
//! Locks ([`crate::lock`]): a task holds the results directory shared (tasks run side by side; a local run is
//! kept out) and its cell exclusively (one cell never runs twice at once). Each task leaves a
//! [`TaskRecord`] under `<out>/tasks/<id>.json` (running, finished, stopped or failed, with the error), which is
//! what `reproduce-table --status` reads beside the scheduler's queue.

use std::path::{Path, PathBuf};
use std::time::Duration;

use tag_agents::{AgentError, StopFlag};

use crate::cell::CellSummary;
use crate::error::{BenchError, Result};
use crate::lock::{CellLock, ResultsLock, TASKS_DIR, host_name, unix_now};
use crate::plan::{Plan, ReproduceOptions};
use crate::runner::{Prepared, RunOptions, prepare};
use crate::task_record::{TaskRecord, TaskState};

/// How long a task waits for an exclusive holder of the results directory to let go: the submitting command
/// holds it while it writes the submission, a moment before the scheduler may start the first task.
pub const SHARED_LOCK_WAIT: Duration = Duration::from_secs(60);

/// What a task runs: the grid (the same options as the submitting `reproduce-table`), and how.
#[derive(Clone, Debug)]
pub struct TaskOptions {
    /// The grid and the results directory, as the submission had them (`jobs` and `progress` are not used).
    pub reproduce: ReproduceOptions,
    /// The commit the summary records: the submitting checkout's, whose build the task runs.
    pub git_commit: String,
    /// Raised by the task's SIGTERM handler: the cell checkpoints at its epoch's end and stops.
    pub stop: StopFlag,
    /// The scheduler's name of the task, for its record.
    pub job: Option<String>,
    /// The task's log file, for its record.
    pub log: Option<PathBuf>,
    /// How long to wait for an exclusive holder of the results directory ([`SHARED_LOCK_WAIT`]).
    pub lock_wait: Duration,
}

/// How a task ended, when it did not fail.
#[derive(Clone, Debug, PartialEq)]
pub enum TaskOutcome {
    /// The cell ran to its end.
    Ran(Box<CellSummary>),
    /// The cell was finished on disk already: nothing ran.
    AlreadyFinished(Box<CellSummary>),
    /// Stopped on request after this many epochs, its checkpoint written.
    Stopped {
        /// Epochs done and checkpointed.
        epochs_done: usize,
    },
}

/// Runs the cell `id` of the grid `opts.reproduce` describes into its results directory, on one thread (as a
/// local worker does, so that the numbers are a local run's), resuming it from its checkpoint when it has one.
/// Refused when the id is not in the grid (the specs, demonstrations or options changed since the
/// submission), when a local run holds the directory, or when another task runs the cell.
pub fn run_task(opts: &TaskOptions, id: &str) -> Result<TaskOutcome> {
    let out = &opts.reproduce.out;
    probe_writable(out)?;
    let _dir = ResultsLock::acquire_shared(out, opts.lock_wait)?;
    let _cell = CellLock::acquire(out, id)?;
    let mut record = TaskRecord {
        cell: id.to_string(),
        label: id.to_string(),
        state: TaskState::Running,
        message: String::new(),
        job: opts.job.clone(),
        log: opts.log.clone(),
        host: host_name(),
        pid: std::process::id(),
        started_unix_s: unix_now(),
        ended_unix_s: None,
    };
    record.save(out)?;
    // A panic fails the task by name with its record saying so, as a local worker's does.
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        run_locked(opts, id, &mut record)
    }))
    .unwrap_or_else(|p| Err(crate::pool::panicked(&*p)));
    record.ended_unix_s = Some(unix_now());
    match &result {
        Ok(TaskOutcome::Ran(_) | TaskOutcome::AlreadyFinished(_)) => {
            record.state = TaskState::Finished;
        }
        Ok(TaskOutcome::Stopped { epochs_done }) => {
            record.state = TaskState::Stopped;
            record.message =
                format!("stopped on a signal after {epochs_done} epochs, checkpointed");
        }
        Err(e) => {
            record.state = TaskState::Failed;
            record.message = e.to_string();
        }
    }
    record.save(out)?;
    result
}

fn run_locked(opts: &TaskOptions, id: &str, record: &mut TaskRecord) -> Result<TaskOutcome> {
    let r = &opts.reproduce;
    let cell = Plan::load(r)?
        .cells()
        .into_iter()
        .find(|c| c.id == id)
        .ok_or_else(|| BenchError::Invalid {
            file: r.out.display().to_string(),
            message: format!(
                "cell {id} is not in the grid of preset `{}` (tables {:?}) as the specs and demonstrations \
                 read now: they changed since the cell was submitted; submit the grid again",
                r.preset, r.tables
            ),
        })?;
    record.label = cell.label();
    record.save(&r.out)?;
    crate::cell_env::runnable(&cell.config)?;
    let here = crate::provenance::git_commit(&r.root);
    if here != opts.git_commit {
        tracing::warn!(
            "the checkout is at {here}, the task runs the build submitted at {}; its summary records the latter",
            opts.git_commit
        );
    }
    if let Prepared::Finished(s) = prepare(&r.out, &cell)? {
        return Ok(TaskOutcome::AlreadyFinished(s));
    }
    let run = RunOptions {
        root: r.root.clone(),
        out: r.out.clone(),
        jobs: 1,
        progress: false,
        git_commit: opts.git_commit.clone(),
        checkpoint_every_s: crate::runner::checkpoint_every_s()?,
        stop: opts.stop.clone(),
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .map_err(|e| BenchError::Runner(e.to_string()))?;
    tracing::info!(cell = %cell.id, "{}: started", cell.label());
    match pool.install(|| crate::runner::run_cell(&cell, &run, &|_| {})) {
        Ok(s) => {
            tracing::info!(cell = %cell.id, "{}: final return {:.2} in {:.1} s", cell.label(), s.outcome.final_return, s.wall_time_s);
            Ok(TaskOutcome::Ran(Box::new(s)))
        }
        Err(BenchError::Agent {
            source: AgentError::Stopped { epochs_done },
            ..
        }) => Ok(TaskOutcome::Stopped { epochs_done }),
        Err(e) => Err(e),
    }
}

/// Refuses a results directory this task cannot write, saying so in words a cluster user acts on.
fn probe_writable(out: &Path) -> Result<()> {
    let probe = out
        .join(TASKS_DIR)
        .join(format!(".probe-{}-{}", host_name(), std::process::id()));
    let r = probe
        .parent()
        .map_or(Ok(()), std::fs::create_dir_all)
        .and_then(|()| std::fs::write(&probe, b""))
        .and_then(|()| std::fs::remove_file(&probe));
    r.map_err(|e| BenchError::Invalid {
        file: out.display().to_string(),
        message: format!(
            "the results directory is not writable from this task on {} ({e}): put it on a filesystem that every \
             compute node mounts read-write (a shared home or scratch), and submit again",
            host_name()
        ),
    })
}
