//! What a worker leaves under `<out>/tasks/<id>.json` for each cell it runs (a cluster's array task or a local
//! run's worker): which cell, where, in what state, with the error of a failure. `reproduce-table --status`
//! reads it beside the scheduler's queue.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{BenchError, Result, io_err, write_atomic};
use crate::lock::{TASKS_DIR, host_name, unix_now};

/// What a task did, as `<out>/tasks/<id>.json` says.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskState {
    /// Running (or killed while running: the cell's lock tells which).
    Running,
    /// The cell finished (its `summary.json` is written).
    Finished,
    /// Stopped on a signal at an epoch's end, checkpointed: a resubmission resumes it.
    Stopped,
    /// Failed; the message says why.
    Failed,
}

/// The last word of the last task that ran a cell.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TaskRecord {
    /// The cell's id.
    pub cell: String,
    /// The cell's label.
    pub label: String,
    /// What the task did.
    pub state: TaskState,
    /// The error of a failed task, the epochs of a stopped one; empty otherwise.
    pub message: String,
    /// The scheduler's name of the task (`<array job>_<index>` on Slurm), when it has one.
    pub job: Option<String>,
    /// The task's log file, when the scheduler writes one.
    pub log: Option<PathBuf>,
    /// Where it ran.
    pub host: String,
    /// Its process id.
    pub pid: u32,
    /// Seconds since the Unix epoch when it started.
    pub started_unix_s: u64,
    /// … and when it ended (`None` while running, or when it was killed).
    pub ended_unix_s: Option<u64>,
}

impl TaskRecord {
    /// The record file of cell `id`.
    pub fn path(out: &Path, id: &str) -> PathBuf {
        out.join(TASKS_DIR).join(format!("{id}.json"))
    }

    /// The record of cell `id`, if a task ever ran it.
    pub fn load(out: &Path, id: &str) -> Result<Option<Self>> {
        let p = Self::path(out, id);
        match std::fs::read_to_string(&p) {
            Ok(t) => serde_json::from_str(&t)
                .map(Some)
                .map_err(|source| BenchError::Json {
                    what: p.display().to_string(),
                    source,
                }),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(io_err(&p)(e)),
        }
    }

    /// The record of a local run's worker starting cell `id` (no scheduler, no log of its own: `run.log`).
    pub(crate) fn local(id: &str, label: &str) -> Self {
        Self {
            cell: id.to_string(),
            label: label.to_string(),
            state: TaskState::Running,
            message: String::new(),
            job: None,
            log: None,
            host: host_name(),
            pid: std::process::id(),
            started_unix_s: unix_now(),
            ended_unix_s: None,
        }
    }

    pub(crate) fn save(&self, out: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self).map_err(|source| BenchError::Json {
            what: "task record".into(),
            source,
        })?;
        write_atomic(&Self::path(out, &self.cell), text.as_bytes())
    }
}
