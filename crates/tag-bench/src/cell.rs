//! The files of one cell under `<out>/cells/<id>/`: the epoch records (`records.csv`, `records.jsonl`, written
//! as the run goes), `summary.json` (written last), and the check that decides whether a cell on disk may be
//! reused.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use tag_agents::{EpochRecord, RecordFiles, RecordSink};

use crate::cell_config::{Cell, CellConfig};
use crate::error::{BenchError, Result, io_err, write_atomic};
use crate::method::Method;
use tag_io::sha256_hex;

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
    /// The machine and toolchain it ran on (absent in summaries written before it was recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub machine: Option<crate::provenance::Machine>,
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
    /// Of the steps on which the guided policy asked the teacher (ξ < β and κ < T_r, eq. 16), the share with
    /// σ²(s) < T_gp: how often the teacher is confident on the states the run visits. `None` for a cell
    /// without a guide, one whose teacher was never asked, and records that predate the count.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub confident_share: Option<f64>,
    /// SHA-256 of `records.csv`.
    pub records_csv_sha256: String,
    /// SHA-256 of `records.jsonl`.
    pub records_jsonl_sha256: String,
}

impl RecordsSummary {
    /// The summary of `records` (the cell's records, in order) and its two records files' bytes.
    pub fn of(cfg: &CellConfig, records: &[EpochRecord], csv: &[u8], jsonl: &[u8]) -> Result<Self> {
        let last = records.last().ok_or_else(|| BenchError::Invalid {
            file: format!(
                "cell {} {} seed {}",
                cfg.algorithm,
                cfg.row_label(),
                cfg.seed
            ),
            message: "the run produced no epoch record".into(),
        })?;
        let steps = records.len() * cfg.train.steps_per_epoch;
        // Σ guided / Σ asked over the epochs that counted the asked steps (a guided step was asked first).
        let (guided_asked, asked) = records
            .iter()
            .filter_map(|r| r.teacher_asked.map(|a| (r, a)))
            .fold((0.0, 0u64), |(g, n), (r, a)| {
                (
                    g + (r.guided_ratio * cfg.train.steps_per_epoch as f64).round(),
                    n + a,
                )
            });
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
                if cfg.method() == Method::TeacherOnly {
                    1.0
                } else {
                    0.0
                }
            } else {
                guided_steps / steps as f64
            },
            confident_share: (asked > 0).then(|| guided_asked / asked as f64),
            records_csv_sha256: sha256_hex(csv),
            records_jsonl_sha256: sha256_hex(jsonl),
        })
    }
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
        || saved.confident_share != derived.confident_share
    {
        what.push("the epochs, env steps, final std, guided ratio or confident share".to_string());
    }
    format!(
        "summary.json and the records disagree on {}",
        what.join(", ")
    )
}

/// Writes each epoch record to the cell's `records.csv` and `records.jsonl` as it comes
/// ([`tag_agents::RecordFiles`]: the one records format), and reports it to `on_epoch`.
pub(crate) struct CellSink<'a> {
    files: RecordFiles,
    /// The first write error; the run continues (its records are lost) and the cell fails at its end.
    pub(crate) error: Option<tag_agents::AgentError>,
    on_epoch: &'a (dyn Fn(&EpochRecord) + Sync),
}

impl<'a> CellSink<'a> {
    /// Fresh records files in `dir`, or, with `resume_from` = the checkpoint resumed, the files there
    /// continued after its epoch ([`RecordFiles::resume`], which checks that they are its records). A `summary.json` left there goes first: it must
    /// not outlive the records it described.
    pub(crate) fn open(
        dir: &Path,
        resume_from: Option<&tag_agents::CheckpointInfo>,
        on_epoch: &'a (dyn Fn(&EpochRecord) + Sync),
    ) -> Result<Self> {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
        let summary = dir.join("summary.json");
        if summary.exists() {
            std::fs::remove_file(&summary).map_err(io_err(&summary))?;
        }
        let files = match resume_from {
            Some(ckpt) => RecordFiles::resume(dir, ckpt),
            None => RecordFiles::create(dir),
        }
        .map_err(|source| BenchError::Agent {
            cell: dir.display().to_string(),
            source,
        })?;
        Ok(Self {
            files,
            error: None,
            on_epoch,
        })
    }
}

impl RecordSink for CellSink<'_> {
    fn record(&mut self, r: &EpochRecord) -> tag_agents::Result<()> {
        if self.error.is_none()
            && let Err(e) = self.files.record(r)
        {
            self.error = Some(e);
        }
        (self.on_epoch)(r);
        Ok(())
    }
}

/// Writes a cell's `summary.json` (atomically: it marks the cell finished).
pub fn write_summary(dir: &Path, summary: &CellSummary) -> Result<()> {
    let text = serde_json::to_string_pretty(summary).map_err(|source| BenchError::Json {
        what: "summary".into(),
        source,
    })?;
    write_atomic(&dir.join("summary.json"), text.as_bytes())
}

/// Reads the epoch records of a cell.
pub fn load_records(out: &Path, id: &str) -> Result<Vec<EpochRecord>> {
    let p = cell_dir(out, id).join("records.jsonl");
    let bytes = std::fs::read(&p).map_err(io_err(&p))?;
    parse_records(&bytes, &p.display().to_string())
}

/// Parses `records.jsonl` bytes, one epoch record per line; `origin` names them in errors.
pub(crate) fn parse_records(bytes: &[u8], origin: &str) -> Result<Vec<EpochRecord>> {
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
