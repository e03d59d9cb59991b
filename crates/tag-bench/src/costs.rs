//! What each preset costs, from one source: its committed run (`docs/results/<preset>/`, each finished cell's own
//! wall time) and, for the cells that run lacks, the estimate of [`crate::estimate`] (every committed run's rates).
//! `cargo xtask render-docs` writes the table into `docs/results/preset-costs.json` (which `--help` reads), the
//! README and `docs/reproduction.md`; `cargo xtask render-docs --check`, run by the tests, fails when any of them is
//! not what the committed runs give today.
//!
//! A wall time on 2 cores is core-hours / 2: the runner keeps both cores busy with one cell each, so a measured run
//! comes close (the committed `standard` run: 0.61 core-hours, 18 min 12 s) but a machine shared with other work
//! takes longer.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{BenchError, Result};
use crate::estimate::dry_run;
use crate::plan::ReproduceOptions;

/// The presets every spec defines, in order, each with what it is for.
pub const PRESETS: [(&str, &str); 5] = [
    ("smoke", "plumbing only (the tests)"),
    (
        "ci",
        "CI's regression: every learner ± TAG at L = 10, 30, Table II, 4 epochs of delayed Hopper",
    ),
    (
        "quick",
        "every available cell, a first look (one seed: no intervals)",
    ),
    (
        "standard",
        "the default: every available cell, 3 seeds, so that every claim gets an interval; Table IV is quick's",
    ),
    (
        "paper",
        "the paper's protocol: 5 seeds, 100 epochs (Table IV 200)",
    ),
];

/// The cost of one part of a preset's grid: the sparse-reach tables (I–III) or delayed MuJoCo (Table IV).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PartCost {
    /// Distinct cells.
    pub cells: usize,
    /// Of them, finished in the committed run.
    pub measured_cells: usize,
    /// Their summed wall times, in core-hours.
    pub measured_core_hours: f64,
    /// The estimate for the others, in core-hours (those without an estimate count 0: `unestimated`).
    pub estimated_core_hours: f64,
    /// Cells neither measured nor estimated.
    pub unestimated: usize,
}

impl PartCost {
    /// Measured and estimated core-hours together.
    pub fn core_hours(&self) -> f64 {
        self.measured_core_hours + self.estimated_core_hours
    }
}

/// One preset's cost.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PresetCost {
    /// Its name.
    pub preset: String,
    /// Tables I–III.
    pub sparse_reach: PartCost,
    /// Table IV.
    pub mujoco: PartCost,
}

/// Every preset's cost, from the committed runs under `root`.
pub fn preset_costs(root: &Path) -> Result<Vec<PresetCost>> {
    PRESETS
        .iter()
        .map(|(preset, _)| {
            let part = |tables: &[u32]| -> Result<PartCost> {
                let out = root.join("docs/results").join(preset);
                let d = dry_run(&ReproduceOptions::new(root, out, tables, preset))?;
                let measured: Vec<f64> = d.cells.iter().filter_map(|c| c.measured_s).collect();
                let others = d.cells.iter().filter(|c| c.measured_s.is_none());
                let (mut est, mut unestimated) = (0.0, 0);
                for c in others {
                    match c.estimate_s {
                        Some(s) => est += s,
                        None => unestimated += 1,
                    }
                }
                Ok(PartCost {
                    cells: d.cells.len(),
                    measured_cells: measured.len(),
                    measured_core_hours: round3(measured.iter().fold(0.0, |a, b| a + b) / 3600.0),
                    estimated_core_hours: round3(est / 3600.0),
                    unestimated,
                })
            };
            Ok(PresetCost {
                preset: preset.to_string(),
                sparse_reach: part(&[1, 2, 3])?,
                mujoco: part(&[4])?,
            })
        })
        .collect()
}

/// Core-hours to 3 decimals (and +0, never −0): the file and the docs carry no digits that a rerun of the same
/// cells would change.
fn round3(h: f64) -> f64 {
    (h * 1000.0).round() / 1000.0 + 0.0
}

/// Core-hours as the docs and the figures give them (two significant figures, whole hours from 10 up).
pub fn hours(h: f64) -> String {
    if h < 0.005 {
        "< 0.01".into()
    } else if h < 0.1 {
        format!("{h:.2}")
    } else if h < 10.0 {
        format!("{h:.1}")
    } else {
        format!("{h:.0}")
    }
}

/// A wall time on 2 cores (core-hours / 2) as the docs give it.
pub fn wall_on_2_cores(core_hours: f64) -> String {
    let s = core_hours * 3600.0 / 2.0;
    if s < 60.0 {
        "seconds".into()
    } else if s < 3600.0 {
        format!("≈ {:.0} min", s / 60.0)
    } else if s < 36_000.0 {
        format!("≈ {:.1} h", s / 3600.0)
    } else {
        format!("≈ {:.0} h", s / 3600.0)
    }
}

/// Where a part's core-hours come from: "(measured)", "(estimated)", "(60 cells measured, 15 estimated)", and
/// the cells that have neither.
fn how(p: &PartCost) -> String {
    let how = match (p.measured_cells, p.cells - p.measured_cells) {
        (_, 0) => "measured".to_string(),
        (0, _) => "estimated".to_string(),
        (m, e) => format!("{m} cells measured, {e} estimated"),
    };
    let missing = if p.unestimated > 0 {
        format!(", {} cells without an estimate", p.unestimated)
    } else {
        String::new()
    };
    format!("({how}{missing})")
}

/// One part's cost in words: "0.61 (measured)", "295 (estimated)".
fn part_words(p: &PartCost) -> String {
    format!("{} {}", hours(p.core_hours()), how(p))
}

/// The `--help` line of a preset's cost.
pub fn help_line(c: &PresetCost) -> String {
    let part = |name: &str, p: &PartCost| {
        format!(
            "{name} {} core-hours {}, {} on 2 cores",
            hours(p.core_hours()),
            how(p),
            wall_on_2_cores(p.core_hours())
        )
    };
    let mut s = part("Tables I-III", &c.sparse_reach);
    if c.mujoco.cells > 0 {
        s.push_str("; ");
        s.push_str(&part("Table IV", &c.mujoco));
    }
    s
}

/// The Markdown table of the presets' costs (the README's and `docs/reproduction.md`'s).
pub fn markdown(costs: &[PresetCost]) -> String {
    let mut s = String::from(
        "| preset | what | cells (Tables I–III + IV) | core-hours, Tables I–III | on 2 cores | core-hours, Table IV | \
         on 2 cores |\n|---|---|---|---|---|---|---|\n",
    );
    for c in costs {
        let what = PRESETS
            .iter()
            .find(|(p, _)| *p == c.preset)
            .map_or("", |(_, w)| *w);
        s.push_str(&format!(
            "| `{}` | {what} | {} + {} | {} | {} | {} | {} |\n",
            c.preset,
            c.sparse_reach.cells,
            c.mujoco.cells,
            part_words(&c.sparse_reach),
            wall_on_2_cores(c.sparse_reach.core_hours()),
            part_words(&c.mujoco),
            wall_on_2_cores(c.mujoco.core_hours()),
        ));
    }
    s
}

/// The committed costs file, relative to the workspace.
pub const COSTS_FILE: &str = "docs/results/preset-costs.json";

/// The costs file's contents for `costs`.
pub fn costs_json(costs: &[PresetCost]) -> Result<String> {
    serde_json::to_string_pretty(costs)
        .map(|s| s + "\n")
        .map_err(|source| BenchError::Json {
            what: COSTS_FILE.into(),
            source,
        })
}

/// The committed costs (`docs/results/preset-costs.json` under `root`), `None` when absent or unreadable: a reader
/// of `--help` gets the presets without their costs rather than an error.
pub fn committed_costs(root: &Path) -> Option<Vec<PresetCost>> {
    serde_json::from_str(&std::fs::read_to_string(root.join(COSTS_FILE)).ok()?).ok()
}

/// The markers around a generated block in a Markdown file.
pub const BEGIN: &str =
    "<!-- preset-costs: made by `cargo xtask render-docs`; edit there, not here -->";
/// The block's end.
pub const END: &str = "<!-- /preset-costs -->";

/// `text` with the block between [`BEGIN`] and [`END`] replaced by `block`; an error naming `what` when the markers
/// are missing.
pub fn replace_block(text: &str, block: &str, what: &str) -> Result<String> {
    let (Some(a), Some(b)) = (text.find(BEGIN), text.find(END)) else {
        return Err(BenchError::Invalid {
            file: what.into(),
            message: format!(
                "no generated block: put the lines `{BEGIN}` and `{END}` where the preset costs go"
            ),
        });
    };
    if b < a {
        return Err(BenchError::Invalid {
            file: what.into(),
            message: format!("`{END}` comes before `{BEGIN}`; put the begin marker first"),
        });
    }
    Ok(format!("{}{BEGIN}\n{block}{}", &text[..a], &text[b..]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn costs_read_as_the_docs_give_them() {
        assert_eq!(hours(0.0), "< 0.01");
        assert_eq!(hours(0.051), "0.05");
        assert_eq!(hours(5.815), "5.8");
        assert_eq!(hours(295.2), "295");
        assert_eq!(wall_on_2_cores(0.01), "seconds");
        assert_eq!(wall_on_2_cores(0.61), "≈ 18 min");
        assert_eq!(wall_on_2_cores(5.8), "≈ 2.9 h");
        assert_eq!(wall_on_2_cores(295.0), "≈ 148 h");
        assert_eq!(round3(-0.0).to_bits(), 0.0f64.to_bits());
    }

    #[test]
    fn a_block_is_replaced_between_its_markers_and_missing_markers_say_what_to_add() {
        let text = format!("a\n{BEGIN}\nold\n{END}\nb\n");
        assert_eq!(
            replace_block(&text, "new\n", "x.md").unwrap(),
            format!("a\n{BEGIN}\nnew\n{END}\nb\n")
        );
        let e = replace_block("a\n", "new\n", "x.md")
            .unwrap_err()
            .to_string();
        assert!(e.contains("x.md") && e.contains("put the lines"), "{e}");
    }
}
