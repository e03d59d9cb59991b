//! The paper's appendix guidelines on delayed MuJoCo: how many demonstrations (Appendix A, with Appendix B's
//! local GP once the exact one is too slow) and how large T_gp (Appendix C), each a table of measurements and
//! a rule that reads the choice off it. The tables are committed (`data/guidelines/<env>-*.json`, rendered in
//! `docs/guidelines.md`), and the `guidelines` reading (`data/readings/guidelines.toml`) holds what the rules
//! chose; a test re-derives the choice from the committed tables.
//!
//! The measurements need MuJoCo (`--features mujoco`); the tables and the rules do not.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use tag_policy::guidelines::TgpRow;

use crate::error::{BenchError, Result, io_err};

/// How a row's demonstration pairs were taken from the committed expert on the delayed env.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Way {
    /// The paper's fixed budget of pairs (1000) spread over m episodes: the first 1000/m steps of each
    /// (`Demonstrations::record_spread`), so more episodes cover more starts but less of each episode.
    Spread,
    /// m whole episodes (m × 1000 pairs): Appendix A's "m demonstration trajectories" as written.
    Whole,
}

impl Way {
    /// The name in tables and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Way::Spread => "spread",
            Way::Whole => "whole",
        }
    }
}

/// One row of the Appendix A table: a teacher fitted on one demonstration set, measured.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DemoRow {
    /// How the pairs were taken.
    pub way: Way,
    /// Expert episodes asked for (m).
    pub m: usize,
    /// Episodes the pairs came from (more than m when an episode ended early).
    pub episodes: usize,
    /// State–action pairs.
    pub pairs: usize,
    /// The teacher is the local GP (`tag_gp::LocalGp`) rather than the exact one.
    pub local: bool,
    /// Share of the random hybrid's steps that took the teacher's action (Appendix A's guided ratio).
    pub guided_ratio: f64,
    /// Share of the random hybrid's asked states (ξ < β) with σ²(s) < T_gp.
    pub confident_asked: f64,
    /// Share of held-out expert states with σ²(s) < T_gp.
    pub confident_held_out: f64,
    /// Seconds to fit the teacher (one thread).
    pub fit_s: f64,
    /// Mean microseconds of one advice (f(s) and σ²(s)) on the held-out expert states.
    pub advice_us: f64,
}

/// The Appendix A table of one robot, with the settings it was measured at.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetSizeTable {
    /// The env (`delayed-hopper`, …).
    pub env: String,
    /// β of the hybrid (eq. 16).
    pub beta: f64,
    /// T_gp of the hybrid (the paper's 0.0025).
    pub t_gp: f64,
    /// δ of eq. 15.
    pub delta: f64,
    /// The guided-ratio threshold (the paper: "such as 20 %").
    pub threshold: f64,
    /// Env steps of the random hybrid per row (TAG-SAC's 10 000 warm-up steps).
    pub steps: usize,
    /// Held-out expert episodes (seeds [`HELD_OUT_SEED`] + i) the confident share and advice time are read on.
    pub held_out_episodes: usize,
    /// The most pairs an exact GP teacher is fitted on; larger sets get the local GP.
    pub max_exact_pairs: usize,
    /// The command, commit and machine that made the table.
    pub provenance: String,
    /// The rows, in the order measured.
    pub rows: Vec<DemoRow>,
}

/// Reset seed of the first held-out expert episode: far from the demonstrations' (10⁶ + i), the test
/// episodes' (10⁹ + 1000 · seed + i) and the train seeds.
pub const HELD_OUT_SEED: u64 = 2_000_000_000;

impl DatasetSizeTable {
    /// The rule that picks the demonstrations, Appendix A applied mechanically: the first row, in order of
    /// pairs (fewest first; at equal pairs `spread` before `whole`, then fewer episodes), whose guided ratio
    /// reaches the threshold. When none does, the row with the highest guided ratio (ties: fewer pairs):
    /// the teacher that comes nearest to the paper's criterion within the cap. `None` for an empty table.
    pub fn chosen(&self) -> Option<&DemoRow> {
        let mut order: Vec<&DemoRow> = self.rows.iter().collect();
        order.sort_by_key(|r| (r.pairs, r.way, r.m));
        order
            .iter()
            .find(|r| r.guided_ratio >= self.threshold)
            .or_else(|| {
                order.iter().rev().max_by(|a, b| {
                    a.guided_ratio
                        .partial_cmp(&b.guided_ratio)
                        .unwrap_or(std::cmp::Ordering::Equal)
                })
            })
            .copied()
    }

    /// Whether any row reached the threshold.
    pub fn reached(&self) -> bool {
        self.rows.iter().any(|r| r.guided_ratio >= self.threshold)
    }

    /// The table as Markdown (the rule's choice marked).
    pub fn markdown(&self) -> String {
        let chosen = self.chosen();
        let mut s = format!(
            "({}; β = {}, T_gp = {}, δ = {}, {} random-hybrid steps per row, threshold {:.0} %, held-out: {} \
             expert episodes; exact GP up to {} pairs, the local GP above)\n\n",
            self.env,
            self.beta,
            self.t_gp,
            self.delta,
            self.steps,
            100.0 * self.threshold,
            self.held_out_episodes,
            self.max_exact_pairs
        );
        s.push_str(
            "| way | m | episodes | pairs | GP | guided ratio | σ² < T_gp, asked states | σ² < T_gp, held-out expert | fit | advice |\n\
             |---|---|---|---|---|---|---|---|---|---|\n",
        );
        for r in &self.rows {
            let mark = if chosen == Some(r) {
                " **(chosen)**"
            } else {
                ""
            };
            s.push_str(&format!(
                "| {}{mark} | {} | {} | {} | {} | {:.2} % | {:.2} % | {:.1} % | {:.0} s | {:.0} µs |\n",
                r.way.name(),
                r.m,
                r.episodes,
                r.pairs,
                if r.local { "local" } else { "exact" },
                100.0 * r.guided_ratio,
                100.0 * r.confident_asked,
                100.0 * r.confident_held_out,
                r.fit_s,
                r.advice_us
            ));
        }
        match chosen {
            Some(r) if self.reached() => s.push_str(&format!(
                "\nchosen: {} m = {} ({} pairs), the fewest pairs reaching {:.0} %\n",
                r.way.name(),
                r.m,
                r.pairs,
                100.0 * self.threshold
            )),
            Some(r) => s.push_str(&format!(
                "\nno row reached {:.0} %; chosen: {} m = {} ({} pairs), the highest guided ratio ({:.2} %)\n",
                100.0 * self.threshold,
                r.way.name(),
                r.m,
                r.pairs,
                100.0 * r.guided_ratio
            )),
            None => s.push_str("\nno rows\n"),
        }
        s
    }
}

/// The Appendix C table of one robot: the chosen teacher rolls out a held-out expert episode on noisy inputs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TgpTable {
    /// The env.
    pub env: String,
    /// The Appendix A row whose teacher rolls out.
    pub way: Way,
    /// Its m.
    pub m: usize,
    /// Its pairs.
    pub pairs: usize,
    /// Its teacher is the local GP.
    pub local: bool,
    /// A rollout succeeds with at least this fraction of the reference's return and its ending.
    pub return_fraction: f64,
    /// The reference's return (the expert on [`HELD_OUT_SEED`]).
    pub reference_return: f64,
    /// The noise is η times the demonstrations' per-dimension state std.
    pub rows: Vec<TgpRow>,
    /// The random hybrid's guided ratio (Appendix A's measure) at the chosen T_gp, `None` without a choice.
    pub guided_ratio_at_chosen: Option<f64>,
    /// The advice's error on the held-out expert states (Appendix A's): the mean |f(s)ᵢ − aᵢ| over states and
    /// action components, in action units (the box is [−1, 1]).
    pub action_error_held_out: f64,
    /// The same over the held-out states with σ²(s) below the chosen T_gp (where the teacher would act), and
    /// their share; `None` without a choice or without such states.
    pub action_error_confident: Option<f64>,
    /// The share of held-out expert states with σ²(s) below the chosen T_gp.
    pub confident_held_out_at_chosen: Option<f64>,
    /// The command, commit and machine.
    pub provenance: String,
}

impl TgpTable {
    /// Appendix C's bound: the mean σ² at the first noise level at which the teacher no longer reproduces
    /// the reference (`tag_policy::guidelines::t_gp_upper_bound`).
    pub fn bound(&self) -> Option<f64> {
        tag_policy::guidelines::t_gp_upper_bound(&self.rows)
    }

    /// The rule that picks T_gp: the mean σ² at the largest noise level at which the teacher still reproduced
    /// the reference, the largest confidence level at which it was seen to roll the demonstration out
    /// ("T_gp should not exceed the given noise level"; "generally, T_gp should be set relatively small").
    /// `None` when it failed already without noise: Appendix C then gives no T_gp.
    pub fn chosen(&self) -> Option<f64> {
        self.rows
            .iter()
            .take_while(|r| r.success)
            .last()
            .map(|r| r.mean_sigma2)
    }

    /// The table as Markdown.
    pub fn markdown(&self) -> String {
        let mut s = format!(
            "({}; the teacher of {} m = {} ({} pairs, {} GP) rolls out the expert's held-out episode (seed {}, \
             return {:.1}) on s + η · std ⊙ N(0, I), std the demonstrations' per-dimension state std; success: \
             ends as the expert did with ≥ {:.0} % of its return)\n\n",
            self.env,
            self.way.name(),
            self.m,
            self.pairs,
            if self.local { "local" } else { "exact" },
            HELD_OUT_SEED,
            self.reference_return,
            100.0 * self.return_fraction
        );
        s.push_str("| η | success | return | mean σ² | max σ² |\n|---|---|---|---|---|\n");
        for r in &self.rows {
            s.push_str(&format!(
                "| {:.3} | {} | {:.1} | {:.3e} | {:.3e} |\n",
                r.noise, r.success, r.episode_return, r.mean_sigma2, r.max_sigma2
            ));
        }
        s.push('\n');
        match self.bound() {
            Some(b) => s.push_str(&format!("bound (mean σ² at the first failure): {b:.3e}; ")),
            None => s.push_str("no failure up to the largest η: no bound; "),
        }
        match (self.chosen(), self.guided_ratio_at_chosen) {
            (Some(t), Some(g)) => s.push_str(&format!(
                "chosen T_gp (mean σ² at the last success): {t:.3e}; the random hybrid at it: {:.2} % guided\n",
                100.0 * g
            )),
            (Some(t), None) => s.push_str(&format!("chosen T_gp: {t:.3e}\n")),
            (None, _) => s.push_str("the teacher failed without noise: no T_gp from Appendix C\n"),
        }
        s.push_str(&format!(
            "\nadvice error on the held-out expert states (mean |f(s) − a| per action component): {:.3}",
            self.action_error_held_out
        ));
        match (
            self.action_error_confident,
            self.confident_held_out_at_chosen,
        ) {
            (Some(e), Some(c)) => s.push_str(&format!(
                "; on the {:.1} % of them with σ² below the chosen T_gp: {e:.3}\n",
                100.0 * c
            )),
            (None, Some(_)) => s.push_str("; none of them has σ² below the chosen T_gp\n"),
            _ => s.push('\n'),
        }
        s
    }
}

/// Where the committed tables of `env` live: `<root>/data/guidelines/<env>-dataset-size.json` and
/// `…-t-gp.json`.
pub fn table_path(root: &Path, env: &str, which: &str) -> PathBuf {
    root.join("data/guidelines")
        .join(format!("{env}-{which}.json"))
}

/// Writes `table` as pretty JSON, atomically (a killed measurement leaves the last whole table).
pub fn save<T: Serialize>(table: &T, path: &Path) -> Result<()> {
    let text = serde_json::to_string_pretty(table).map_err(|source| BenchError::Json {
        what: path.display().to_string(),
        source,
    })?;
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    }
    tag_io::write_atomic(path, format!("{text}\n").as_bytes()).map_err(io_err(path))
}

/// Reads a table written by [`save`].
pub fn load<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T> {
    let text = crate::error::read_to_string(path)?;
    serde_json::from_str(&text).map_err(|source| BenchError::Json {
        what: path.display().to_string(),
        source,
    })
}

#[cfg(feature = "mujoco")]
pub use measure::{DatasetSizeOptions, TgpOptions, dataset_size, demos_of, t_gp};

#[cfg(feature = "mujoco")]
mod measure;

#[cfg(test)]
mod tests {
    use super::*;

    fn row(way: Way, m: usize, pairs: usize, guided_ratio: f64) -> DemoRow {
        DemoRow {
            way,
            m,
            episodes: m,
            pairs,
            local: pairs > 1000,
            guided_ratio,
            confident_asked: 2.0 * guided_ratio,
            confident_held_out: 0.5,
            fit_s: 1.0,
            advice_us: 10.0,
        }
    }

    fn table(rows: Vec<DemoRow>) -> DatasetSizeTable {
        DatasetSizeTable {
            env: "delayed-hopper".into(),
            beta: 0.5,
            t_gp: 0.0025,
            delta: 0.1,
            threshold: 0.2,
            steps: 10_000,
            held_out_episodes: 5,
            max_exact_pairs: 1000,
            provenance: "test".into(),
            rows,
        }
    }

    /// Appendix A's rule: the fewest pairs that reach the threshold (spread before whole at equal pairs, in
    /// whatever order the rows were measured); else the highest ratio, ties to fewer pairs.
    #[test]
    fn the_dataset_rule_takes_the_fewest_pairs_reaching_the_threshold() {
        let t = table(vec![
            row(Way::Whole, 5, 5000, 0.25),
            row(Way::Spread, 20, 1000, 0.21),
            row(Way::Spread, 1, 1000, 0.02),
            row(Way::Whole, 2, 2000, 0.30),
        ]);
        let c = t.chosen().unwrap();
        assert_eq!((c.way, c.m), (Way::Spread, 20));
        assert!(t.reached());
        assert!(t.markdown().contains("| spread **(chosen)** | 20 |"));

        let t = table(vec![
            row(Way::Spread, 1, 1000, 0.02),
            row(Way::Whole, 10, 10_000, 0.09),
            row(Way::Whole, 50, 50_000, 0.09),
            row(Way::Spread, 50, 1000, 0.05),
        ]);
        let c = t.chosen().unwrap();
        assert_eq!(
            (c.way, c.m),
            (Way::Whole, 10),
            "highest ratio, ties to fewer pairs"
        );
        assert!(!t.reached());
        assert!(t.markdown().contains("no row reached 20 %"));
        assert!(table(vec![]).chosen().is_none());
    }

    fn tgp(successes: &[bool]) -> TgpTable {
        TgpTable {
            env: "delayed-hopper".into(),
            way: Way::Spread,
            m: 1,
            pairs: 1000,
            local: false,
            return_fraction: 0.9,
            reference_return: 3000.0,
            rows: successes
                .iter()
                .enumerate()
                .map(|(i, &success)| TgpRow {
                    noise: 0.1 * i as f64,
                    success,
                    episode_return: 100.0,
                    mean_sigma2: 0.001 * (i + 1) as f64,
                    max_sigma2: 0.01,
                })
                .collect(),
            guided_ratio_at_chosen: None,
            action_error_held_out: 0.5,
            action_error_confident: None,
            confident_held_out_at_chosen: None,
            provenance: "test".into(),
        }
    }

    /// Appendix C's rule: the mean σ² at the last success before the first failure; the bound at the failure.
    #[test]
    fn the_t_gp_rule_takes_the_last_success() {
        let t = tgp(&[true, true, false]);
        assert_eq!(t.chosen(), Some(0.002));
        assert_eq!(t.bound(), Some(0.003));
        let t = tgp(&[true, true, true]);
        assert_eq!((t.chosen(), t.bound()), (Some(0.003), None));
        let t = tgp(&[false]);
        assert_eq!((t.chosen(), t.bound()), (None, Some(0.001)));
        assert!(t.markdown().contains("no T_gp from Appendix C"));
    }
}
