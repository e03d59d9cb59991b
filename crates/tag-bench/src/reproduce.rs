//! [`reproduce`]: plan (`crate::plan`) → runner → what `crate::render` writes (tables, figures, `results.json`
//! and the combined README), under one lock of the results directory; [`collect_locked`] renders the same
//! from the cells on disk without running any.

use crate::error::{BenchError, Result};
use crate::lock::ResultsLock;
use crate::plan::{Plan, ReproduceOptions};
use crate::pool::{CellOutcome, CellStatus, run_grid};
use crate::render::{ReproduceReport, render};
use crate::runner::RunOptions;

/// Runs the tables' grids at a preset and writes tables, figures, `results.json` and `README.md` under
/// `opts.out`, holding the results directory's lock for the whole run ([`reproduce_locked`]).
pub fn reproduce(opts: &ReproduceOptions) -> Result<ReproduceReport> {
    let lock = ResultsLock::acquire(&opts.out)?;
    reproduce_locked(opts, &lock)
}

/// [`reproduce`] under a lock the caller already holds on `opts.out`.
pub fn reproduce_locked(opts: &ReproduceOptions, lock: &ResultsLock) -> Result<ReproduceReport> {
    let git_commit = crate::provenance::git_commit(&opts.root);
    let checkpoint_every_s = crate::runner::checkpoint_every_s()?;
    let plan = Plan::load(opts)?;
    std::fs::create_dir_all(&opts.out).map_err(crate::error::io_err(&opts.out))?;
    let outcomes = run_grid(
        &plan.cells(),
        &RunOptions {
            root: opts.root.clone(),
            out: opts.out.clone(),
            jobs: opts.jobs,
            progress: opts.progress,
            git_commit: git_commit.clone(),
            checkpoint_every_s,
            stop: Default::default(),
        },
        lock,
    )?;
    // When the tables cannot be written (a full disk), the error still names every cell that failed: their
    // records did not land either, and the next run reruns them.
    let failed: Vec<String> = outcomes
        .iter()
        .filter_map(|o| match &o.status {
            CellStatus::Failed(e) => Some(format!("{} ({}): {e}", o.cell.label(), o.cell.id)),
            _ => None,
        })
        .collect();
    render(opts, &plan, outcomes, &git_commit).map_err(|e| {
        if failed.is_empty() {
            e
        } else {
            BenchError::Runner(format!(
                "{e}; before it, {} cell(s) failed: {}",
                failed.len(),
                failed.join("; ")
            ))
        }
    })
}

/// The tables, figures, `results.json` and README of the cells on disk, running none: what a cluster run's
/// array tasks wrote, once they are done. A cell not finished there is [`CellStatus::Unfinished`] (or
/// [`CellStatus::Unavailable`] when this build could not run it either), and its table entries say so.
pub fn collect_locked(opts: &ReproduceOptions, lock: &ResultsLock) -> Result<ReproduceReport> {
    lock.guards(&opts.out)?;
    let git_commit = crate::provenance::git_commit(&opts.root);
    let plan = Plan::load(opts)?;
    let outcomes = plan
        .cells()
        .into_iter()
        .map(|cell| {
            let status = match (
                crate::cell::cached(&opts.out, &cell),
                crate::cell_env::runnable(&cell.config),
            ) {
                (crate::cell::Cached::Finished(s), _) => CellStatus::Cached(*s),
                (_, Err(BenchError::NotAvailable { reason, .. })) => {
                    CellStatus::Unavailable(reason)
                }
                (_, Err(e)) => CellStatus::Failed(e.to_string()),
                (crate::cell::Cached::Absent, Ok(())) => CellStatus::Unfinished(
                    "no finished run on disk (`reproduce-table --status` says where it stands)"
                        .into(),
                ),
                (crate::cell::Cached::Stale(why), Ok(())) => {
                    CellStatus::Unfinished(format!("its files on disk do not check out: {why}"))
                }
            };
            CellOutcome {
                cell,
                status,
                rerun_because: None,
            }
        })
        .collect();
    render(opts, &plan, outcomes, &git_commit)
}
