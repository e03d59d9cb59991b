//! `cargo xtask reproduce-table`: the paper's tables and figures, ours beside the paper's (tag-bench).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use tag_bench::ResultsLock;
use tag_bench::check::{Expected, check};
use tag_bench::plan::ReproduceOptions;
use tag_bench::render::{ReproduceReport, unavailable_summary};
use tag_bench::report::load_results;
use tag_bench::reproduce::{collect_locked, reproduce_locked};

mod args;
mod cluster;

use args::overrides;
pub use args::{Args, GridArgs, Launcher};
pub use cluster::run_cell;
use cluster::{status, submit};

/// The expected file of `--check` / `--write-expected`, after refusing the combinations that would compare a
/// run with bands of another grid, or overwrite committed bands with them. Checked before any cell runs.
fn expected_file(a: &Args, root: &std::path::Path, out: &Path) -> Result<Option<PathBuf>> {
    if !a.check && !a.write_expected && a.expected.is_none() {
        return Ok(None);
    }
    if a.check && a.write_expected {
        bail!(
            "--check and --write-expected together: a run checked against bands written from itself always \
             passes; write the bands in one run, check later runs against them"
        );
    }
    if !a.check && !a.write_expected {
        bail!("--expected FILE is the file of --check or --write-expected; give one of them");
    }
    let over = overrides(a)?;
    let path = match &a.expected {
        Some(p) => p.clone(),
        None if over.is_empty() => tag_bench::check::default_expected(root, &a.grid.preset),
        None => {
            let what = if a.check {
                "--check"
            } else {
                "--write-expected"
            };
            bail!(
                "{what} with {}: the bands of data/expected/{}.toml are those of the preset as committed \
                 (every table, its seeds, epochs and env); {} Drop the overrides, or name another file with \
                 --expected FILE",
                over.join(" "),
                a.grid.preset,
                if a.check {
                    "this run's grid is another one, so every cell would be compared with the wrong band."
                } else {
                    "this run's bands would replace them."
                }
            )
        }
    };
    // Resolved, so that no spelling of a committed bands file (`..`, a link) slips past the rule below.
    let path = if a.write_expected {
        tag_bench::check::writable_expected(root, &a.grid.preset, &path, &over, out)?
    } else {
        tag_bench::check::resolve_path(&path)
    };
    if a.check {
        let e = Expected::load(&path).with_context(|| {
            format!(
                "--check needs the expected file {} (write it with --write-expected)",
                path.display()
            )
        })?;
        if e.preset != a.grid.preset {
            bail!(
                "{} holds the bands of preset `{}`, this run is preset `{}`",
                path.display(),
                e.preset,
                a.grid.preset
            );
        }
    }
    Ok(Some(path))
}

pub fn run(a: Args) -> Result<()> {
    let root = crate::workspace_root();
    if a.status {
        return status(&a, &root);
    }
    let jobs = a.jobs.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    if jobs == 0 {
        bail!("--jobs 0: give at least 1");
    }
    if a.launcher == Launcher::Slurm && a.jobs.is_some() {
        bail!(
            "--jobs is the local launcher's; with --launcher slurm, --max-parallel throttles the array"
        );
    }
    let progress = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let mut opts = a.grid.options(&root, jobs, progress)?;
    let expected_path = expected_file(&a, &root, &opts.out)?;
    if a.dry_run {
        return dry_run(&opts);
    }
    let commit = tag_bench::provenance::git_commit(&root);
    if tag_bench::provenance::is_dirty(&commit) && !a.status {
        eprintln!(
            "warning: the working tree has uncommitted changes; the cells record commit {commit} (the digest \
             names the diff). Commit first for a run others can reproduce."
        );
    }
    // The grid expanded once before anything is created: a preset, reading, env or count that does not exist
    // is an error here, not after a results directory, its lock and its log were made (`--preset ../x` would
    // make them outside results/).
    let plan = tag_bench::plan::Plan::load(&opts)?;
    // Bands written without the cells this build cannot run would drop them from every later check.
    if a.write_expected
        && let Some((cell, why)) = plan.unavailable().into_iter().next()
    {
        bail!(
            "--write-expected: this build cannot run {} ({}), so the bands would leave it out: {why}",
            cell.label(),
            cell.id
        );
    }
    // What running would cost, before anything is created: a cell beyond this machine's memory (a local run's
    // only: a cluster's nodes are not this machine), or more core-hours than a run should take unasked.
    if !a.collect && !a.status {
        let d = tag_bench::estimate::dry_run(&opts)?;
        let machine = match a.launcher {
            Launcher::Local => tag_bench::estimate::machine_memory_bytes(),
            Launcher::Slurm => None,
        };
        tag_bench::estimate::check_affordable(&d, machine, a.yes)?;
    }
    // Absolute from here on: a cluster task's script names the directory, whatever the submitter's cwd.
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("creating {}", opts.out.display()))?;
    opts.out = std::fs::canonicalize(&opts.out)
        .with_context(|| format!("resolving {}", opts.out.display()))?;
    let slurm_opts = match a.launcher {
        Launcher::Slurm => Some(tag_bench::slurm::SlurmOptions::new(
            a.slurm.partition.clone(),
            a.slurm.time.clone(),
            a.slurm.cpus_per_task,
            a.slurm.max_parallel,
            a.slurm.signal_margin,
        )?),
        Launcher::Local => None,
    };
    let out = opts.out.clone();
    // One writer per results directory: taken before anything is written there, the log included.
    let lock = ResultsLock::acquire(&out)?;
    let log_path = out.join("run.log");
    crate::log_to(&log_path)?;
    let t0 = std::time::Instant::now();
    let rep = if a.collect {
        eprintln!(
            "reproduce-table --collect: tables {:?}, preset {}, from {}",
            opts.tables,
            opts.preset,
            out.display()
        );
        collect_locked(&opts, &lock)?
    } else if let Some(so) = &slurm_opts {
        match submit(&a, &opts, so, &root, lock)? {
            Some(lock) => collect_locked(&opts, &lock)?,
            None => {
                if a.check || a.write_expected {
                    bail!(
                        "--check and --write-expected need every cell finished: run this command again (or                          with --collect) once the array is done"
                    );
                }
                return Ok(());
            }
        }
    } else {
        eprintln!(
            "reproduce-table: tables {:?}, preset {}, {jobs} jobs, out {} (log: {})",
            opts.tables,
            opts.preset,
            out.display(),
            log_path.display()
        );
        reproduce_locked(&opts, &lock)?
    };
    finish(&a, &rep, &out, expected_path.as_deref(), t0)
}

/// Prints what a run or a collection gave and applies --check / --write-expected.
fn finish(
    a: &Args,
    rep: &ReproduceReport,
    out: &Path,
    expected_path: Option<&Path>,
    t0: std::time::Instant,
) -> Result<()> {
    let (mut ran, mut cached, mut unfinished, mut failed) = (0, 0, 0, Vec::new());
    for o in &rep.outcomes {
        if let Some(why) = &o.rerun_because {
            println!(
                "rerun {} ({}): its files on disk were not reused: {why}",
                o.cell.label(),
                o.cell.id
            );
        }
        match &o.status {
            tag_bench::CellStatus::Ran(_) => ran += 1,
            tag_bench::CellStatus::Cached(_) => cached += 1,
            tag_bench::CellStatus::Failed(e) => failed.push(format!("{}: {e}", o.cell.label())),
            tag_bench::CellStatus::Unavailable(_) => {}
            tag_bench::CellStatus::Unfinished(_) => unfinished += 1,
        }
    }
    println!(
        "{} cells: {ran} ran, {cached} finished earlier, {} failed, {unfinished} not finished, in {:.1} s",
        rep.outcomes.len(),
        failed.len(),
        t0.elapsed().as_secs_f64()
    );
    for u in unavailable_summary(&rep.outcomes) {
        println!("not run: {u}");
    }
    for t in &rep.tables {
        let count = |w: &str| t.claims.iter().filter(|c| c.ours.word() == w).count();
        println!(
            "Table {}: claims {} held, {} inconclusive, {} did not hold, {} not available -> {}",
            t.table,
            count("held"),
            count("inconclusive"),
            count("did not hold"),
            count("not available"),
            out.join(format!("table-{}.md", t.table)).display()
        );
    }
    println!("{}", tag_bench::report::agreement_line(&rep.tables));
    println!("all results: {}", rep.readme.display());
    for f in &failed {
        eprintln!("failed: {f}");
    }
    let results = load_results(out)?;
    let finished = ran + cached;
    if let Some(path) = expected_path.filter(|_| a.write_expected) {
        // Bands from part of a grid would drop the rest from every later check.
        if finished == 0 || unfinished > 0 || !failed.is_empty() {
            bail!(
                "--write-expected needs every cell of the grid finished ({finished} finished, {unfinished} not \
                 finished, {} failed); {} is unchanged",
                failed.len(),
                path.display()
            );
        }
        Expected::from_run(&results).write(path)?;
        println!("wrote {}", path.display());
    } else if let Some(path) = expected_path {
        if finished == 0 {
            bail!(
                "--check: no cell of the grid is finished in {}, so nothing can be checked (run the grid, or \
                 --collect a directory that holds its cells)",
                out.display()
            );
        }
        let e = Expected::load(path)?;
        for note in e.stale_notes() {
            eprintln!("check: {note}");
        }
        let failures = check(&e, &results);
        if !failures.is_empty() {
            for f in &failures {
                eprintln!("check: {f}");
            }
            bail!(
                "{} regression(s) against {}",
                failures.len(),
                path.display()
            );
        }
        println!(
            "check: every cell within its band and every enforced claim (one that held beyond the bands) still holds ({})",
            path.display()
        );
    }
    if !failed.is_empty() {
        bail!("{} cell(s) failed", failed.len());
    }
    Ok(())
}

/// `--dry-run`: the grid as it stands in the results directory, and what running it would cost.
fn dry_run(opts: &ReproduceOptions) -> Result<()> {
    use tag_bench::estimate::DryStatus;
    let d = tag_bench::estimate::dry_run(opts)?;
    println!(
        "reproduce-table --dry-run: tables {:?}, preset {}, results directory {}",
        opts.tables,
        opts.preset,
        opts.out.display()
    );
    // Per method and row: cells to run and their estimate.
    let mut rows: std::collections::BTreeMap<(String, String), (usize, usize, f64)> =
        Default::default();
    for c in &d.cells {
        let key = (
            c.cell.config.algorithm.name().to_string(),
            c.cell.config.row_label(),
        );
        let e = rows.entry(key).or_default();
        e.0 += 1;
        if c.status == DryStatus::ToRun {
            e.1 += 1;
            e.2 += c.estimate_s.unwrap_or(0.0);
        }
    }
    println!(
        "{:<28} {:<10} {:>6} {:>7} {:>10}",
        "method", "row", "cells", "to run", "core-min"
    );
    for ((m, r), (n, run, s)) in &rows {
        println!("{m:<28} {r:<10} {n:>6} {run:>7} {:>10.1}", s / 60.0);
    }
    let (to_run, reusable) = (d.count(&DryStatus::ToRun), d.count(&DryStatus::Reusable));
    let unavailable = d.cells.len() - to_run - reusable;
    let hours = d.core_hours_to_run();
    println!(
        "{} cells: {to_run} to run, {reusable} reusable, {unavailable} not runnable in this build{}",
        d.cells.len(),
        if unavailable > 0 {
            " (MuJoCo: cargo xtask setup, then cargo xtask-mujoco)"
        } else {
            ""
        }
    );
    println!(
        "estimated {hours:.2} core-hours to run, about {:.1} min on {} cores (from {} committed cells' wall times{})",
        hours * 60.0 / opts.jobs as f64,
        opts.jobs,
        d.committed_cells,
        match d.unestimated() {
            0 => String::new(),
            n => format!("; {n} cells have no estimate"),
        }
    );
    if let Some(c) = d
        .cells
        .iter()
        .filter(|c| c.status == DryStatus::ToRun)
        .max_by_key(|c| c.memory_bytes)
    {
        println!(
            "largest memory estimate: {:.2} GB ({}){}",
            c.memory_bytes as f64 / 1e9,
            c.cell.label(),
            tag_bench::estimate::machine_memory_bytes().map_or(String::new(), |m| format!(
                ", of this machine's {:.1} GB",
                m as f64 / 1e9
            ))
        );
    }
    if hours > tag_bench::estimate::MAX_CORE_HOURS_UNASKED {
        println!(
            "more than {} core-hours: running it needs --yes",
            tag_bench::estimate::MAX_CORE_HOURS_UNASKED
        );
    }
    Ok(())
}
