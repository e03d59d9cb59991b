//! The paper's published tables (`data/paper/table-N.toml`) and its claims about them.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{BenchError, Result, read_toml};
use crate::method::Method;

/// The paper's tables, which this build reproduces.
pub const TABLES: [u32; 4] = [1, 2, 3, 4];

/// One column of a paper table: the name the paper prints and our algorithm id.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperColumn {
    /// As printed, e.g. `TAG-SAC`, `SAC from Demonstration`.
    pub name: String,
    /// Our method, written as its algorithm id, e.g. `tag-sac`, `sacfd`.
    pub algorithm: Method,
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

impl PaperRow {
    /// The label as our tables print it: the paper's, with the arena size beside a bare number (Table III's
    /// `1` … `5` are L = 10 … 50, which its caption says and its rows do not).
    pub fn display_label(&self) -> String {
        match self.env.strip_prefix("sparse-reach-") {
            Some(size) if self.label.parse::<u32>().is_ok() => {
                format!("{} (L = {size})", self.label)
            }
            _ => self.label.clone(),
        }
    }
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
    /// The method the claim is about (its algorithm id in the file, checked when it is read).
    pub a: Method,
    /// The method it is compared with (`greater` only).
    #[serde(default)]
    pub b: Option<Method>,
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
            if self.column(c.a).is_none() {
                return Err(bad(format!(
                    "claim `{}`: no column with algorithm `{}`",
                    c.text, c.a
                )));
            }
            match (c.kind, &c.b) {
                (ClaimKind::Greater, None) => {
                    return Err(bad(format!("claim `{}`: kind greater needs `b`", c.text)));
                }
                (ClaimKind::Greater, Some(b)) if self.column(*b).is_none() => {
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
    pub fn column(&self, algorithm: Method) -> Option<usize> {
        self.columns.iter().position(|c| c.algorithm == algorithm)
    }

    /// The index of the row labelled `label`.
    pub fn row(&self, label: &str) -> Option<usize> {
        self.rows.iter().position(|r| r.label == label)
    }

    /// The paper's (mean, std) for `algorithm` in row `label`.
    pub fn value(&self, algorithm: Method, label: &str) -> Option<(f64, f64)> {
        let (c, r) = (self.column(algorithm)?, self.row(label)?);
        Some((self.rows[r].mean[c], self.rows[r].std[c]))
    }
}
