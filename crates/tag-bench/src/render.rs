//! What a run writes from its cells' outcomes: each table's Markdown (`crate::report`), the figures
//! (`crate::plot`), `results.json` and the combined README.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::PathBuf;

use crate::error::{BenchError, Result, write_atomic};
use crate::paper::{PaperTable, TABLES};
use crate::plan::{Plan, PlannedTable, ReproduceOptions};
use crate::pool::{CellOutcome, CellStatus};
use crate::report::{RunResults, TableReport, agreement_line, roman, table_report};

/// Everything a run produced.
#[derive(Clone, Debug)]
pub struct ReproduceReport {
    /// Every distinct cell and how it ended.
    pub outcomes: Vec<CellOutcome>,
    /// One per table asked for.
    pub tables: Vec<TableReport>,
    /// The PNGs written.
    pub figures: Vec<PathBuf>,
    /// The combined README.
    pub readme: PathBuf,
}

/// A figure's drawing function ([`crate::plot::fig5`] and its kin).
type DrawFigure = fn(
    &std::path::Path,
    &[CellOutcome],
    &std::path::Path,
    Option<&PaperTable>,
    &crate::plot::Unrun,
) -> Result<()>;

/// The paper's figures: the table whose cells each draws, its file, and how.
const FIGURES: [(u32, &str, DrawFigure); 3] = [
    (1, "fig-5.png", crate::plot::fig5),
    (2, "fig-6.png", crate::plot::fig6),
    (4, "fig-7.png", crate::plot::fig7),
];

/// The committed runs whose figures a figure with unrun cells points to, smallest budget first.
const COMMITTED_FIGURE_RUNS: [&str; 2] = ["quick", "standard"];

/// What a figure of `table` says of its unfinished cells: their estimated cost (from the committed runs' rates),
/// and the first committed run under `docs/results/` (other than this one) whose figure `file` has numbers.
fn unrun(
    opts: &ReproduceOptions,
    cells: &[CellOutcome],
    table: u32,
    file: &str,
) -> crate::plot::Unrun {
    let unfinished: Vec<&crate::cell_config::Cell> = cells
        .iter()
        .filter(|o| matches!(o.status, CellStatus::Unfinished(_)))
        .map(|o| &o.cell)
        .collect();
    if unfinished.is_empty() {
        return crate::plot::Unrun::default();
    }
    let here = std::fs::canonicalize(&opts.out).ok();
    let elsewhere = COMMITTED_FIGURE_RUNS.iter().find_map(|run| {
        let dir = opts.root.join("docs/results").join(run);
        let has_numbers = std::fs::read_to_string(dir.join("results.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .and_then(|v| {
                v["tables"]
                    .as_array()?
                    .iter()
                    .find(|x| x["table"] == table)?["cells_compared"]
                    .as_u64()
            })
            .is_some_and(|n| n > 0);
        (has_numbers && dir.join(file).is_file() && std::fs::canonicalize(&dir).ok() != here)
            .then(|| format!("docs/results/{run}/{file}"))
    });
    crate::plot::Unrun {
        estimate_s: crate::estimate::core_seconds(&opts.root, &unfinished),
        elsewhere,
    }
}

/// Writes the tables, figures, `results.json` and README of a run's outcomes.
pub(crate) fn render(
    opts: &ReproduceOptions,
    plan: &Plan,
    outcomes: Vec<CellOutcome>,
    git_commit: &str,
) -> Result<ReproduceReport> {
    let git_commit = git_commit.to_string();
    let by_id: BTreeMap<&str, &CellOutcome> =
        outcomes.iter().map(|o| (o.cell.id.as_str(), o)).collect();
    let mut tables = Vec::new();
    let mut per_table: BTreeMap<u32, Vec<CellOutcome>> = BTreeMap::new();
    for PlannedTable {
        table: t,
        paper,
        cells,
        ..
    } in &plan.tables
    {
        let mine: Vec<CellOutcome> = cells
            .iter()
            .filter_map(|c| by_id.get(c.id.as_str()).map(|o| (*o).clone()))
            .collect();
        let mut label = match opts.env_override() {
            Some(env) => format!("{}` on `{env}", opts.preset),
            None => opts.preset.clone(),
        };
        if let Some(r) = &opts.reading {
            label.push_str(&format!("`, reading `{r}"));
        }
        let rep = table_report(paper, &mine, &label, &git_commit);
        write_atomic(
            &opts.out.join(format!("table-{t}.md")),
            rep.markdown.as_bytes(),
        )?;
        per_table.insert(*t, mine);
        tables.push(rep);
    }
    let mut figures = Vec::new();
    let paper_of = |t: u32| plan.tables.iter().find(|p| p.table == t).map(|p| &p.paper);
    for (t, file, draw) in FIGURES {
        if let Some(cells) = per_table.get(&t) {
            let p = opts.out.join(file);
            draw(
                &p,
                cells,
                &opts.out,
                paper_of(t),
                &unrun(opts, cells, t, file),
            )?;
            figures.push(p);
        }
    }
    let results = RunResults {
        preset: opts.preset.clone(),
        git_commit: git_commit.clone(),
        tables: tables.clone(),
    };
    let json = serde_json::to_string_pretty(&results).map_err(|source| BenchError::Json {
        what: "results.json".into(),
        source,
    })?;
    write_atomic(&opts.out.join("results.json"), json.as_bytes())?;
    let readme = opts.out.join("README.md");
    write_atomic(
        &readme,
        render_readme(opts, &git_commit, &outcomes, &tables, &figures).as_bytes(),
    )?;
    Ok(ReproduceReport {
        outcomes,
        tables,
        figures,
        readme,
    })
}

fn render_readme(
    opts: &ReproduceOptions,
    git_commit: &str,
    outcomes: &[CellOutcome],
    tables: &[TableReport],
    figures: &[PathBuf],
) -> String {
    let mut md = String::new();
    let (on_env, mut args) = match opts.env_override() {
        Some(env) => (format!(" on `{env}`"), format!(" --env {env}")),
        None => (String::new(), String::new()),
    };
    let mut asked = opts.tables.clone();
    asked.sort_unstable();
    asked.dedup();
    if asked != TABLES {
        let list: Vec<String> = opts.tables.iter().map(u32::to_string).collect();
        args.push_str(&format!(" --table {}", list.join(",")));
    }
    if let Some(n) = opts.seeds {
        args.push_str(&format!(" --seeds {n}"));
    }
    if let Some(n) = opts.epochs {
        args.push_str(&format!(" --epochs {n}"));
    }
    if let Some(a) = &opts.algorithms {
        let ids: Vec<String> = a.iter().map(|m| m.id()).collect();
        args.push_str(&format!(" --algorithms {}", ids.join(",")));
    }
    if let Some(r) = &opts.reading {
        args.push_str(&format!(" --reading {r}"));
    }
    let on_reading = opts
        .reading
        .as_ref()
        .map(|r| format!(", reading `{r}`"))
        .unwrap_or_default();
    let _ = writeln!(
        md,
        "# TAG reproduction: preset `{}`{on_env}{on_reading}\n",
        opts.preset
    );
    let _ = writeln!(md, "{}\n", agreement_line(tables));
    let _ = writeln!(
        md,
        "Made by `cargo xtask reproduce-table --preset {}{args}`; tables and figures drawn at commit `{git_commit}` \
         (where each cell ran: \"Cells\" below). Tables: ours beside the paper's; figures: learning curves (mean \
         over seeds, smoothed with a window of 3) with the paper's finals dashed. Per-cell \
         records: `cells/<id>/records.csv` (one row per epoch), `records.jsonl`, `summary.json`. Log: \
         `run.log`. Budgets and findings: `docs/reproduction.md`.\n",
        opts.preset
    );
    for t in tables {
        let _ = writeln!(md, "- [Table {}](table-{}.md)", roman(t.table), t.table);
    }
    for f in figures {
        if let Some(name) = f.file_name().and_then(|n| n.to_str()) {
            let _ = writeln!(md, "- [{name}]({name})");
        }
    }
    let _ = writeln!(md);
    for f in figures {
        if let Some(name) = f.file_name().and_then(|n| n.to_str()) {
            let _ = writeln!(md, "![{name}]({name})\n");
        }
    }
    for t in tables {
        // Demote the table's headings by one level.
        for line in t.markdown.lines() {
            if line.starts_with('#') {
                let _ = writeln!(md, "#{line}");
            } else {
                let _ = writeln!(md, "{line}");
            }
        }
        let _ = writeln!(md);
    }
    let _ = writeln!(md, "## Cells\n");
    let mut commits: BTreeMap<&str, usize> = BTreeMap::new();
    for s in outcomes.iter().filter_map(|o| o.status.summary()) {
        *commits.entry(s.git_commit.as_str()).or_default() += 1;
    }
    if !commits.is_empty() {
        let list: Vec<String> = commits
            .iter()
            .map(|(c, n)| format!("`{c}` ({n})"))
            .collect();
        let _ = writeln!(
            md,
            "The cells ran at commit(s) {} (each cell's `summary.json` records its own).\n",
            list.join(", ")
        );
    }
    let mut machines: BTreeMap<String, usize> = BTreeMap::new();
    for s in outcomes.iter().filter_map(|o| o.status.summary()) {
        let m = s
            .machine
            .as_ref()
            .map_or_else(|| "not recorded".to_string(), |m| m.describe());
        *machines.entry(m).or_default() += 1;
    }
    if !machines.is_empty() {
        let list: Vec<String> = machines.iter().map(|(m, n)| format!("{m} ({n})")).collect();
        let _ = writeln!(
            md,
            "On: {} (the CPU, the SIMD level its matmul kernels ran at, the compiler and the dependencies' \
             lock file).\n",
            list.join("; ")
        );
    }
    let migrated = outcomes
        .iter()
        .filter_map(|o| o.status.summary())
        .filter(|s| s.migrated.is_some())
        .count();
    if migrated > 0 {
        let _ = writeln!(
            md,
            "{migrated} cell(s) were carried over from an older id scheme after checking that they ran the same \
             config on the same input files (`migrated` in their `summary.json`).\n"
        );
    }
    let _ = writeln!(
        md,
        "| cell | id | status | final return | guided ratio | wall s | records |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|");
    for o in outcomes {
        let (status, fin, guided, wall) = match &o.status {
            CellStatus::Ran(s) => (
                "ran",
                format!("{:.2}", s.outcome.final_return),
                format!("{:.3}", s.outcome.guided_ratio),
                format!("{:.1}", s.wall_time_s),
            ),
            CellStatus::Cached(s) => (
                "earlier run",
                format!("{:.2}", s.outcome.final_return),
                format!("{:.3}", s.outcome.guided_ratio),
                format!("{:.1}", s.wall_time_s),
            ),
            CellStatus::Unavailable(_) => ("not available", "".into(), "".into(), "".into()),
            CellStatus::Failed(_) => ("failed", "".into(), "".into(), "".into()),
            CellStatus::Unfinished(_) => ("not finished", "".into(), "".into(), "".into()),
        };
        let link = if o.status.summary().is_some() {
            format!(
                "[csv](cells/{0}/records.csv), [summary](cells/{0}/summary.json)",
                o.cell.id
            )
        } else {
            match &o.status {
                CellStatus::Unavailable(r) | CellStatus::Failed(r) | CellStatus::Unfinished(r) => {
                    r.replace('|', "/")
                }
                _ => String::new(),
            }
        };
        let _ = writeln!(
            md,
            "| {} | `{}` | {status} | {fin} | {guided} | {wall} | {link} |",
            o.cell.label(),
            o.cell.id
        );
    }
    md
}

/// The cells that could not run in this build, one line per reason: the rows and methods it kept out.
pub fn unavailable_summary(outcomes: &[CellOutcome]) -> Vec<String> {
    let mut m: BTreeMap<&str, (Vec<String>, Vec<String>)> = BTreeMap::new();
    for o in outcomes {
        if let CellStatus::Unavailable(r) = &o.status {
            let (rows, methods) = m.entry(r.as_str()).or_default();
            let c = &o.cell.config;
            let name = c.algorithm.name();
            for (list, v) in [(&mut *rows, c.row_label()), (&mut *methods, name)] {
                if !list.contains(&v) {
                    list.push(v);
                }
            }
        }
    }
    m.into_iter()
        .map(|(why, (rows, methods))| {
            format!("{} ({}): {why}", rows.join(", "), methods.join(", "))
        })
        .collect()
}
