//! The paper's published tables (`data/paper/table-N.toml`) and its claims about them.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{BenchError, Result, read_toml};

/// One column of a paper table: the name the paper prints and our algorithm id.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperColumn {
    /// As printed, e.g. `TAG-SAC`, `SAC from Demonstration`.
    pub name: String,
    /// Our algorithm id, e.g. `tag-sac`, `sacfd`.
    pub algorithm: String,
}

/// One row: an environment with the paper's mean and std per column.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperRow {
    /// As printed, e.g. `SR-S10` (Table III prints `1` … `5`).
    pub label: String,
    /// Our env id, e.g. `sparse-reach-10`.
    pub env: String,
    /// Means, one per column.
    pub mean: Vec<f64>,
    /// Standard deviations, one per column.
    pub std: Vec<f64>,
}

/// The kind of a claim.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClaimKind {
    /// `a` > `b` in every listed row.
    Greater,
    /// `a` is the highest of the row's columns (of those with a value) in every listed row.
    Best,
    /// `a` does not increase from one row to the next, over all rows in order.
    Decreasing,
}

/// A statement of the paper about a table, checked against a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Claim {
    /// The claim in words, e.g. `TAG-SAC > SAC at L = 50`.
    pub text: String,
    /// How to check it.
    pub kind: ClaimKind,
    /// The algorithm the claim is about.
    pub a: String,
    /// The algorithm it is compared with (`greater` only).
    #[serde(default)]
    pub b: Option<String>,
    /// One row label (shorthand for `rows = [row]`).
    #[serde(default)]
    pub row: Option<String>,
    /// Row labels.
    #[serde(default)]
    pub rows: Vec<String>,
}

impl Claim {
    /// The rows the claim covers (every row of the table for `decreasing`).
    pub fn row_labels(&self) -> Vec<String> {
        let mut rows = self.rows.clone();
        if let Some(r) = &self.row {
            rows.insert(0, r.clone());
        }
        rows
    }
}

/// A paper table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperTable {
    /// 1 … 4.
    pub table: u32,
    /// The caption.
    pub title: String,
    /// The header of the first column, as printed.
    pub row_header: String,
    /// The columns.
    pub columns: Vec<PaperColumn>,
    /// The rows.
    pub rows: Vec<PaperRow>,
    /// The paper's claims about it.
    #[serde(default)]
    pub claims: Vec<Claim>,
}

impl PaperTable {
    /// Loads and validates `path`.
    pub fn load(path: &Path) -> Result<Self> {
        let t: Self = read_toml(path)?;
        t.validate(&path.display().to_string())?;
        Ok(t)
    }

    /// Loads `data/paper/table-{n}.toml` under `root`; its `table` field must be `n`.
    pub fn load_table(root: &Path, n: u32) -> Result<Self> {
        let path = root.join(format!("data/paper/table-{n}.toml"));
        let t = Self::load(&path)?;
        if t.table != n {
            return Err(BenchError::Invalid {
                file: path.display().to_string(),
                message: format!(
                    "`table = {}` in the file of table {n}; the field must match the file name",
                    t.table
                ),
            });
        }
        Ok(t)
    }

    fn validate(&self, file: &str) -> Result<()> {
        let bad = |message: String| BenchError::Invalid {
            file: file.to_string(),
            message,
        };
        if self.columns.is_empty() || self.rows.is_empty() {
            return Err(bad("a table needs at least one column and one row".into()));
        }
        for (i, c) in self.columns.iter().enumerate() {
            if self.columns[..i].iter().any(|d| d.algorithm == c.algorithm) {
                return Err(bad(format!(
                    "two columns with algorithm `{}`; give each column its own",
                    c.algorithm
                )));
            }
        }
        for (i, r) in self.rows.iter().enumerate() {
            if self.rows[..i].iter().any(|q| q.label == r.label) {
                return Err(bad(format!("two rows labelled `{}`", r.label)));
            }
        }
        for r in &self.rows {
            if r.mean.len() != self.columns.len() || r.std.len() != self.columns.len() {
                return Err(bad(format!(
                    "row {}: {} means and {} stds for {} columns; give one per column",
                    r.label,
                    r.mean.len(),
                    r.std.len(),
                    self.columns.len()
                )));
            }
        }
        for c in &self.claims {
            if self.column(&c.a).is_none() {
                return Err(bad(format!(
                    "claim `{}`: no column with algorithm `{}`",
                    c.text, c.a
                )));
            }
            match (c.kind, &c.b) {
                (ClaimKind::Greater, None) => {
                    return Err(bad(format!("claim `{}`: kind greater needs `b`", c.text)));
                }
                (ClaimKind::Greater, Some(b)) if self.column(b).is_none() => {
                    return Err(bad(format!(
                        "claim `{}`: no column with algorithm `{b}`",
                        c.text
                    )));
                }
                _ => {}
            }
            if c.kind != ClaimKind::Decreasing && c.row_labels().is_empty() {
                return Err(bad(format!("claim `{}`: give `row` or `rows`", c.text)));
            }
            for l in c.row_labels() {
                if self.row(&l).is_none() {
                    return Err(bad(format!("claim `{}`: no row labelled `{l}`", c.text)));
                }
            }
        }
        Ok(())
    }

    /// The index of the column of `algorithm`.
    pub fn column(&self, algorithm: &str) -> Option<usize> {
        self.columns.iter().position(|c| c.algorithm == algorithm)
    }

    /// The index of the row labelled `label`.
    pub fn row(&self, label: &str) -> Option<usize> {
        self.rows.iter().position(|r| r.label == label)
    }

    /// The paper's (mean, std) for `algorithm` in row `label`.
    pub fn value(&self, algorithm: &str, label: &str) -> Option<(f64, f64)> {
        let (c, r) = (self.column(algorithm)?, self.row(label)?);
        Some((self.rows[r].mean[c], self.rows[r].std[c]))
    }
}

/// The outcome of checking a claim.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "outcome", content = "detail")]
pub enum ClaimOutcome {
    /// It held.
    Held(String),
    /// It did not hold.
    Failed(String),
    /// A value it needs is missing (an algorithm not available yet, a cell not run).
    NotAvailable(String),
}

impl ClaimOutcome {
    /// Whether it held.
    pub fn held(&self) -> bool {
        matches!(self, ClaimOutcome::Held(_))
    }
}

/// Checks `claim` on a table whose values are given by `value(algorithm, row label)` (a mean, or `None`).
pub fn check_claim(
    table: &PaperTable,
    claim: &Claim,
    value: &dyn Fn(&str, &str) -> Option<f64>,
) -> ClaimOutcome {
    let fmt = |x: f64| format!("{x:.2}");
    match claim.kind {
        ClaimKind::Greater => {
            let b = claim.b.as_deref().unwrap_or_default();
            let mut parts = Vec::new();
            let mut all = true;
            for l in claim.row_labels() {
                let (Some(x), Some(y)) = (value(&claim.a, &l), value(b, &l)) else {
                    return ClaimOutcome::NotAvailable(format!(
                        "no value for {} or {b} at {l}",
                        claim.a
                    ));
                };
                all &= x > y;
                parts.push(format!("{l}: {} vs {}", fmt(x), fmt(y)));
            }
            let detail = parts.join("; ");
            if all {
                ClaimOutcome::Held(detail)
            } else {
                ClaimOutcome::Failed(detail)
            }
        }
        ClaimKind::Best => {
            let mut parts = Vec::new();
            let mut all = true;
            for l in claim.row_labels() {
                let Some(x) = value(&claim.a, &l) else {
                    return ClaimOutcome::NotAvailable(format!("no value for {} at {l}", claim.a));
                };
                let others: Vec<(String, f64)> = table
                    .columns
                    .iter()
                    .filter(|c| c.algorithm != claim.a)
                    .filter_map(|c| value(&c.algorithm, &l).map(|v| (c.name.clone(), v)))
                    .collect();
                if others.is_empty() {
                    return ClaimOutcome::NotAvailable(format!(
                        "no other method has a value at {l}"
                    ));
                }
                let (best_name, best) =
                    others
                        .iter()
                        .cloned()
                        .fold((String::new(), f64::NEG_INFINITY), |acc, o| {
                            if o.1 > acc.1 { o } else { acc }
                        });
                all &= x > best;
                parts.push(format!(
                    "{l}: {} vs best other {best_name} {} (of {} available)",
                    fmt(x),
                    fmt(best),
                    others.len()
                ));
            }
            let detail = parts.join("; ");
            if all {
                ClaimOutcome::Held(detail)
            } else {
                ClaimOutcome::Failed(detail)
            }
        }
        ClaimKind::Decreasing => {
            let mut xs = Vec::new();
            for r in &table.rows {
                match value(&claim.a, &r.label) {
                    Some(x) => xs.push(x),
                    None => {
                        return ClaimOutcome::NotAvailable(format!(
                            "no value for {} at {}",
                            claim.a, r.label
                        ));
                    }
                }
            }
            let detail = xs.iter().map(|x| fmt(*x)).collect::<Vec<_>>().join(" → ");
            if xs.windows(2).all(|w| w[1] <= w[0]) {
                ClaimOutcome::Held(detail)
            } else {
                ClaimOutcome::Failed(detail)
            }
        }
    }
}
