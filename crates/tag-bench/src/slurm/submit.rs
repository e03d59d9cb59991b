//! A submission: the unfinished cells as one `sbatch` job array, with its script, cell list and provenance.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::cell_config::Cell;
use crate::error::{BenchError, Result, io_err, write_atomic};
use crate::lock::{ResultsLock, unix_now};

use super::{CellState, SLURM_DIR, Slurm, SlurmOptions, Submission, status, submissions};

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
pub(super) fn job_script(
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
