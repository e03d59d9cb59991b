//! `cargo xtask reproduce-table`: the paper's tables and figures, ours beside the paper's (tag-bench).

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use tag_bench::check::{Expected, check};
use tag_bench::report::{ReproduceOptions, load_results, reproduce, unavailable_summary};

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

pub fn run(a: Args) -> Result<()> {
    let root = crate::workspace_root();
    // Another env family than the specs' own gets its own results and expected file: `<preset>-<env>`.
    let run_name = match a.env.as_deref() {
        None | Some("sparse-reach") => a.preset.clone(),
        Some(env) => format!("{}-{env}", a.preset),
    };
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| root.join("results").join(&run_name));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let log_path = out.join("run.log");
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log_path)
        .with_context(|| format!("opening {}", log_path.display()))?;
    let _ = tracing_subscriber::fmt()
        .with_writer(std::sync::Mutex::new(log))
        .with_ansi(false)
        .try_init();
    let jobs = a.jobs.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    let tables = tables(&a.table)?;
    eprintln!(
        "reproduce-table: tables {tables:?}, preset {}, {jobs} jobs, out {} (log: {})",
        a.preset,
        out.display(),
        log_path.display()
    );
    let t0 = std::time::Instant::now();
    let rep = reproduce(&ReproduceOptions {
        root: root.clone(),
        out: out.clone(),
        tables,
        preset: a.preset.clone(),
        jobs,
        seeds: a.seeds,
        epochs: a.epochs,
        env: a.env.clone(),
        progress: std::io::IsTerminal::is_terminal(&std::io::stderr()),
    })?;
    let (mut ran, mut cached, mut failed) = (0, 0, Vec::new());
    for o in &rep.outcomes {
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
        println!("not available yet: {u}");
    }
    if rep.tables.iter().any(|t| t.table == 4) {
        println!(
            "not available yet: Table IV (delayed MuJoCo): no experiment spec yet; the paper's numbers are in table-4.md"
        );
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
    let expected_path = root.join(format!("data/expected/{run_name}.toml"));
    if a.write_expected {
        let e = Expected::from_run(&results);
        std::fs::create_dir_all(expected_path.parent().unwrap_or(&root))?;
        std::fs::write(&expected_path, e.to_toml()?)
            .with_context(|| format!("writing {}", expected_path.display()))?;
        println!("wrote {}", expected_path.display());
    }
    if a.check {
        let e = Expected::load(&expected_path)?;
        let failures = check(&e, &results);
        if !failures.is_empty() {
            for f in &failures {
                eprintln!("check: {f}");
            }
            bail!(
                "{} regression(s) against {}",
                failures.len(),
                expected_path.display()
            );
        }
        println!(
            "check: every cell within its band and every enforced claim (one that held beyond the bands) still holds ({})",
            expected_path.display()
        );
    }
    if !failed.is_empty() {
        bail!("{} cell(s) failed", failed.len());
    }
    Ok(())
}
