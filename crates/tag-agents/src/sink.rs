//! The records of a run, in one format: a directory holding `records.csv` (one row per epoch, the columns of
//! [`CSV_HEADER`], for spreadsheets and plots) and `records.jsonl` (each [`EpochRecord`] whole, as JSON, with
//! every evaluation return and loss). [`RecordFiles`] writes both, flushed after every record, and continues
//! them after a resume from a checkpoint.

use std::fs;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::error::{AgentError, Result};
use crate::train::{EpochRecord, RecordSink};

/// The header of `records.csv`. `train_episodes` counts the training episodes that ended in the epoch,
/// `train_return_mean` is their mean return.
pub const CSV_HEADER: &str =
    "epoch,env_steps,eval_mean,eval_std,train_episodes,train_return_mean,guided_ratio,wall_time_s";

/// The CSV file of a records directory.
pub const RECORDS_CSV: &str = "records.csv";
/// The JSON-lines file of a records directory.
pub const RECORDS_JSONL: &str = "records.jsonl";

/// Writes [`EpochRecord`]s to `records.csv` and `records.jsonl` in one directory.
#[derive(Debug)]
pub struct RecordFiles {
    dir: PathBuf,
    csv: BufWriter<fs::File>,
    jsonl: BufWriter<fs::File>,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> AgentError + '_ {
    move |source| AgentError::Io {
        path: path.to_path_buf(),
        source,
    }
}

impl RecordFiles {
    /// Fresh files in `dir` (created when missing; files there are replaced); the CSV holds its header.
    pub fn create(dir: impl AsRef<Path>) -> Result<Self> {
        let dir = dir.as_ref();
        fs::create_dir_all(dir).map_err(io(dir))?;
        let open = |name: &str| {
            let p = dir.join(name);
            fs::File::create(&p).map(BufWriter::new).map_err(io(&p))
        };
        let mut s = Self {
            csv: open(RECORDS_CSV)?,
            jsonl: open(RECORDS_JSONL)?,
            dir: dir.to_path_buf(),
        };
        let p = s.dir.join(RECORDS_CSV);
        writeln!(s.csv, "{CSV_HEADER}")
            .and_then(|()| s.csv.flush())
            .map_err(io(&p))?;
        Ok(s)
    }

    /// Continues the files in `dir` after a resume from a checkpoint with `epochs_done` epochs: records of
    /// epochs ≥ `epochs_done` (written after that checkpoint, before the run stopped) are dropped from both,
    /// so that the resumed run's records follow without duplicates. Missing files start afresh.
    pub fn resume(dir: impl AsRef<Path>, epochs_done: usize) -> Result<Self> {
        let dir = dir.as_ref();
        let (csv_path, jsonl_path) = (dir.join(RECORDS_CSV), dir.join(RECORDS_JSONL));
        if !csv_path.exists() || !jsonl_path.exists() {
            return Self::create(dir);
        }
        // records.csv: the header, then the rows of the epochs kept.
        let text = fs::read_to_string(&csv_path).map_err(io(&csv_path))?;
        let mut lines = text.lines();
        if lines.next() != Some(CSV_HEADER) {
            return Err(AgentError::Sink(format!(
                "{} does not start with the records CSV header; write to a fresh directory",
                csv_path.display()
            )));
        }
        let mut csv = format!("{CSV_HEADER}\n");
        for line in lines {
            let epoch: usize = line
                .split(',')
                .next()
                .and_then(|e| e.parse().ok())
                .ok_or_else(|| {
                    AgentError::Sink(format!(
                        "{}: row {line:?} has no epoch number",
                        csv_path.display()
                    ))
                })?;
            if epoch < epochs_done {
                csv.push_str(line);
                csv.push('\n');
            }
        }
        // records.jsonl: the records of the epochs kept.
        let text = fs::read_to_string(&jsonl_path).map_err(io(&jsonl_path))?;
        let mut jsonl = String::new();
        for line in text.lines().filter(|l| !l.trim().is_empty()) {
            let r: EpochRecord = serde_json::from_str(line).map_err(|e| {
                AgentError::Sink(format!(
                    "{}: a line is not an epoch record ({e}); write to a fresh directory",
                    jsonl_path.display()
                ))
            })?;
            if r.epoch < epochs_done {
                jsonl.push_str(line);
                jsonl.push('\n');
            }
        }
        for (path, kept) in [(&csv_path, csv), (&jsonl_path, jsonl)] {
            let tmp = path.with_extension("tmp");
            fs::write(&tmp, kept).map_err(io(&tmp))?;
            fs::rename(&tmp, path).map_err(io(path))?;
        }
        let append = |p: &Path| {
            fs::OpenOptions::new()
                .append(true)
                .open(p)
                .map(BufWriter::new)
                .map_err(io(p))
        };
        Ok(Self {
            csv: append(&csv_path)?,
            jsonl: append(&jsonl_path)?,
            dir: dir.to_path_buf(),
        })
    }

    /// The directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// One record as a `records.csv` row (without the newline).
    pub fn csv_row(r: &EpochRecord) -> String {
        let (train_mean, _) = crate::train::mean_std(&r.train_returns);
        format!(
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
    }
}

impl RecordSink for RecordFiles {
    fn record(&mut self, r: &EpochRecord) -> Result<()> {
        let p = self.dir.join(RECORDS_CSV);
        writeln!(self.csv, "{}", Self::csv_row(r))
            .and_then(|()| self.csv.flush())
            .map_err(io(&p))?;
        let line = serde_json::to_string(r)
            .map_err(|e| AgentError::Sink(format!("an epoch record as JSON: {e}")))?;
        let p = self.dir.join(RECORDS_JSONL);
        writeln!(self.jsonl, "{line}")
            .and_then(|()| self.jsonl.flush())
            .map_err(io(&p))
    }
}
