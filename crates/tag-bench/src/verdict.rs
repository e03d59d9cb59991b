//! The paper's claims checked on our results ([`check_claim`]): on the means as the paper prints them, or on the
//! seeds' finals with bootstrap intervals of the differences, each claim held, did not hold, inconclusive or not
//! available.

use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

use crate::method::Method;
use crate::paper::{Claim, ClaimKind, PaperTable};
use crate::stats::{self, Bootstrap, Interval, Verdict};

/// The outcome of checking a claim.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "outcome", content = "detail")]
pub enum ClaimOutcome {
    /// It held.
    Held(String),
    /// It did not hold.
    Failed(String),
    /// The evidence does not decide it: an interval of a difference holds 0, or a cell has one seed.
    Inconclusive(String),
    /// A value it needs is missing (an algorithm not available yet, a cell not run).
    NotAvailable(String),
}

impl ClaimOutcome {
    /// Whether it held.
    pub fn held(&self) -> bool {
        matches!(self, ClaimOutcome::Held(_))
    }

    /// `held`, `did not hold`, `inconclusive` or `not available`.
    pub fn word(&self) -> &'static str {
        match self {
            ClaimOutcome::Held(_) => "held",
            ClaimOutcome::Failed(_) => "did not hold",
            ClaimOutcome::Inconclusive(_) => "inconclusive",
            ClaimOutcome::NotAvailable(_) => "not available",
        }
    }

    /// The numbers it was decided on.
    pub fn detail(&self) -> &str {
        match self {
            ClaimOutcome::Held(d)
            | ClaimOutcome::Failed(d)
            | ClaimOutcome::Inconclusive(d)
            | ClaimOutcome::NotAvailable(d) => d,
        }
    }
}

/// What a claim is checked on.
pub enum Evidence<'a> {
    /// One number per (algorithm, row label), as the paper prints its means: "X > Y" holds when x > y and fails
    /// when x < y.
    Means(&'a dyn Fn(Method, &str) -> Option<f64>),
    /// The seeds' final returns per (algorithm, row label): "X > Y" holds when the percentile-bootstrap interval
    /// of mean(X) − mean(Y) ([`stats::difference_ci`], the two resampled apart) lies above 0, fails when it lies
    /// below 0, and is inconclusive when it holds 0 or a side has fewer than two seeds (one seed has no
    /// interval: a point comparison would pass the noise of one run off as evidence).
    Seeds {
        /// The finals.
        finals: &'a dyn Fn(Method, &str) -> Option<Vec<f64>>,
        /// How the intervals are drawn.
        bootstrap: Bootstrap,
    },
}

/// X against Y at one row.
struct Comparison {
    x: f64,
    y: f64,
    /// The interval of x − y (a point for [`Evidence::Means`]); `None`: too few seeds for one.
    ci: Option<Interval>,
    /// P(X > Y) over seeds ([`stats::probability_of_improvement`]); `None` for means.
    poi: Option<f64>,
    /// The seeds on each side (`None` for means).
    seeds: Option<(usize, usize)>,
}

/// The scores of `algorithm` at a row: one mean, or the seeds' finals.
fn scores(evidence: &Evidence, algorithm: Method, label: &str) -> Option<Vec<f64>> {
    match evidence {
        Evidence::Means(value) => value(algorithm, label).map(|m| vec![m]),
        Evidence::Seeds { finals, .. } => finals(algorithm, label).filter(|v| !v.is_empty()),
    }
}

impl Comparison {
    /// `a` against `b` at `label` (`None` when either has no value).
    fn of(evidence: &Evidence, a: Method, b: Method, label: &str) -> Option<Self> {
        Some(Self::between(
            evidence,
            &scores(evidence, a, label)?,
            &scores(evidence, b, label)?,
        ))
    }

    /// Scores `xs` against `ys` (neither empty).
    fn between(evidence: &Evidence, xs: &[f64], ys: &[f64]) -> Self {
        let (x, y) = (
            stats::mean(xs).unwrap_or(f64::NAN),
            stats::mean(ys).unwrap_or(f64::NAN),
        );
        match evidence {
            Evidence::Means(_) => Self {
                x,
                y,
                ci: Some(Interval {
                    lo: x - y,
                    hi: x - y,
                }),
                poi: None,
                seeds: None,
            },
            Evidence::Seeds { bootstrap, .. } => Self {
                x,
                y,
                ci: (xs.len() >= 2 && ys.len() >= 2)
                    .then(|| stats::difference_ci(xs, ys, bootstrap))
                    .flatten(),
                poi: stats::probability_of_improvement(xs, ys),
                seeds: Some((xs.len(), ys.len())),
            },
        }
    }

    /// The verdict on "X > Y" (`strict`) or "X ≥ Y".
    fn verdict(&self, strict: bool) -> Verdict {
        match self.ci {
            None => Verdict::Inconclusive,
            Some(ci) if strict => ci.verdict(),
            Some(ci) if ci.lo >= 0.0 => Verdict::Held,
            Some(ci) if ci.hi < 0.0 => Verdict::DidNotHold,
            Some(_) => Verdict::Inconclusive,
        }
    }

    /// `x vs y`, with the interval and P(X > Y) when on seeds.
    fn describe(&self) -> String {
        let mut s = format!("{:.2} vs {:.2}", self.x, self.y);
        match (self.seeds, self.ci) {
            (None, _) => {}
            (Some(_), Some(ci)) => {
                let _ = write!(s, ", Δ 95% CI [{:.2}, {:.2}]", ci.lo, ci.hi);
            }
            (Some((n, m)), None) => {
                let _ = write!(s, ", {n} vs {m} seed(s): no interval");
            }
        }
        if let Some(p) = self.poi {
            let _ = write!(s, ", P(X>Y) {p:.2}");
        }
        s
    }
}

/// Every part held: held; any part failed: did not hold; otherwise inconclusive.
fn combine(verdicts: &[Verdict], detail: String) -> ClaimOutcome {
    if verdicts.iter().all(|v| *v == Verdict::Held) {
        ClaimOutcome::Held(detail)
    } else if verdicts.contains(&Verdict::DidNotHold) {
        ClaimOutcome::Failed(detail)
    } else {
        ClaimOutcome::Inconclusive(detail)
    }
}

/// Checks `claim` on `evidence`. A claim over several rows holds when it holds at every row, fails when it
/// fails at one, and is inconclusive otherwise; `best` compares `a` with every other column that has a value;
/// `decreasing` asks "x ≥ next x" of each pair of neighbouring rows.
pub fn check_claim(table: &PaperTable, claim: &Claim, evidence: &Evidence) -> ClaimOutcome {
    match claim.kind {
        ClaimKind::Greater => {
            let Some(b) = claim.b else {
                return ClaimOutcome::NotAvailable(format!("claim `{}` names no `b`", claim.text));
            };
            let mut parts = Vec::new();
            let mut verdicts = Vec::new();
            for l in claim.row_labels() {
                let Some(c) = Comparison::of(evidence, claim.a, b, &l) else {
                    return ClaimOutcome::NotAvailable(format!(
                        "no value for {} or {b} at {l}",
                        claim.a
                    ));
                };
                verdicts.push(c.verdict(true));
                parts.push(format!("{l}: {}", c.describe()));
            }
            combine(&verdicts, parts.join("; "))
        }
        ClaimKind::Best => {
            let mut parts = Vec::new();
            let mut verdicts = Vec::new();
            for l in claim.row_labels() {
                let others: Vec<(&str, Comparison)> = table
                    .columns
                    .iter()
                    .filter(|c| c.algorithm != claim.a)
                    .filter_map(|c| {
                        Comparison::of(evidence, claim.a, c.algorithm, &l)
                            .map(|x| (c.name.as_str(), x))
                    })
                    .collect();
                if others.is_empty() {
                    return ClaimOutcome::NotAvailable(
                        if scores(evidence, claim.a, &l).is_none() {
                            format!("no value for {} at {l}", claim.a)
                        } else {
                            format!("no other method has a value at {l}")
                        },
                    );
                }
                verdicts.extend(others.iter().map(|(_, c)| c.verdict(true)));
                // Shown: the strongest competitor (highest mean).
                let (best_name, best) = others
                    .iter()
                    .max_by(|p, q| p.1.y.total_cmp(&q.1.y))
                    .expect("others is not empty");
                parts.push(format!(
                    "{l}: vs best other {best_name}: {} (of {} available)",
                    best.describe(),
                    others.len()
                ));
            }
            combine(&verdicts, parts.join("; "))
        }
        ClaimKind::Decreasing => {
            let mut rows = Vec::new();
            for r in &table.rows {
                let Some(xs) = scores(evidence, claim.a, &r.label) else {
                    return ClaimOutcome::NotAvailable(format!(
                        "no value for {} at {}",
                        claim.a, r.label
                    ));
                };
                rows.push((r.label.as_str(), xs));
            }
            let mut verdicts = Vec::new();
            let mut intervals = Vec::new();
            for w in rows.windows(2) {
                // "x at this row ≥ x at the next".
                let c = Comparison::between(evidence, &w[0].1, &w[1].1);
                verdicts.push(c.verdict(false));
                if let (Some(_), Some(ci)) = (c.seeds, c.ci) {
                    intervals.push(format!(
                        "{}−{} [{:.2}, {:.2}]",
                        w[0].0, w[1].0, ci.lo, ci.hi
                    ));
                }
            }
            let means: Vec<String> = rows
                .iter()
                .map(|(_, xs)| format!("{:.2}", stats::mean(xs).unwrap_or(f64::NAN)))
                .collect();
            let mut detail = means.join(" → ");
            if matches!(evidence, Evidence::Seeds { .. }) {
                if intervals.is_empty() {
                    detail.push_str(" (too few seeds for intervals)");
                } else {
                    let _ = write!(detail, "; Δ 95% CIs {}", intervals.join(", "));
                }
            }
            combine(&verdicts, detail)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::paper::{PaperColumn, PaperRow};

    fn table() -> PaperTable {
        let col = |n: &str| PaperColumn {
            name: n.to_uppercase(),
            algorithm: Method::parse(n).unwrap(),
        };
        let row = |l: &str| PaperRow {
            label: l.into(),
            env: l.to_lowercase(),
            mean: vec![0.0; 3],
            std: vec![0.0; 3],
        };
        PaperTable {
            table: 1,
            title: "t".into(),
            row_header: "env".into(),
            columns: vec![col("sac"), col("ddpg"), col("vpg")],
            rows: vec![row("A"), row("B")],
            claims: vec![],
        }
    }

    fn claim(kind: ClaimKind, b: Option<&str>, rows: &[&str]) -> Claim {
        Claim {
            text: "c".into(),
            kind,
            a: Method::parse("sac").unwrap(),
            b: b.map(|b| Method::parse(b).unwrap()),
            row: None,
            rows: rows.iter().map(|r| r.to_string()).collect(),
        }
    }

    /// Checks `c` on seeds given per (algorithm, row label).
    fn on_seeds(c: &Claim, data: &[(&str, &str, &[f64])]) -> ClaimOutcome {
        let finals = |a: Method, l: &str| {
            data.iter()
                .find(|(da, dl, _)| a.id() == *da && *dl == l)
                .map(|d| d.2.to_vec())
        };
        check_claim(
            &table(),
            c,
            &Evidence::Seeds {
                finals: &finals,
                bootstrap: Bootstrap::default(),
            },
        )
    }

    #[test]
    fn greater_is_held_did_not_hold_or_inconclusive_by_the_interval_of_the_difference() {
        let c = claim(ClaimKind::Greater, Some("ddpg"), &["A", "B"]);
        let high: &[f64] = &[90.0, 92.0, 95.0, 91.0, 93.0];
        let low: &[f64] = &[10.0, 12.0, 8.0, 11.0, 9.0];
        let noisy: &[f64] = &[0.0, 100.0, 5.0, 95.0, 50.0];
        let o = on_seeds(
            &c,
            &[
                ("sac", "A", high),
                ("ddpg", "A", low),
                ("sac", "B", high),
                ("ddpg", "B", low),
            ],
        );
        assert!(o.held(), "{o:?}");
        assert!(
            o.detail().contains("Δ 95% CI") && o.detail().contains("P(X>Y) 1.00"),
            "{o:?}"
        );
        // Failing at one row fails the claim, whatever the other rows say.
        let o = on_seeds(
            &c,
            &[
                ("sac", "A", high),
                ("ddpg", "A", low),
                ("sac", "B", low),
                ("ddpg", "B", high),
            ],
        );
        assert!(matches!(o, ClaimOutcome::Failed(_)), "{o:?}");
        // An interval that holds 0 at one row, held at the other: inconclusive.
        let o = on_seeds(
            &c,
            &[
                ("sac", "A", high),
                ("ddpg", "A", low),
                ("sac", "B", noisy),
                ("ddpg", "B", noisy),
            ],
        );
        assert!(matches!(o, ClaimOutcome::Inconclusive(_)), "{o:?}");
        // One seed: no interval, so inconclusive even when the means are far apart.
        let o = on_seeds(
            &c,
            &[
                ("sac", "A", &[99.0]),
                ("ddpg", "A", &[0.0]),
                ("sac", "B", high),
                ("ddpg", "B", low),
            ],
        );
        assert!(matches!(o, ClaimOutcome::Inconclusive(_)), "{o:?}");
        assert!(o.detail().contains("1 vs 1 seed(s): no interval"), "{o:?}");
        // A missing cell.
        let o = on_seeds(
            &c,
            &[("sac", "A", high), ("ddpg", "A", low), ("sac", "B", high)],
        );
        assert!(matches!(o, ClaimOutcome::NotAvailable(_)), "{o:?}");
    }

    #[test]
    fn best_needs_every_other_column_beaten_and_decreasing_allows_ties() {
        let high: &[f64] = &[90.0, 92.0, 95.0];
        let mid: &[f64] = &[50.0, 52.0, 48.0];
        let c = claim(ClaimKind::Best, None, &["A"]);
        assert!(
            on_seeds(
                &c,
                &[("sac", "A", high), ("ddpg", "A", mid), ("vpg", "A", mid)]
            )
            .held()
        );
        let o = on_seeds(
            &c,
            &[("sac", "A", mid), ("ddpg", "A", mid), ("vpg", "A", high)],
        );
        assert!(matches!(o, ClaimOutcome::Failed(_)), "{o:?}");
        assert!(o.detail().contains("best other VPG"), "{o:?}");
        let d = claim(ClaimKind::Decreasing, None, &[]);
        assert!(on_seeds(&d, &[("sac", "A", high), ("sac", "B", mid)]).held());
        // Equal constants: the interval is [0, 0], which "x ≥ next" allows.
        assert!(on_seeds(&d, &[("sac", "A", &[0.0, 0.0]), ("sac", "B", &[0.0, 0.0])]).held());
        let o = on_seeds(&d, &[("sac", "A", mid), ("sac", "B", high)]);
        assert!(matches!(o, ClaimOutcome::Failed(_)), "{o:?}");
        // On means, as the paper's own numbers are checked: a tie of "X > Y" decides nothing.
        let means = |_: Method, _: &str| Some(1.0);
        let g = claim(ClaimKind::Greater, Some("ddpg"), &["A"]);
        let o = check_claim(&table(), &g, &Evidence::Means(&means));
        assert!(matches!(o, ClaimOutcome::Inconclusive(_)), "{o:?}");
    }
}
