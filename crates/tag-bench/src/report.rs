//! Tables beside the paper's: the finished cells aggregated per (method, row), each table with our numbers
//! beside the paper's and the paper's claims checked on the seeds, and a run's machine-readable results
//! (`results.json`). Running the grids and writing the files is `crate::reproduce`'s.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{BenchError, Result};
use crate::method::Method;
use crate::paper::{Claim, PaperTable};
use crate::pool::{CellOutcome, CellStatus};
use crate::stats::{self, Interval};
use crate::verdict::{ClaimOutcome, Evidence, check_claim};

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

use crate::stats::CELL_BOOTSTRAP;

/// Averages the finished cells' finals per (algorithm id, row): the row as the paper's table files key theirs
/// ([`crate::cell_config::CellConfig::row`]: `sparse-reach-10`, `delayed-hopper`).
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

pub(crate) fn roman(n: u32) -> &'static str {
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
) -> TableReport {
    let aggs = aggregate(outcomes);
    let status_of = |alg: Method, row: &str| -> Option<String> {
        let mine: Vec<&CellOutcome> = outcomes
            .iter()
            .filter(|o| o.cell.config.algorithm == alg && o.cell.config.row() == row)
            .collect();
        if mine.is_empty() {
            return Some("not in this grid (its preset, or `--algorithms`)".into());
        }
        mine.iter().find_map(|o| match &o.status {
            CellStatus::Unavailable(r) => Some(format!("not available: {r}")),
            CellStatus::Failed(e) => Some(format!("failed: {e}")),
            CellStatus::Unfinished(r) => Some(format!("not finished: {r}")),
            _ => None,
        })
    };
    let finals = |alg: Method, label: &str| -> Option<Vec<f64>> {
        let r = paper.rows.iter().find(|r| r.label == label)?;
        aggs.get(&(alg, r.env.clone())).map(|a| a.finals.clone())
    };
    let ours_evidence = Evidence::Seeds {
        finals: &finals,
        bootstrap: CELL_BOOTSTRAP,
    };
    let paper_value = |alg: Method, label: &str| paper.value(alg, label).map(|(m, _)| m);

    let mut md = String::new();
    let _ = writeln!(md, "# Table {} — {}\n", roman(paper.table), paper.title);
    let seeds = aggs.values().map(|a| a.seeds).max().unwrap_or(0);
    let _ = writeln!(
        md,
        "Preset `{preset}`, up to {seeds} seed(s) per cell, drawn at commit `{git_commit}`. Each cell: **ours** mean ± std \
         (paper mean ± std). Ours: the mean test return of the last epoch (10 episodes unless the preset says \
         otherwise), averaged over seeds; ± is the std of all last-epoch test episodes pooled over seeds. \
         ⚠ marks our mean outside the paper's mean ± std; n/a: not run (reason below the table).\n"
    );
    let _ = write!(md, "| {} |", paper.row_header);
    for c in &paper.columns {
        let _ = write!(md, " {} |", c.name);
    }
    let _ = writeln!(md);
    let _ = writeln!(md, "|---|{}", "---|".repeat(paper.columns.len()));
    let mut reasons: BTreeMap<(usize, String), Vec<String>> = BTreeMap::new();
    let (mut cells_compared, mut cells_inside) = (0, 0);
    for (ri, r) in paper.rows.iter().enumerate() {
        let _ = write!(md, "| {} |", r.display_label());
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
                    let why = status_of(c.algorithm, &r.env).unwrap_or_else(|| "not run".into());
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
    beyond_the_paper(&mut md, paper, &aggs);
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
            let _ = write!(md, "| {} |", r.display_label());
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

/// The run's methods that the paper's table has no column for (TD3 and TAG-TD3 in Table I), at the table's rows:
/// ours only.
fn beyond_the_paper(
    md: &mut String,
    paper: &PaperTable,
    aggs: &BTreeMap<(Method, String), Aggregate>,
) {
    let mut extra: Vec<Method> = Vec::new();
    for (m, _) in aggs.keys() {
        if paper.column(*m).is_none() && !extra.contains(m) {
            extra.push(*m);
        }
    }
    if extra.is_empty() {
        return;
    }
    let _ = writeln!(
        md,
        "\n## Beyond the paper\n\nMethods of this run that the paper's table does not have (ours only; the same \
         rows, settings and seeds as the table's): mean ± the pooled std of the last epoch's test episodes.\n"
    );
    let _ = write!(md, "| {} |", paper.row_header);
    for m in &extra {
        let _ = write!(md, " {} |", m.name());
    }
    let _ = writeln!(md);
    let _ = writeln!(md, "|---|{}", "---|".repeat(extra.len()));
    for r in &paper.rows {
        let _ = write!(md, "| {} |", r.display_label());
        for m in &extra {
            match aggs.get(&(*m, r.env.clone())) {
                Some(a) => {
                    let _ = write!(md, " **{:.2} ± {:.2}** |", a.mean, a.pooled_std);
                }
                None => {
                    let _ = write!(md, " n/a |");
                }
            }
        }
        let _ = writeln!(md);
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
        let _ = write!(md, "| {} |", r.display_label());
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

/// Loads `results.json` of a run directory.
pub fn load_results(out: &Path) -> Result<RunResults> {
    let p = out.join("results.json");
    let text = crate::error::read_to_string(&p)?;
    serde_json::from_str(&text).map_err(|source| BenchError::Json {
        what: p.display().to_string(),
        source,
    })
}
