//! The local worker pool: runs a grid's cells in parallel, one thread each in its own one-thread rayon pool,
//! reusing finished cells, with progress bars.

use std::collections::HashSet;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use tag_agents::EpochRecord;

use crate::cell::CellSummary;
use crate::cell_config::Cell;
use crate::error::{BenchError, Result};
use crate::runner::RunOptions;
use crate::runner::{Prepared, prepare, run_cell};

/// How a cell of a run ended.
#[derive(Clone, Debug, PartialEq)]
pub enum CellStatus {
    /// Run now.
    Ran(CellSummary),
    /// Found finished on disk (same id), not run again.
    Cached(CellSummary),
    /// This build cannot run it.
    Unavailable(String),
    /// It failed; the message says why.
    Failed(String),
    /// Not finished on disk when the results were collected without running ([`crate::reproduce::collect_locked`]):
    /// queued, running or stopped on a cluster, or never run. Why.
    Unfinished(String),
}

impl CellStatus {
    /// The summary, when the cell has one.
    pub fn summary(&self) -> Option<&CellSummary> {
        match self {
            CellStatus::Ran(s) | CellStatus::Cached(s) => Some(s),
            _ => None,
        }
    }
}

/// A cell and how it ended.
#[derive(Clone, Debug, PartialEq)]
pub struct CellOutcome {
    /// The cell.
    pub cell: Cell,
    /// How it ended.
    pub status: CellStatus,
    /// Why files found on disk for it were not reused ([`Cached::Stale`]), when they were not.
    pub rerun_because: Option<String>,
}

/// The error of a cell whose run panicked, with the panic's message.
pub(crate) fn panicked(payload: &(dyn std::any::Any + Send)) -> BenchError {
    let what = payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "no message".into());
    BenchError::Runner(format!(
        "the cell panicked ({what}): a bug in tag-rs, not in the input; please report it with the command \
         that ran it and this cell's id"
    ))
}

/// Runs one cell by `run` under its lock, with a task record of who runs it: what `--status` reads, for a local
/// run as for a cluster task. No one else holds the cell's lock (this run holds the directory alone; a `--status`
/// probe holds it for moments, which `acquire` waits out); a record that cannot be written costs the status
/// display only. A panic (a bug: bad input is an error before work starts) fails this cell by name, its task
/// record says so, and the other cells go on.
fn run_recorded(
    out: &std::path::Path,
    cell: &Cell,
    run: impl FnOnce() -> Result<CellSummary>,
) -> Result<CellSummary> {
    let held = crate::lock::CellLock::acquire(out, &cell.id);
    let mut record = crate::task_record::TaskRecord::local(&cell.id, &cell.label());
    let save = |r: &crate::task_record::TaskRecord| {
        if let Err(e) = r.save(out) {
            tracing::warn!(cell = %cell.id, "its task record could not be written: {e}");
        }
    };
    save(&record);
    let res = match held {
        Ok(_held) => std::panic::catch_unwind(std::panic::AssertUnwindSafe(run))
            .unwrap_or_else(|p| Err(panicked(&*p))),
        Err(e) => Err(e),
    };
    record.ended_unix_s = Some(crate::lock::unix_now());
    match &res {
        Ok(_) => record.state = crate::task_record::TaskState::Finished,
        Err(e) => {
            record.state = crate::task_record::TaskState::Failed;
            record.message = e.to_string();
        }
    }
    save(&record);
    res
}

/// Runs `cells` (duplicates by id once) on `opts.jobs` worker threads, reusing finished ones ([`crate::cell::cached`]).
/// `lock` must be the lock of `opts.out`: one writer per results directory. Returns one outcome per distinct
/// cell, in the order given. Cells that fail or are unavailable do not stop the others.
pub fn run_grid(
    cells: &[Cell],
    opts: &RunOptions,
    lock: &crate::lock::ResultsLock,
) -> Result<Vec<CellOutcome>> {
    lock.guards(&opts.out)?;
    let mut seen = HashSet::new();
    let cells: Vec<&Cell> = cells.iter().filter(|c| seen.insert(c.id.clone())).collect();
    let mut outcomes: Vec<Option<CellStatus>> = vec![None; cells.len()];
    let mut rerun_because: Vec<Option<String>> = vec![None; cells.len()];
    let mut pending = Vec::new();
    for (i, c) in cells.iter().enumerate() {
        match prepare(&opts.out, c)? {
            Prepared::Finished(s) => outcomes[i] = Some(CellStatus::Cached(*s)),
            Prepared::ToRun { rerun_because: why } => {
                rerun_because[i] = why;
                pending.push(i);
            }
        }
    }
    // Longest first: better packing of the pool. A sparse-reach step costs more the larger L (longer epochs of
    // the same nets); a named env's (MuJoCo, with the 256-256 nets of its table) more than any of them.
    let cost = |i: &usize| {
        let c = &cells[*i].config;
        let per_step = if c.size == 0 { 10_000 } else { c.size as usize };
        c.total_steps() * per_step
    };
    pending.sort_by_key(|i| std::cmp::Reverse(cost(i)));

    let mp = MultiProgress::with_draw_target(if opts.progress {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    });
    let total_steps: u64 = pending
        .iter()
        .map(|i| cells[*i].config.total_steps().max(1) as u64)
        .sum();
    let overall = mp.add(ProgressBar::new(total_steps.max(1)));
    overall.set_style(
        ProgressStyle::with_template(
            "all    [{elapsed_precise}] {wide_bar} {percent:>3}% env steps, ETA {eta_precise} {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    overall.set_message(format!("0/{} cells", pending.len()));
    overall.enable_steady_tick(Duration::from_millis(500));
    let cell_style = ProgressStyle::with_template(
        "{prefix:<28} [{elapsed_precise}] {bar:30} {pos}/{len} epochs, ETA {eta_precise} {msg}",
    )
    .unwrap_or_else(|_| ProgressStyle::default_bar());

    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let results: Mutex<Vec<(usize, CellStatus)>> = Mutex::new(Vec::new());
    let jobs = opts.jobs.max(1).min(pending.len().max(1));
    tracing::info!(
        "running {} cells on {jobs} workers ({} skipped or unavailable)",
        pending.len(),
        cells.len() - pending.len()
    );
    std::thread::scope(|scope| -> Result<()> {
        let mut handles = Vec::new();
        for w in 0..jobs {
            let (next, done, results, pending, cells, mp, overall, cell_style) = (
                &next,
                &done,
                &results,
                &pending,
                &cells,
                &mp,
                &overall,
                &cell_style,
            );
            let h = std::thread::Builder::new()
                .name(format!("tag-bench-worker-{w}"))
                .spawn_scoped(scope, move || -> Result<()> {
                    let pool = rayon::ThreadPoolBuilder::new()
                        .num_threads(1)
                        .build()
                        .map_err(|e| BenchError::Runner(e.to_string()))?;
                    loop {
                        let k = next.fetch_add(1, Ordering::SeqCst);
                        let Some(&i) = pending.get(k) else {
                            return Ok(());
                        };
                        let cell = cells[i];
                        let bar = mp.add(ProgressBar::new(cell.config.expected_records() as u64));
                        bar.set_style(cell_style.clone());
                        bar.set_prefix(cell.label());
                        let steps = cell.config.train.steps_per_epoch as u64;
                        let on_epoch = |r: &EpochRecord| {
                            bar.inc(1);
                            bar.set_message(format!("last eval {:.1}", r.eval_mean));
                            overall.inc(steps.max(1));
                        };
                        tracing::info!(cell = %cell.id, "{}: started", cell.label());
                        let t0 = Instant::now();
                        let res = run_recorded(&opts.out, cell, || {
                            pool.install(|| run_cell(cell, opts, &on_epoch))
                        });
                        let status = match res {
                            Ok(s) => {
                                tracing::info!(
                                    cell = %cell.id,
                                    "{}: final return {:.2} in {:.1} s",
                                    cell.label(),
                                    s.outcome.final_return,
                                    s.wall_time_s
                                );
                                CellStatus::Ran(s)
                            }
                            Err(BenchError::NotAvailable { reason, .. }) => {
                                CellStatus::Unavailable(reason)
                            }
                            Err(e) => {
                                tracing::error!(cell = %cell.id, "{}: failed after {:.1} s: {e}", cell.label(), t0.elapsed().as_secs_f64());
                                CellStatus::Failed(e.to_string())
                            }
                        };
                        bar.finish_and_clear();
                        mp.remove(&bar);
                        let n = done.fetch_add(1, Ordering::SeqCst) + 1;
                        overall.set_message(format!("{n}/{} cells", pending.len()));
                        results
                            .lock()
                            .map_err(|_| BenchError::Runner("results lock poisoned".into()))?
                            .push((i, status));
                    }
                })
                .map_err(|e| BenchError::Runner(format!("could not start a worker: {e}")))?;
            handles.push(h);
        }
        for h in handles {
            h.join()
                .map_err(|_| BenchError::Runner("a worker panicked".into()))??;
        }
        Ok(())
    })?;
    overall.finish_and_clear();
    for (i, s) in results
        .into_inner()
        .map_err(|_| BenchError::Runner("results lock poisoned".into()))?
    {
        outcomes[i] = Some(s);
    }
    Ok(cells
        .iter()
        .zip(outcomes)
        .zip(rerun_because)
        .map(|((c, s), rerun_because)| CellOutcome {
            cell: (*c).clone(),
            status: s.unwrap_or_else(|| CellStatus::Failed("not run".into())),
            rerun_because,
        })
        .collect())
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_panicking_cell_fails_by_name_and_its_task_record_says_so() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let out = std::env::temp_dir().join(format!("tag-pool-panic-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        std::fs::create_dir_all(&out).unwrap();
        let opts = crate::plan::ReproduceOptions::new(root, &out, &[1], "smoke");
        let cell = crate::plan::Plan::load(&opts).unwrap().cells()[0].clone();
        let e = super::run_recorded(&out, &cell, || panic!("cannot sample empty range"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("cannot sample empty range") && e.contains("a bug in tag-rs"),
            "{e}"
        );
        let record = crate::task_record::TaskRecord::load(&out, &cell.id)
            .unwrap()
            .unwrap();
        assert_eq!(record.state, crate::task_record::TaskState::Failed);
        assert!(record.message.contains("panicked"), "{}", record.message);
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn a_panic_becomes_the_cells_error_with_its_message() {
        for payload in [
            std::panic::catch_unwind(|| panic!("cannot sample empty range")).unwrap_err(),
            std::panic::catch_unwind(|| panic!("{} pairs", 3)).unwrap_err(),
        ] {
            let e = super::panicked(&*payload).to_string();
            assert!(
                (e.contains("cannot sample empty range") || e.contains("3 pairs"))
                    && e.contains("a bug in tag-rs"),
                "{e}"
            );
        }
    }
}
