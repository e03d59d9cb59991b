//! `cargo xtask reproduce-table`: the paper's tables and figures, ours beside the paper's (tag-bench).

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use tag_bench::ResultsLock;
use tag_bench::check::{Expected, check};
use tag_bench::report::{ReproduceOptions, load_results, reproduce_locked, unavailable_summary};

/// The options of the subcommand.
pub struct Args {
    pub table: String,
    pub preset: String,
    pub jobs: Option<usize>,
    pub seeds: Option<u32>,
    pub epochs: Option<usize>,
    pub env: Option<String>,
    pub out: Option<PathBuf>,
    pub check: bool,
    pub write_expected: bool,
    pub expected: Option<PathBuf>,
}

fn tables(s: &str) -> Result<Vec<u32>> {
    if s == "all" {
        return Ok(tag_bench::report::TABLES.to_vec());
    }
    s.split(',')
        .map(|t| match t.trim() {
            "1" | "I" => Ok(1),
            "2" | "II" => Ok(2),
            "3" | "III" => Ok(3),
            "4" | "IV" => Ok(4),
            other => bail!("--table {other}: give 1, 2, 3, 4 or all"),
        })
        .collect()
}

/// The overrides of a run that make its numbers another preset's than the committed one: with any of them, the
/// default expected file (`data/expected/<preset>.toml`) neither describes the run nor may be overwritten by it.
fn overrides(a: &Args) -> Result<Vec<String>> {
    let mut v = Vec::new();
    if let Some(s) = a.seeds {
        v.push(format!("--seeds {s}"));
    }
    if let Some(e) = a.epochs {
        v.push(format!("--epochs {e}"));
    }
    let mut asked = tables(&a.table)?;
    asked.sort_unstable();
    asked.dedup();
    if asked != tag_bench::report::TABLES {
        v.push(format!("--table {}", a.table));
    }
    if let Some(env) = a.env.as_deref().filter(|e| *e != "sparse-reach") {
        v.push(format!("--env {env}"));
    }
    Ok(v)
}

/// The expected file of `--check` / `--write-expected`, after refusing the combinations that would compare a
/// run with bands of another grid, or overwrite committed bands with them. Checked before any cell runs.
fn expected_file(a: &Args, root: &std::path::Path) -> Result<Option<PathBuf>> {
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
        None if over.is_empty() => root.join(format!("data/expected/{}.toml", a.preset)),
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
                a.preset,
                if a.check {
                    "this run's grid is another one, so every cell would be compared with the wrong band."
                } else {
                    "this run's bands would replace them."
                }
            )
        }
    };
    if a.check {
        let e = Expected::load(&path).with_context(|| {
            format!(
                "--check needs the expected file {} (write it with --write-expected)",
                path.display()
            )
        })?;
        if e.preset != a.preset {
            bail!(
                "{} holds the bands of preset `{}`, this run is preset `{}`",
                path.display(),
                e.preset,
                a.preset
            );
        }
    }
    Ok(Some(path))
}

pub fn run(a: Args) -> Result<()> {
    let root = crate::workspace_root();
    let expected_path = expected_file(&a, &root)?;
    // Another env family than the specs' own gets its own results directory: `<preset>-<env>`.
    let run_name = match a.env.as_deref() {
        None | Some("sparse-reach") => a.preset.clone(),
        Some(env) => format!("{}-{env}", a.preset),
    };
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| root.join("results").join(&run_name));
    // One writer per results directory: taken before anything is written there, the log included.
    let lock = ResultsLock::acquire(&out)?;
    let log_path = out.join("run.log");
    crate::log_to(&log_path)?;
    let jobs = a.jobs.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    if jobs == 0 {
        bail!("--jobs 0: give at least 1");
    }
    let tables = tables(&a.table)?;
    eprintln!(
        "reproduce-table: tables {tables:?}, preset {}, {jobs} jobs, out {} (log: {})",
        a.preset,
        out.display(),
        log_path.display()
    );
    let t0 = std::time::Instant::now();
    let rep = reproduce_locked(
        &ReproduceOptions {
            root: root.clone(),
            out: out.clone(),
            tables,
            preset: a.preset.clone(),
            jobs,
            seeds: a.seeds,
            epochs: a.epochs,
            env: a.env.clone(),
            progress: std::io::IsTerminal::is_terminal(&std::io::stderr()),
        },
        &lock,
    )?;
    let (mut ran, mut cached, mut failed) = (0, 0, Vec::new());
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
        }
    }
    println!(
        "{} cells: {ran} ran, {cached} finished earlier, {} failed, in {:.1} s",
        rep.outcomes.len(),
        failed.len(),
        t0.elapsed().as_secs_f64()
    );
    for u in unavailable_summary(&rep.outcomes) {
        println!("not run: {u}");
    }
    for t in &rep.tables {
        let held = t.claims.iter().filter(|c| c.ours.held()).count();
        let checked = t
            .claims
            .iter()
            .filter(|c| !matches!(c.ours, tag_bench::ClaimOutcome::NotAvailable(_)))
            .count();
        println!(
            "Table {}: {held} of {checked} checkable claims held ({} not checkable) -> {}",
            t.table,
            t.claims.len() - checked,
            out.join(format!("table-{}.md", t.table)).display()
        );
    }
    println!("all results: {}", rep.readme.display());
    for f in &failed {
        eprintln!("failed: {f}");
    }
    let results = load_results(&out)?;
    if let Some(path) = expected_path.as_ref().filter(|_| a.write_expected) {
        let e = Expected::from_run(&results);
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)?;
        }
        std::fs::write(path, e.to_toml()?)
            .with_context(|| format!("writing {}", path.display()))?;
        println!("wrote {}", path.display());
    } else if let Some(path) = &expected_path {
        let e = Expected::load(path)?;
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
