//! Where each cell of a grid stands: from the results directory (locks, task records, checkpoints, logs) and
//! `squeue`.

use std::path::Path;

use crate::cell::{Cached, cached, cell_dir};
use crate::cell_config::Cell;
use crate::error::{BenchError, Result};
use crate::lock::CellLock;
use crate::task_record::{TaskRecord, TaskState};

use super::{Queued, Submission, submissions};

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
    pub(super) fn taken(&self) -> bool {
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
