//! A CSV [`RecordSink`]: one row per epoch, flushed as it is written, resumable after a checkpoint.

use std::fs;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::error::{AgentError, Result};
use crate::train::{EpochRecord, RecordSink};

/// The CSV header. `eval_returns` holds the evaluation returns joined by `;`, `losses` holds `name=value`
/// pairs joined by `;`.
pub const CSV_HEADER: &str = "epoch,env_steps,eval_mean,eval_std,eval_returns,train_episodes,\
train_return_mean,guided_ratio,wall_time_s,losses";

/// Writes [`EpochRecord`]s as CSV rows to a file.
#[derive(Debug)]
pub struct CsvSink {
    path: PathBuf,
    out: BufWriter<fs::File>,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> AgentError + '_ {
    move |source| AgentError::Io {
        path: path.to_path_buf(),
        source,
    }
}

impl CsvSink {
    /// A new file at `path` (replaced when it exists) holding the header.
    pub fn create(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            fs::create_dir_all(dir).map_err(io(dir))?;
        }
        let f = fs::File::create(&path).map_err(io(&path))?;
        let mut s = Self {
            out: BufWriter::new(f),
            path,
        };
        writeln!(s.out, "{CSV_HEADER}").map_err(io(&s.path))?;
        s.out.flush().map_err(io(&s.path))?;
        Ok(s)
    }

    /// Continues the file at `path` after a resume from a checkpoint with `epochs_done` epochs: rows of
    /// epochs ≥ `epochs_done` (written after that checkpoint, before the run stopped) are dropped, so that
    /// the resumed run's rows follow without duplicates. A missing file is created.
    pub fn resume(path: impl AsRef<Path>, epochs_done: usize) -> Result<Self> {
        let path = path.as_ref();
        if !path.exists() {
            return Self::create(path);
        }
        let text = fs::read_to_string(path).map_err(io(path))?;
        let mut lines = text.lines();
        if lines.next() != Some(CSV_HEADER) {
            return Err(AgentError::Sink(format!(
                "{} does not start with the tag-agents CSV header; write to a fresh file",
                path.display()
            )));
        }
        let mut kept = String::from(CSV_HEADER);
        kept.push('\n');
        for line in lines {
            let epoch: usize = line
                .split(',')
                .next()
                .and_then(|e| e.parse().ok())
                .ok_or_else(|| {
                    AgentError::Sink(format!(
                        "{}: row {line:?} has no epoch number",
                        path.display()
                    ))
                })?;
            if epoch < epochs_done {
                kept.push_str(line);
                kept.push('\n');
            }
        }
        let tmp = path.with_extension("csv.tmp");
        fs::write(&tmp, kept).map_err(io(&tmp))?;
        fs::rename(&tmp, path).map_err(io(path))?;
        let f = fs::OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(io(path))?;
        Ok(Self {
            out: BufWriter::new(f),
            path: path.to_path_buf(),
        })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// One record as a CSV row (without the newline).
    pub fn row(r: &EpochRecord) -> String {
        let join = |xs: &[f64]| {
            xs.iter()
                .map(|x| x.to_string())
                .collect::<Vec<_>>()
                .join(";")
        };
        let train_mean = crate::train::mean_std(&r.train_returns).0;
        let losses = r
            .losses
            .iter()
            .map(|(n, v)| format!("{n}={v}"))
            .collect::<Vec<_>>()
            .join(";");
        format!(
            "{},{},{},{},{},{},{},{},{},{}",
            r.epoch,
            r.env_steps,
            r.eval_mean,
            r.eval_std,
            join(&r.eval_returns),
            r.train_returns.len(),
            train_mean,
            r.guided_ratio,
            r.wall_time_s,
            losses
        )
    }
}

impl RecordSink for CsvSink {
    fn record(&mut self, r: &EpochRecord) -> Result<()> {
        writeln!(self.out, "{}", Self::row(r))
            .and_then(|()| self.out.flush())
            .map_err(io(&self.path))
    }
}
