//! Tables beside the paper's, the paper's claims checked on a run, the combined README, and
//! [`reproduce`]: spec → grid → runner → tables, figures, README.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{BenchError, Result, write_atomic};
use crate::grid::{GridOverrides, expand};
use crate::lock::ResultsLock;
use crate::paper::{Claim, ClaimOutcome, Evidence, PaperTable, check_claim};
use crate::pool::{CellOutcome, CellStatus, RunOptions, run_grid};
use crate::spec::{ExperimentSpec, Method};
use crate::stats::{self, Interval};

/// The tables this build knows.
pub const TABLES: [u32; 4] = [1, 2, 3, 4];

/// The tables with an experiment spec (`data/experiments/table-N.toml`); a missing spec of one of them is an
/// error. Any other would be printed with the paper's numbers only.
pub const SPEC_TABLES: [u32; 4] = [1, 2, 3, 4];

/// One (algorithm, row) over its seeds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Aggregate {
    /// Seeds with a result.
    pub seeds: usize,
    /// Mean over seeds of the final return (last epoch's mean test return).
    pub mean: f64,
    /// Sample std of the seeds' final returns (0 for one seed).
    pub seed_std: f64,
    /// Population std of every last-epoch test episode, pooled over seeds (what the tables print after ±).
    pub pooled_std: f64,
    /// The seeds' final returns.
    pub finals: Vec<f64>,
    /// Interquartile mean of the seeds' finals ([`stats::iqm`]).
    #[serde(default)]
    pub iqm: f64,
    /// 95 % percentile-bootstrap interval of the mean over seeds ([`stats::mean_ci`], [`CELL_BOOTSTRAP`]);
    /// `None` with one seed, which has no spread to resample.
    #[serde(default)]
    pub mean_ci: Option<Interval>,
    /// Wall seconds, summed over seeds.
    pub wall_time_s: f64,
    /// Mean over seeds of the guided ratio: the share of training steps whose action was the teacher's.
    #[serde(default)]
    pub guided_ratio: f64,
    /// Mean over the seeds that counted it of the share of asked states with σ²(s) < T_gp
    /// ([`crate::cell::RecordsSummary::confident_share`]).
    #[serde(default)]
    pub confident_share: Option<f64>,
}

pub use crate::stats::CELL_BOOTSTRAP;

/// Averages the finished cells' finals per (algorithm id, row): the row as the paper's table files key theirs
/// ([`crate::grid::CellConfig::row`]: `sparse-reach-10`, `delayed-hopper`).
pub fn aggregate(outcomes: &[CellOutcome]) -> BTreeMap<(Method, String), Aggregate> {
    let mut by: BTreeMap<(Method, String), Vec<&crate::cell::CellSummary>> = BTreeMap::new();
    for o in outcomes {
        if let Some(s) = o.status.summary() {
            by.entry((o.cell.config.algorithm, o.cell.config.row()))
                .or_default()
                .push(s);
        }
    }
    by.into_iter()
        .map(|(k, ss)| {
            let finals: Vec<f64> = ss.iter().map(|s| s.outcome.final_return).collect();
            let n = finals.len() as f64;
            let mean = finals.iter().sum::<f64>() / n;
            let seed_std = if finals.len() > 1 {
                (finals.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
            } else {
                0.0
            };
            let pooled: Vec<f64> = ss
                .iter()
                .flat_map(|s| s.outcome.final_returns.clone())
                .collect();
            let (_, pooled_std) = tag_agents::mean_std(&pooled);
            let mean_ci = (finals.len() >= 2)
                .then(|| stats::mean_ci(&finals, &CELL_BOOTSTRAP))
                .flatten();
            (
                k,
                Aggregate {
                    seeds: finals.len(),
                    mean,
                    seed_std,
                    pooled_std,
                    iqm: stats::iqm(&finals).unwrap_or(f64::NAN),
                    mean_ci,
                    finals,
                    wall_time_s: ss.iter().map(|s| s.wall_time_s).sum(),
                    guided_ratio: ss.iter().map(|s| s.outcome.guided_ratio).sum::<f64>() / n,
                    confident_share: {
                        let shares: Vec<f64> = ss
                            .iter()
                            .filter_map(|s| s.outcome.confident_share)
                            .collect();
                        (!shares.is_empty())
                            .then(|| shares.iter().sum::<f64>() / shares.len() as f64)
                    },
                },
            )
        })
        .collect()
}

/// A claim of the paper and what became of it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClaimResult {
    /// The table.
    pub table: u32,
    /// The claim.
    pub claim: Claim,
    /// On our numbers.
    pub ours: ClaimOutcome,
    /// On the paper's own numbers (a sanity check of the transcription).
    pub paper: ClaimOutcome,
}

/// One table of a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TableReport {
    /// The table number.
    pub table: u32,
    /// The Markdown.
    pub markdown: String,
    /// The claims.
    pub claims: Vec<ClaimResult>,
    /// Per (algorithm, row): our aggregate.
    pub values: Vec<((Method, String), Aggregate)>,
    /// The paper's row labels (`SR-S10`, `Delayed-Hopper`, what claims name) and their rows (`sparse-reach-10`,
    /// `delayed-hopper`, the keys of `values`).
    pub rows: BTreeMap<String, String>,
    /// Cells of the paper's table we have a result for.
    #[serde(default)]
    pub cells_compared: usize,
    /// Of those, the cells whose mean lies inside the paper's mean ± std.
    #[serde(default)]
    pub cells_inside: usize,
}

fn roman(n: u32) -> &'static str {
    match n {
        1 => "I",
        2 => "II",
        3 => "III",
        4 => "IV",
        _ => "?",
    }
}

/// Renders a paper table with our numbers (`outcomes`: the cells of this table's grid; empty when the table
/// has no spec yet) and checks its claims.
pub fn table_report(
    paper: &PaperTable,
    outcomes: &[CellOutcome],
    preset: &str,
    git_commit: &str,
    no_spec_reason: Option<&str>,
) -> TableReport {
    let aggs = aggregate(outcomes);
    let status_of = |alg: &str, row: &str| -> Option<String> {
        let mine: Vec<&CellOutcome> = outcomes
            .iter()
            .filter(|o| o.cell.config.algorithm == alg && o.cell.config.row() == row)
            .collect();
        if mine.is_empty() {
            return Some("not in this preset".into());
        }
        mine.iter().find_map(|o| match &o.status {
            CellStatus::Unavailable(r) => Some(format!("not available: {r}")),
            CellStatus::Failed(e) => Some(format!("failed: {e}")),
            CellStatus::Unfinished(r) => Some(format!("not finished: {r}")),
            _ => None,
        })
    };
    let finals = |alg: &str, label: &str| -> Option<Vec<f64>> {
        let r = paper.rows.iter().find(|r| r.label == label)?;
        aggs.get(&(Method::parse(alg).ok()?, r.env.clone()))
            .map(|a| a.finals.clone())
    };
    let ours_evidence = Evidence::Seeds {
        finals: &finals,
        bootstrap: CELL_BOOTSTRAP,
    };
    let paper_value = |alg: &str, label: &str| paper.value(alg, label).map(|(m, _)| m);

    let mut md = String::new();
    let _ = writeln!(md, "# Table {} — {}\n", roman(paper.table), paper.title);
    let seeds = aggs.values().map(|a| a.seeds).max().unwrap_or(0);
    let _ = writeln!(
        md,
        "Preset `{preset}`, up to {seeds} seed(s) per cell, commit `{git_commit}`. Each cell: **ours** mean ± std \
         (paper mean ± std). Ours: the mean test return of the last epoch (10 episodes unless the preset says \
         otherwise), averaged over seeds; ± is the std of all last-epoch test episodes pooled over seeds. \
         ⚠ marks our mean outside the paper's mean ± std; n/a: not run (reason below the table).\n"
    );
    if let Some(r) = no_spec_reason {
        let _ = writeln!(md, "**Not reproduced yet:** {r}\n");
    }
    let _ = write!(md, "| {} |", paper.row_header);
    for c in &paper.columns {
        let _ = write!(md, " {} |", c.name);
    }
    let _ = writeln!(md);
    let _ = writeln!(md, "|---|{}", "---|".repeat(paper.columns.len()));
    let mut reasons: BTreeMap<(usize, String), Vec<String>> = BTreeMap::new();
    let (mut cells_compared, mut cells_inside) = (0, 0);
    for (ri, r) in paper.rows.iter().enumerate() {
        let _ = write!(md, "| {} |", r.label);
        for (ci, c) in paper.columns.iter().enumerate() {
            let (pm, ps) = (r.mean[ci], r.std[ci]);
            let ours = aggs.get(&(c.algorithm, r.env.clone()));
            match ours {
                Some(a) => {
                    let inside = (a.mean - pm).abs() <= ps;
                    cells_compared += 1;
                    cells_inside += usize::from(inside);
                    let mark = if inside { "" } else { " ⚠" };
                    let _ = write!(
                        md,
                        " **{:.2} ± {:.2}**{mark} ({pm:.2} ± {ps:.2}) |",
                        a.mean, a.pooled_std
                    );
                }
                None => {
                    let why = status_of(&c.algorithm.id(), &r.env)
                        .or_else(|| no_spec_reason.map(str::to_string))
                        .unwrap_or_else(|| "not run".into());
                    reasons.entry((ci, why)).or_default().push(r.label.clone());
                    let _ = write!(md, " n/a ({pm:.2} ± {ps:.2}) |");
                }
            }
            let _ = ri;
        }
        let _ = writeln!(md);
    }
    if !reasons.is_empty() {
        let _ = writeln!(md);
        for ((ci, why), rows) in &reasons {
            let _ = writeln!(
                md,
                "- n/a {} ({} {}): {why}",
                paper.columns[*ci].name,
                paper.row_header,
                rows.join(", ")
            );
        }
    }
    engagement(&mut md, paper, &aggs);
    if aggs.values().any(|a| a.seeds > 1) {
        let _ = writeln!(
            md,
            "\n## Over seeds\n\nEach cell: our mean over seeds [95 % percentile-bootstrap interval of the mean, \
             2000 resamples] · the interquartile mean · the seeds (Agarwal et al. 2021). One seed has no interval.\n"
        );
        let _ = write!(md, "| {} |", paper.row_header);
        for c in &paper.columns {
            let _ = write!(md, " {} |", c.name);
        }
        let _ = writeln!(md);
        let _ = writeln!(md, "|---|{}", "---|".repeat(paper.columns.len()));
        for r in &paper.rows {
            let _ = write!(md, "| {} |", r.label);
            for c in &paper.columns {
                match aggs.get(&(c.algorithm, r.env.clone())) {
                    Some(a) => {
                        let ci = a
                            .mean_ci
                            .map(|i| format!(" [{:.2}, {:.2}]", i.lo, i.hi))
                            .unwrap_or_default();
                        let _ = write!(md, " {:.2}{ci} · IQM {:.2} · {} |", a.mean, a.iqm, a.seeds);
                    }
                    None => {
                        let _ = write!(md, " n/a |");
                    }
                }
            }
            let _ = writeln!(md);
        }
    }
    let mut claims = Vec::new();
    let _ = writeln!(md, "\n## The paper's claims on this run\n");
    let _ = writeln!(
        md,
        "A claim \"X > Y\" **held** when the 95 % bootstrap interval over seeds of mean(X) − mean(Y) lies above 0 at \
         every row it names, **did not hold** when it lies below 0 at one, and is **inconclusive** otherwise \
         (also when a cell has one seed: one run has no interval). P(X>Y): the probability that a seed of X beats \
         a seed of Y.\n"
    );
    for c in &paper.claims {
        let ours = check_claim(paper, c, &ours_evidence);
        let on_paper = check_claim(paper, c, &Evidence::Means(&paper_value));
        let tag = match &ours {
            ClaimOutcome::Failed(_) => "**did not hold**",
            o => o.word(),
        };
        let _ = writeln!(md, "- {} — {tag} ({})", c.text, ours.detail());
        claims.push(ClaimResult {
            table: paper.table,
            claim: c.clone(),
            ours,
            paper: on_paper,
        });
    }
    TableReport {
        table: paper.table,
        markdown: md,
        claims,
        values: aggs.into_iter().collect(),
        rows: paper
            .rows
            .iter()
            .map(|r| (r.label.clone(), r.env.clone()))
            .collect(),
        cells_compared,
        cells_inside,
    }
}

/// "Did the teacher act?": per teacher-using column (TAG, TAE, the GP alone) and row, the guided ratio and the
/// share of asked states on which σ²(s) < T_gp, so that a TAG cell whose teacher never acted (and so ran its
/// learner alone) shows on the page.
fn engagement(md: &mut String, paper: &PaperTable, aggs: &BTreeMap<(Method, String), Aggregate>) {
    let columns: Vec<_> = paper
        .columns
        .iter()
        .filter(|c| c.algorithm.teacher().is_some())
        .filter(|c| {
            paper
                .rows
                .iter()
                .any(|r| aggs.contains_key(&(c.algorithm, r.env.clone())))
        })
        .collect();
    if columns.is_empty() {
        return;
    }
    let _ = writeln!(
        md,
        "\n## Did the teacher act?\n\nPer cell, mean over seeds: the **guided ratio** (share of training steps \
         that took the teacher's action; eq. 16 can give at most β of them, and none once κ ≥ T_r) / the share of \
         the states on which the teacher was asked (ξ < β, κ < T_r) with **σ²(s) < T_gp**. The GP alone takes \
         every action. –: not counted (records older than the count, or the teacher never asked).\n"
    );
    let _ = write!(md, "| {} |", paper.row_header);
    for c in &columns {
        let _ = write!(md, " {} |", c.name);
    }
    let _ = writeln!(md);
    let _ = writeln!(md, "|---|{}", "---|".repeat(columns.len()));
    for r in &paper.rows {
        let _ = write!(md, "| {} |", r.label);
        for c in &columns {
            match aggs.get(&(c.algorithm, r.env.clone())) {
                Some(a) => {
                    let share = a
                        .confident_share
                        .map_or("–".to_string(), |s| format!("{:.1} %", 100.0 * s));
                    let _ = write!(md, " {:.1} % / {share} |", 100.0 * a.guided_ratio);
                }
                None => {
                    let _ = write!(md, " n/a |");
                }
            }
        }
        let _ = writeln!(md);
    }
}

/// The one line a results README opens with: cells inside the paper's mean ± std, and what became of the
/// paper's claims.
pub fn agreement_line(tables: &[TableReport]) -> String {
    let (inside, compared) = tables.iter().fold((0, 0), |(i, c), t| {
        (i + t.cells_inside, c + t.cells_compared)
    });
    let claims: Vec<&ClaimResult> = tables.iter().flat_map(|t| &t.claims).collect();
    let count = |f: fn(&ClaimOutcome) -> bool| claims.iter().filter(|c| f(&c.ours)).count();
    let held = count(|o| matches!(o, ClaimOutcome::Held(_)));
    let inconclusive = count(|o| matches!(o, ClaimOutcome::Inconclusive(_)));
    let failed = count(|o| matches!(o, ClaimOutcome::Failed(_)));
    let na = count(|o| matches!(o, ClaimOutcome::NotAvailable(_)));
    let on_paper = claims.iter().filter(|c| c.paper.held()).count();
    format!(
        "**Agreement:** {inside} of {compared} cells inside the paper's mean ± std; of the paper's {} claims \
         ({on_paper} hold on its own numbers), {held} held, {inconclusive} inconclusive, {failed} did not hold, \
         {na} not available.",
        claims.len()
    )
}

/// What [`reproduce`] should do.
#[derive(Clone, Debug)]
pub struct ReproduceOptions {
    /// The workspace root (`data/` lives here).
    pub root: PathBuf,
    /// The output directory (default `results/<preset>/`).
    pub out: PathBuf,
    /// The tables, from 1 … 4.
    pub tables: Vec<u32>,
    /// The preset name.
    pub preset: String,
    /// Worker threads.
    pub jobs: usize,
    /// Replaces the preset's number of seeds.
    pub seeds: Option<u32>,
    /// Replaces the preset's epochs (timing probes).
    pub epochs: Option<usize>,
    /// Replaces every spec's env family ([`GridOverrides::env`]).
    pub env: Option<String>,
    /// A reading of the paper's setup ([`GridOverrides::reading`]).
    pub reading: Option<String>,
    /// Draw progress bars.
    pub progress: bool,
}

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

/// The machine-readable result of a run (`results.json`), what `--check` and `data/expected/ci.toml` use.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunResults {
    /// The preset.
    pub preset: String,
    /// The commit.
    pub git_commit: String,
    /// Per table: (algorithm, row) → aggregate.
    pub tables: Vec<TableReport>,
}

impl ReproduceOptions {
    /// The env family replacing the specs' own, when it is not the default `sparse-reach`.
    pub fn env_override(&self) -> Option<&str> {
        self.env.as_deref().filter(|e| *e != "sparse-reach")
    }
}

/// Runs the tables' grids at a preset and writes tables, figures, `results.json` and `README.md` under
/// `opts.out`, holding the results directory's lock for the whole run ([`reproduce_locked`]).
pub fn reproduce(opts: &ReproduceOptions) -> Result<ReproduceReport> {
    let lock = ResultsLock::acquire(&opts.out)?;
    reproduce_locked(opts, &lock)
}

/// One table of a run: the paper's table and, for a table with a spec, the spec and its cells.
pub struct PlannedTable {
    /// 1 … 4.
    pub table: u32,
    /// The paper's numbers and claims.
    pub paper: PaperTable,
    /// The spec (`None` for a table without one).
    pub spec: Option<ExperimentSpec>,
    /// The spec's grid at the run's preset (empty without a spec).
    pub cells: Vec<crate::grid::Cell>,
}

/// The tables of a run, loaded and checked before any cell runs: each asked-for table's paper file and, for
/// the tables that have one, its spec, expanded into cells.
pub struct Plan {
    /// In the order asked for.
    pub tables: Vec<PlannedTable>,
}

impl Plan {
    /// Loads every input of a run: bad paper files, specs and demonstrations are errors here, before work.
    pub fn load(opts: &ReproduceOptions) -> Result<Self> {
        let over = GridOverrides {
            seeds: opts.seeds,
            epochs: opts.epochs,
            env: opts.env.clone(),
            reading: opts.reading.clone(),
        };
        let mut tables = Vec::new();
        let mut n_cells = 0;
        for &t in &opts.tables {
            if !TABLES.contains(&t) {
                return Err(BenchError::Invalid {
                    file: "--table".into(),
                    message: format!("table {t}: the paper has tables 1, 2, 3, 4"),
                });
            }
            let paper = PaperTable::load_table(&opts.root, t)?;
            let (spec, cells) = if SPEC_TABLES.contains(&t) {
                let spec = ExperimentSpec::load_table(&opts.root, t)?;
                if spec.table != t {
                    return Err(BenchError::Invalid {
                        file: format!("data/experiments/table-{t}.toml"),
                        message: format!(
                            "`table = {}` in the spec of table {t}; the field must match the file name",
                            spec.table
                        ),
                    });
                }
                let cells = expand(&spec, &opts.preset, &over, &opts.root)?;
                n_cells += cells.len();
                if n_cells > crate::grid::MAX_CELLS {
                    return Err(BenchError::Invalid {
                        file: "--seeds".into(),
                        message: format!(
                            "the tables' grids have more than {} cells; ask for fewer seeds or tables",
                            crate::grid::MAX_CELLS
                        ),
                    });
                }
                (Some(spec), cells)
            } else {
                (None, Vec::new())
            };
            tables.push(PlannedTable {
                table: t,
                paper,
                spec,
                cells,
            });
        }
        Ok(Self { tables })
    }

    /// Every distinct cell of the run (a cell shared by two tables once), in table order.
    pub fn cells(&self) -> Vec<crate::grid::Cell> {
        let mut seen = std::collections::HashSet::new();
        self.tables
            .iter()
            .flat_map(|t| t.cells.iter())
            .filter(|c| seen.insert(c.id.clone()))
            .cloned()
            .collect()
    }
}

/// [`reproduce`] under a lock the caller already holds on `opts.out`.
pub fn reproduce_locked(opts: &ReproduceOptions, lock: &ResultsLock) -> Result<ReproduceReport> {
    let git_commit = crate::runner::git_commit(&opts.root);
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
    let git_commit = crate::runner::git_commit(&opts.root);
    let plan = Plan::load(opts)?;
    let outcomes = plan
        .cells()
        .into_iter()
        .map(|cell| {
            let status = match (
                crate::cell::cached(&opts.out, &cell),
                crate::grid::runnable(&cell.config),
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

/// Writes the tables, figures, `results.json` and README of a run's outcomes.
fn render(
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
        spec,
        cells,
    } in &plan.tables
    {
        let mine: Vec<CellOutcome> = cells
            .iter()
            .filter_map(|c| by_id.get(c.id.as_str()).map(|o| (*o).clone()))
            .collect();
        let reason = spec
            .is_none()
            .then_some("no experiment spec for this table yet");
        let mut label = match opts.env_override() {
            Some(env) => format!("{}` on `{env}", opts.preset),
            None => opts.preset.clone(),
        };
        if let Some(r) = &opts.reading {
            label.push_str(&format!("`, reading `{r}"));
        }
        let rep = table_report(paper, &mine, &label, &git_commit, reason);
        write_atomic(
            &opts.out.join(format!("table-{t}.md")),
            rep.markdown.as_bytes(),
        )?;
        per_table.insert(*t, mine);
        tables.push(rep);
    }
    let mut figures = Vec::new();
    if let Some(cells) = per_table.get(&1) {
        let p = opts.out.join("fig-5.png");
        crate::plot::fig5(&p, cells, &opts.out)?;
        figures.push(p);
    }
    if let Some(cells) = per_table.get(&2) {
        let p = opts.out.join("fig-6.png");
        crate::plot::fig6(&p, cells, &opts.out)?;
        figures.push(p);
    }
    if let Some(cells) = per_table.get(&4) {
        let p = opts.out.join("fig-7.png");
        crate::plot::fig7(&p, cells, &opts.out)?;
        figures.push(p);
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
        "Made by `cargo xtask reproduce-table --preset {}{args}` at commit `{git_commit}`. Tables: ours \
         beside the paper's; figures: learning curves (mean over seeds, smoothed with a window of 3). Per-cell \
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

/// Loads `results.json` of a run directory.
pub fn load_results(out: &Path) -> Result<RunResults> {
    let p = out.join("results.json");
    let text = crate::error::read_to_string(&p)?;
    serde_json::from_str(&text).map_err(|source| BenchError::Json {
        what: p.display().to_string(),
        source,
    })
}
