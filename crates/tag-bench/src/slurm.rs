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
use std::path::{Path, PathBuf};
use std::process::Command;

use serde::{Deserialize, Serialize};

use crate::error::{BenchError, Result, io_err};

mod status;
mod submit;

pub use status::{CellState, LOG_TAIL_LINES, Progress, status};
pub use submit::{SubmitOutcome, SubmitRequest, cell_of_index, submit};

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

#[cfg(test)]
mod tests {
    use super::submit::job_script;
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
