//! The cluster path of `reproduce-table`: submitting the unfinished cells as a Slurm array, a grid's status, and
//! one array task's cell (`run-cell`).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use super::*;

/// Submits the grid's unfinished cells as one Slurm job array. Returns the lock again when there was nothing to
/// submit and every cell is finished (then the caller renders the tables), `None` otherwise.
pub(super) fn submit(
    a: &Args,
    opts: &ReproduceOptions,
    so: &tag_bench::slurm::SlurmOptions,
    root: &Path,
    lock: ResultsLock,
) -> Result<Option<ResultsLock>> {
    use tag_bench::slurm;
    let slurm = slurm::Slurm::find()?;
    let plan = tag_bench::plan::Plan::load(opts)?;
    let cells = plan.cells();
    let out = opts.out.clone();
    let git_commit = tag_bench::provenance::git_commit(root);
    let mut task_args = vec!["run-cell".to_string()];
    task_args.extend(a.grid.to_args(&out));
    task_args.extend(["--commit".into(), git_commit.clone()]);
    // What a task must see as the submitting command did.
    let env = [
        tag_bench::runner::CHECKPOINT_EVERY_ENV,
        "TAG_ENVS_MUJOCO_ASSETS",
    ]
    .into_iter()
    .filter_map(|k| std::env::var(k).ok().map(|v| (k.to_string(), v)))
    .collect();
    let exe = std::env::current_exe().context("finding this binary")?;
    let req = slurm::SubmitRequest {
        out: &out,
        options: so,
        exe: &exe,
        task_args,
        git_commit: &git_commit,
        command: std::env::args().collect::<Vec<_>>().join(" "),
        env,
    };
    let o = slurm::submit(&req, &cells, &slurm, lock)?;
    match &o.submission {
        Some(s) => {
            println!(
                "submitted {} cell(s) as Slurm job array {} ({} finished earlier, {} running or queued, {} not                  available in this build); scripts and logs in {}",
                s.cells.len(),
                s.job_id.as_deref().unwrap_or("?"),
                o.finished,
                o.in_flight,
                o.unavailable,
                out.join(slurm::SLURM_DIR).join(&s.name).display()
            );
            println!(
                "watch: the same command with --status; when done: the same command again (or with --collect)"
            );
            Ok(None)
        }
        None if o.in_flight > 0 => {
            println!(
                "nothing to submit: {} cell(s) finished, {} running or queued (--status lists them)",
                o.finished, o.in_flight
            );
            Ok(None)
        }
        None => {
            println!(
                "every cell is finished ({} not available in this build): rendering the tables",
                o.unavailable
            );
            Ok(Some(ResultsLock::acquire(&out)?))
        }
    }
}

/// `--status`: where each cell of the grid stands.
pub(super) fn status(a: &Args, root: &Path) -> Result<()> {
    use tag_bench::slurm::{self, CellState};
    let opts = a.grid.options(root, 1, false)?;
    let cells = tag_bench::plan::Plan::load(&opts)?.cells();
    // Without Slurm here (or with its controller down) the status is the results directory's alone.
    let (queue, no_queue) = match slurm::Slurm::find() {
        Ok(s) => match s.queue() {
            Ok(q) => (Some(q), ""),
            Err(e) => {
                eprintln!("no queue: {e}");
                (
                    None,
                    " (squeue failed, as said above: the queue is not shown)",
                )
            }
        },
        Err(_) => (None, " (no squeue on the PATH: the queue is not shown)"),
    };
    let states = slurm::status(&opts.out, &cells, queue.as_deref())?;
    let mut counts: std::collections::BTreeMap<&str, usize> = Default::default();
    for s in &states {
        *counts.entry(s.word()).or_default() += 1;
    }
    let summary: Vec<String> = counts.iter().map(|(w, n)| format!("{n} {w}")).collect();
    println!(
        "{} cells in {}: {}{}",
        cells.len(),
        opts.out.display(),
        summary.join(", "),
        no_queue
    );
    for (c, s) in cells.iter().zip(&states) {
        let detail = match s {
            CellState::Finished | CellState::NotStarted => continue,
            CellState::Running {
                job,
                host,
                progress,
            } => {
                let at = progress.as_ref().map_or(String::from(", before its first epoch"), |p| {
                    format!(", epoch {} of {}, ETA {:.0} s", p.epochs, p.of, p.eta_s)
                });
                format!(
                    "on {host}{}{at}",
                    job.as_ref()
                        .map_or(String::from(" (local run)"), |j| format!(" ({j})"))
                )
            }
            CellState::Checkpointed {
                epochs_done,
                epochs,
            } => format!("checkpoint after epoch {epochs_done} of {epochs}; the next run resumes it there"),
            CellState::Restarts { why } => format!("will restart: {why}"),
            CellState::Queued { job, state } => format!("{job} {state}"),
            CellState::Stopped { message } => message.clone(),
            CellState::Failed { message, .. } => message.clone(),
            CellState::Lost { log_tail } if log_tail.is_empty() => {
                "killed, or failed before it could say why (it left no log); a resubmission reruns it".into()
            }
            CellState::Lost { .. } => {
                "killed, or failed before it could say why (its log below); a resubmission reruns it".into()
            }
            CellState::Unavailable(r) => r.clone(),
        };
        println!("{:<13} {} ({}): {detail}", s.word(), c.label(), c.id);
        if let CellState::Failed { log_tail, .. } | CellState::Lost { log_tail } = s {
            for l in log_tail {
                println!("    | {l}");
            }
        }
    }
    Ok(())
}

/// The exit status of a task stopped on SIGTERM after checkpointing (BSD's `EX_TEMPFAIL`: try again).
pub const STOPPED_EXIT: i32 = 75;

/// `run-cell`: one cell of the grid by id, as an array task runs it.
pub fn run_cell(
    grid: &GridArgs,
    cell: Option<String>,
    cells_file: Option<PathBuf>,
    index: Option<usize>,
    commit: Option<String>,
) -> Result<()> {
    let root = crate::workspace_root();
    let id = match (cell, cells_file, index) {
        (Some(id), None, None) => id,
        (None, Some(f), Some(i)) => tag_bench::slurm::cell_of_index(&f, i)?,
        _ => bail!("give --cell ID, or --cells-file FILE with --index N"),
    };
    let _ = tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(false)
        .try_init();
    let stop = tag_agents::StopFlag::default();
    signal_hook::flag::register(signal_hook::consts::SIGTERM, stop.shared())
        .context("installing the SIGTERM handler")?;
    let job = match (
        std::env::var("SLURM_ARRAY_JOB_ID"),
        std::env::var("SLURM_ARRAY_TASK_ID"),
    ) {
        (Ok(j), Ok(t)) => Some(format!("{j}_{t}")),
        _ => std::env::var("SLURM_JOB_ID").ok(),
    };
    let opts = tag_bench::task::TaskOptions {
        reproduce: grid.options(&root, 1, false)?,
        git_commit: commit.unwrap_or_else(|| tag_bench::provenance::git_commit(&root)),
        stop,
        job,
        log: None,
        lock_wait: tag_bench::task::SHARED_LOCK_WAIT,
    };
    use tag_bench::task::TaskOutcome;
    match tag_bench::task::run_task(&opts, &id)? {
        TaskOutcome::Ran(s) => println!(
            "{} ({id}): final return {:.2} in {:.1} s",
            s.label, s.outcome.final_return, s.wall_time_s
        ),
        TaskOutcome::AlreadyFinished(s) => {
            println!("{} ({id}): finished earlier, nothing ran", s.label)
        }
        TaskOutcome::Stopped { epochs_done } => {
            println!(
                "{id}: stopped on SIGTERM after {epochs_done} epochs, checkpointed; a resubmission resumes it"
            );
            std::process::exit(STOPPED_EXIT);
        }
    }
    Ok(())
}
