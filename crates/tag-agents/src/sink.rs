//! The records of a run: what one epoch did ([`EpochRecord`]), where records go ([`RecordSink`]), and their
//! files, in one format: a directory holding `records.csv` (one row per epoch, the columns of
//! [`CSV_HEADER`], for spreadsheets and plots) and `records.jsonl` (each [`EpochRecord`] whole, as JSON, with
//! every evaluation return and loss). [`RecordFiles`] writes both, flushed after every record, and continues
//! them after a resume from a checkpoint.

use std::fs;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::checkpoint::CheckpointInfo;
use crate::error::{AgentError, Result};
use serde::{Deserialize, Serialize};

/// What one epoch did.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpochRecord {
    /// 0-based epoch.
    pub epoch: usize,
    /// Env steps taken since the start of the run.
    pub env_steps: usize,
    /// Undelayed returns of the evaluation episodes (deterministic policy, test env).
    pub eval_returns: Vec<f64>,
    /// Their mean: κ(π_θ) for the T_r gate of the next epoch.
    pub eval_mean: f64,
    /// Their population standard deviation.
    pub eval_std: f64,
    /// Undelayed, unshaped returns of the training episodes that ended in this epoch.
    pub train_returns: Vec<f64>,
    /// Share of this epoch's steps whose action came from the teacher (0 without a guide).
    pub guided_ratio: f64,
    /// Under a guide: this epoch's steps on which the teacher was asked for σ²(s) (ξ < β and κ < T_r, eq. 16);
    /// σ²(s) < T_gp held on `guided_ratio × steps` of them. `None` without a guide (and in records written
    /// before it was recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub teacher_asked: Option<u64>,
    /// Mean of each loss over this epoch's updates (empty when none ran).
    pub losses: Vec<(String, f64)>,
    /// Seconds this epoch took (training and evaluation).
    pub wall_time_s: f64,
}

/// Where epoch records go.
pub trait RecordSink {
    /// Takes one record.
    fn record(&mut self, r: &EpochRecord) -> Result<()>;
}

impl RecordSink for Vec<EpochRecord> {
    fn record(&mut self, r: &EpochRecord) -> Result<()> {
        self.push(r.clone());
        Ok(())
    }
}

/// Mean and population standard deviation (0, 0 for an empty slice).
pub fn mean_std(xs: &[f64]) -> (f64, f64) {
    if xs.is_empty() {
        return (0.0, 0.0);
    }
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    let v = xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n;
    (m, v.sqrt())
}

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

    /// Continues the files in `dir` after a resume from the checkpoint `ckpt`: records of epochs ≥
    /// `ckpt.epochs_done` (written after that checkpoint, before the run stopped) are dropped from both, so
    /// that the resumed run's records follow without duplicates.
    ///
    /// The records kept must be the checkpoint's: epochs `0..epochs_done` in order in both files, the last
    /// one at the checkpoint's env steps. Anything else (a file missing or cut short, rows out of order,
    /// records of another run) is an error and nothing is changed, so that a caller can start afresh rather
    /// than resume into a run with a hole in it.
    pub fn resume(dir: impl AsRef<Path>, ckpt: &CheckpointInfo) -> Result<Self> {
        let dir = dir.as_ref();
        let (csv_path, jsonl_path) = (dir.join(RECORDS_CSV), dir.join(RECORDS_JSONL));
        let (csv, jsonl) = Self::kept(dir, ckpt)?;
        for (path, kept) in [(&csv_path, csv), (&jsonl_path, jsonl)] {
            tag_io::write_atomic(path, kept.as_bytes()).map_err(io(path))?;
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

    /// Errors unless the files in `dir` can be resumed from `ckpt` ([`RecordFiles::resume`]'s check, made
    /// without changing anything).
    pub fn check_resume(dir: impl AsRef<Path>, ckpt: &CheckpointInfo) -> Result<()> {
        Self::kept(dir.as_ref(), ckpt).map(|_| ())
    }

    /// The contents of `records.csv` and `records.jsonl` a resume from `ckpt` keeps, after checking them.
    fn kept(dir: &Path, ckpt: &CheckpointInfo) -> Result<(String, String)> {
        let (csv_path, jsonl_path) = (dir.join(RECORDS_CSV), dir.join(RECORDS_JSONL));
        let done = ckpt.epochs_done;
        let mismatch = |path: &Path, what: String| {
            AgentError::Sink(format!(
                "{}: {what}, but the checkpoint was written after {done} epochs at {} env steps; the records \
                 and the checkpoint are not of one run, start the run afresh",
                path.display(),
                ckpt.env_steps
            ))
        };
        // records.csv: the header, then the rows of the epochs kept (epoch, env steps).
        let text = fs::read_to_string(&csv_path).map_err(io(&csv_path))?;
        let mut lines = complete_lines(&text).lines();
        if lines.next() != Some(CSV_HEADER) {
            return Err(AgentError::Sink(format!(
                "{} does not start with the records CSV header; write to a fresh directory",
                csv_path.display()
            )));
        }
        let mut csv = format!("{CSV_HEADER}\n");
        let mut csv_kept = Vec::new();
        for line in lines {
            let mut cols = line.split(',');
            let mut num = || cols.next().and_then(|e| e.parse::<usize>().ok());
            let (Some(epoch), Some(steps)) = (num(), num()) else {
                return Err(AgentError::Sink(format!(
                    "{}: row {line:?} has no epoch number and env steps",
                    csv_path.display()
                )));
            };
            if epoch < done {
                csv.push_str(line);
                csv.push('\n');
                csv_kept.push((epoch, steps, line));
            }
        }
        // records.jsonl: the records of the epochs kept.
        let text = fs::read_to_string(&jsonl_path).map_err(io(&jsonl_path))?;
        let mut jsonl = String::new();
        let mut jsonl_kept = Vec::new();
        let mut records_sha256 = String::new();
        let mut csv_rows = Vec::new();
        for line in complete_lines(&text)
            .lines()
            .filter(|l| !l.trim().is_empty())
        {
            let r: EpochRecord = serde_json::from_str(line).map_err(|e| {
                AgentError::Sink(format!(
                    "{}: a line is not an epoch record ({e}); write to a fresh directory",
                    jsonl_path.display()
                ))
            })?;
            if r.epoch < done {
                jsonl.push_str(line);
                jsonl.push('\n');
                jsonl_kept.push((r.epoch, r.env_steps));
                records_sha256 = chain_records(&records_sha256, line);
                csv_rows.push(Self::csv_row(&r));
            }
        }
        let csv_epochs: Vec<(usize, usize)> = csv_kept.iter().map(|&(e, s, _)| (e, s)).collect();
        for (path, kept) in [(&csv_path, &csv_epochs), (&jsonl_path, &jsonl_kept)] {
            let epochs: Vec<usize> = kept.iter().map(|&(e, _)| e).collect();
            if !epochs.iter().copied().eq(0..done) {
                return Err(mismatch(
                    path,
                    format!(
                        "it holds {} of epochs 0..{done} ({})",
                        epochs.len(),
                        span(&epochs)
                    ),
                ));
            }
            if let Some(&(_, steps)) = kept.last()
                && steps != ckpt.env_steps
            {
                return Err(mismatch(
                    path,
                    format!("its record of epoch {} ends at {steps} env steps", done - 1),
                ));
            }
        }
        // The records' values, not only their epochs: records.jsonl's lines must hash to the digest the checkpoint
        // recorded when it was written (an edited or damaged line would otherwise be resumed into the cell's
        // results), and each records.csv row must be its record's row.
        if records_sha256 != ckpt.records_sha256 {
            return Err(mismatch(
                &jsonl_path,
                format!(
                    "its records of epochs 0..{done} hash to {records_sha256}, not the {} the checkpoint \
                     recorded (a line edited or damaged)",
                    ckpt.records_sha256
                ),
            ));
        }
        let differs = csv_kept
            .iter()
            .zip(&csv_rows)
            .find(|((_, _, row), want)| *row != want.as_str());
        if let Some(((epoch, _, row), want)) = differs {
            return Err(mismatch(
                &csv_path,
                format!(
                    "its row of epoch {epoch} is {row:?}, records.jsonl's record gives {want:?}"
                ),
            ));
        }
        Ok((csv, jsonl))
    }

    /// The directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// One record as a `records.csv` row (without the newline).
    pub fn csv_row(r: &EpochRecord) -> String {
        let (train_mean, _) = mean_std(&r.train_returns);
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

/// One record as a `records.jsonl` line (without the newline): the bytes [`RecordFiles`] writes and
/// [`chain_records`] hashes.
pub(crate) fn jsonl_line(r: &EpochRecord) -> Result<String> {
    serde_json::to_string(r).map_err(|e| AgentError::Sink(format!("an epoch record as JSON: {e}")))
}

/// The records digest after one more `records.jsonl` line: SHA-256 of the digest before it (empty before the
/// first record), the line and its newline. A chain rather than one digest of the whole file, so that the
/// training loop carries it across a resume as a string (the checkpoint's `records_sha256`).
pub(crate) fn chain_records(before: &str, line: &str) -> String {
    let mut bytes = Vec::with_capacity(before.len() + line.len() + 1);
    bytes.extend_from_slice(before.as_bytes());
    bytes.extend_from_slice(line.as_bytes());
    bytes.push(b'\n');
    tag_io::sha256_hex(&bytes)
}

/// The digest a checkpoint written after `records` (epochs `0..records.len()`, in order) records of them
/// ([`CheckpointInfo::records_sha256`]): [`chain_records`] over their `records.jsonl` lines.
pub fn records_sha256(records: &[EpochRecord]) -> Result<String> {
    records.iter().try_fold(String::new(), |before, r| {
        Ok(chain_records(&before, &jsonl_line(r)?))
    })
}

impl RecordSink for RecordFiles {
    fn record(&mut self, r: &EpochRecord) -> Result<()> {
        let p = self.dir.join(RECORDS_CSV);
        writeln!(self.csv, "{}", Self::csv_row(r))
            .and_then(|()| self.csv.flush())
            .map_err(io(&p))?;
        let line = jsonl_line(r)?;
        let p = self.dir.join(RECORDS_JSONL);
        writeln!(self.jsonl, "{line}")
            .and_then(|()| self.jsonl.flush())
            .map_err(io(&p))
    }
}

/// `text` up to its last newline: a line a kill cut mid-write (always the newest record, of an epoch after any
/// checkpoint, since a checkpoint is written after its epoch's record is flushed) is not a record.
fn complete_lines(text: &str) -> &str {
    text.rfind('\n').map_or("", |i| &text[..=i])
}

/// The epochs of a records file, short: `0, 1, 123–249`.
fn span(epochs: &[usize]) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut i = 0;
    while i < epochs.len() {
        let mut j = i;
        while j + 1 < epochs.len() && epochs[j + 1] == epochs[j] + 1 {
            j += 1;
        }
        parts.push(if j > i + 1 {
            format!("{}–{}", epochs[i], epochs[j])
        } else if j == i + 1 {
            format!("{}, {}", epochs[i], epochs[j])
        } else {
            epochs[i].to_string()
        });
        i = j + 1;
    }
    if parts.is_empty() {
        "none".into()
    } else {
        parts.join(", ")
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn span_names_runs_of_epochs() {
        assert_eq!(super::span(&[]), "none");
        assert_eq!(
            super::span(&[0, 1, 123, 124, 125, 249]),
            "0, 1, 123–125, 249"
        );
        assert_eq!(super::span(&[3]), "3");
    }
}
