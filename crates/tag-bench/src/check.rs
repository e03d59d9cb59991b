//! The CI regression of the table numbers: a run of the `ci` preset against `data/expected/ci.toml`.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{BenchError, Result, read_toml};
use crate::report::RunResults;

/// The band of one (algorithm, size) of a committed run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExpectedCell {
    /// Algorithm id.
    pub algorithm: String,
    /// Sparse-reach size L.
    pub size: u32,
    /// Seeds of the committed run.
    pub seeds: usize,
    /// Mean over seeds of the final return in the committed run.
    pub mean: f64,
    /// Sample std of the seeds' finals in the committed run.
    pub seed_std: f64,
    /// Lower edge of the band.
    pub lo: f64,
    /// Upper edge of the band.
    pub hi: f64,
}

/// A claim's outcome in the committed run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExpectedClaim {
    /// The table.
    pub table: u32,
    /// The claim's text (as in `data/paper/table-N.toml`).
    pub text: String,
    /// Whether it held.
    pub held: bool,
}

/// `data/expected/ci.toml`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Expected {
    /// The preset (`ci`).
    pub preset: String,
    /// The commit of the committed run.
    pub git_commit: String,
    /// How the bands were set.
    pub rule: String,
    /// One per (algorithm, size).
    pub cells: Vec<ExpectedCell>,
    /// Every claim with a value in the committed run.
    pub claims: Vec<ExpectedClaim>,
}

/// Band half-width: 2 sample stds of the seeds' finals, at least [`MIN_HALF_WIDTH`] return units.
pub const SEED_STDS: f64 = 2.0;
/// The least half-width: 2 return units (a seed spread of 0 would otherwise make any change a failure).
pub const MIN_HALF_WIDTH: f64 = 2.0;

impl Expected {
    /// Loads `path`.
    pub fn load(path: &Path) -> Result<Self> {
        read_toml(path)
    }

    /// The expected file of a run: bands mean ± max(2 · seed std, 2).
    pub fn from_run(r: &RunResults) -> Self {
        let mut cells: Vec<ExpectedCell> = Vec::new();
        let mut claims = Vec::new();
        for t in &r.tables {
            for ((alg, size), a) in &t.values {
                if cells.iter().any(|c| &c.algorithm == alg && c.size == *size) {
                    continue;
                }
                let h = (SEED_STDS * a.seed_std).max(MIN_HALF_WIDTH);
                cells.push(ExpectedCell {
                    algorithm: alg.clone(),
                    size: *size,
                    seeds: a.seeds,
                    mean: a.mean,
                    seed_std: a.seed_std,
                    lo: a.mean - h,
                    hi: a.mean + h,
                });
            }
            for c in &t.claims {
                if let crate::paper::ClaimOutcome::NotAvailable(_) = c.ours {
                    continue;
                }
                claims.push(ExpectedClaim {
                    table: t.table,
                    text: c.claim.text.clone(),
                    held: c.ours.held(),
                });
            }
        }
        Self {
            preset: r.preset.clone(),
            git_commit: r.git_commit.clone(),
            rule: format!(
                "band = mean ± max({SEED_STDS} × sample std of the seeds' finals, {MIN_HALF_WIDTH})"
            ),
            cells,
            claims,
        }
    }

    /// The TOML text.
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string(self).map_err(|e| BenchError::Invalid {
            file: "expected".into(),
            message: e.to_string(),
        })
    }
}

/// Compares a run with the expected file; returns one line per cell outside its band, per cell missing, and
/// per claim that held in the committed run and does not now. Empty: the check passed.
pub fn check(expected: &Expected, run: &RunResults) -> Vec<String> {
    let mut failures = Vec::new();
    if expected.preset != run.preset {
        failures.push(format!(
            "the expected file is for preset `{}`, the run is `{}`",
            expected.preset, run.preset
        ));
    }
    for e in &expected.cells {
        let ours = run.tables.iter().find_map(|t| {
            t.values
                .iter()
                .find(|((a, s), _)| a == &e.algorithm && *s == e.size)
                .map(|(_, v)| v)
        });
        match ours {
            None => failures.push(format!(
                "{} L={}: no result in this run (expected {:.2} in [{:.2}, {:.2}])",
                e.algorithm, e.size, e.mean, e.lo, e.hi
            )),
            Some(v) if v.mean < e.lo || v.mean > e.hi => failures.push(format!(
                "{} L={}: final return {:.2} left its band [{:.2}, {:.2}] (committed run {:.2}, seed std {:.2})",
                e.algorithm, e.size, v.mean, e.lo, e.hi, e.mean, e.seed_std
            )),
            Some(_) => {}
        }
    }
    for c in expected.claims.iter().filter(|c| c.held) {
        let now = run
            .tables
            .iter()
            .filter(|t| t.table == c.table)
            .flat_map(|t| &t.claims)
            .find(|x| x.claim.text == c.text);
        match now {
            Some(x) if x.ours.held() => {}
            Some(x) => failures.push(format!(
                "Table {} claim `{}` held in the committed run and does not now: {:?}",
                c.table, c.text, x.ours
            )),
            None => failures.push(format!(
                "Table {} claim `{}` is not in this run",
                c.table, c.text
            )),
        }
    }
    failures
}
