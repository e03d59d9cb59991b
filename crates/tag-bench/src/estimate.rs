//! What a run would do, without running it: each cell of the grid reusable, to run, or not runnable in this
//! build, and the cells' cost estimated from the committed runs' own wall times (`docs/results/*/cells/`).
//!
//! The estimate is seconds per env step of the most alike committed cells (same method, env and size; else
//! same method and env; else same env; else all), their median, times the cell's env steps. Committed runs
//! come from the CPUs they ran on (docs/performance.md says which), so it is a guide to within tens of per cent,
//! not a promise.

use std::collections::BTreeMap;
use std::path::Path;

use crate::cell::{Cached, cached};
use crate::cell_env::runnable;
use crate::error::Result;
use crate::grid::Cell;
use crate::reproduce::{Plan, ReproduceOptions};

/// Where one cell of a dry run stands.
#[derive(Clone, Debug, PartialEq)]
pub enum DryStatus {
    /// Finished in the results directory and its files check out: reused, not run.
    Reusable,
    /// Would run (absent, unfinished, or on disk but not trusted).
    ToRun,
    /// This build cannot run it (a MuJoCo cell without the `mujoco` feature): why.
    Unavailable(String),
}

/// One cell of a dry run.
#[derive(Clone, Debug)]
pub struct DryCell {
    /// The cell.
    pub cell: Cell,
    /// Reusable, to run or unavailable.
    pub status: DryStatus,
    /// Estimated seconds of one core to run it; `None` when no committed cell is alike enough.
    pub estimate_s: Option<f64>,
}

/// A run's grid as it stands on disk.
#[derive(Clone, Debug)]
pub struct DryRun {
    /// Every distinct cell, in table order.
    pub cells: Vec<DryCell>,
    /// Committed cells the estimates are drawn from.
    pub committed_cells: usize,
}

impl DryRun {
    /// Cells with `status`.
    pub fn count(&self, status: &DryStatus) -> usize {
        self.cells.iter().filter(|c| &c.status == status).count()
    }

    /// Estimated core-hours of the cells to run (those without an estimate count 0).
    pub fn core_hours_to_run(&self) -> f64 {
        self.cells
            .iter()
            .filter(|c| c.status == DryStatus::ToRun)
            .filter_map(|c| c.estimate_s)
            .fold(0.0, |a, b| a + b)
            / 3600.0
    }

    /// Cells to run that have no estimate.
    pub fn unestimated(&self) -> usize {
        self.cells
            .iter()
            .filter(|c| c.status == DryStatus::ToRun && c.estimate_s.is_none())
            .count()
    }
}

/// Expands the grid of `opts`, checks each cell against `opts.out`, and estimates each cell's cost. Reads, writes
/// nothing, takes no lock.
pub fn dry_run(opts: &ReproduceOptions) -> Result<DryRun> {
    let plan = Plan::load(opts)?;
    let rates = Rates::committed(&opts.root);
    let cells = plan
        .cells()
        .into_iter()
        .map(|cell| {
            // The runner's order: a finished cell is reused whatever this build can run.
            let status = match (cached(&opts.out, &cell), runnable(&cell.config)) {
                (Cached::Finished(_), _) => DryStatus::Reusable,
                (_, Err(e)) => DryStatus::Unavailable(e.to_string()),
                (Cached::Absent | Cached::Stale(_), Ok(())) => DryStatus::ToRun,
            };
            let estimate_s = rates.estimate(&cell);
            DryCell {
                cell,
                status,
                estimate_s,
            }
        })
        .collect();
    Ok(DryRun {
        cells,
        committed_cells: rates.cells,
    })
}

/// Seconds per env step of the committed cells, by how alike they are.
struct Rates {
    by_method_env_size: BTreeMap<(String, String, u32), Vec<f64>>,
    by_method_env: BTreeMap<(String, String), Vec<f64>>,
    by_env: BTreeMap<String, Vec<f64>>,
    all: Vec<f64>,
    cells: usize,
}

impl Rates {
    /// Every `docs/results/*/cells/*/summary.json` under `root` that gives a wall time and env steps. A summary
    /// of an older version is read as JSON, field by field, so that it still counts.
    fn committed(root: &Path) -> Self {
        let mut r = Rates {
            by_method_env_size: BTreeMap::new(),
            by_method_env: BTreeMap::new(),
            by_env: BTreeMap::new(),
            all: Vec::new(),
            cells: 0,
        };
        let Ok(runs) = std::fs::read_dir(root.join("docs/results")) else {
            return r;
        };
        for run in runs.flatten() {
            let Ok(cells) = std::fs::read_dir(run.path().join("cells")) else {
                continue;
            };
            for cell in cells.flatten() {
                let Ok(text) = std::fs::read_to_string(cell.path().join("summary.json")) else {
                    continue;
                };
                let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) else {
                    continue;
                };
                let (Some(wall), Some(steps)) =
                    (v["wall_time_s"].as_f64(), v["env_steps"].as_f64())
                else {
                    continue;
                };
                let c = &v["config"];
                let (Some(method), Some(env)) = (c["algorithm"].as_str(), c["env"].as_str()) else {
                    continue;
                };
                // MuJoCo cells have no arena size.
                let size = c["size"].as_u64().unwrap_or(0);
                if !(wall > 0.0 && steps > 0.0) {
                    continue;
                }
                let rate = wall / steps;
                r.cells += 1;
                r.by_method_env_size
                    .entry((method.to_string(), env.to_string(), size as u32))
                    .or_default()
                    .push(rate);
                r.by_method_env
                    .entry((method.to_string(), env.to_string()))
                    .or_default()
                    .push(rate);
                r.by_env.entry(env.to_string()).or_default().push(rate);
                r.all.push(rate);
            }
        }
        r
    }

    /// The cell's env steps times the median rate of the most alike committed cells.
    fn estimate(&self, cell: &Cell) -> Option<f64> {
        let c = &cell.config;
        let (method, env) = (c.algorithm.to_string(), c.env.clone());
        let rates = self
            .by_method_env_size
            .get(&(method.clone(), env.clone(), c.size))
            .or_else(|| self.by_method_env.get(&(method, env.clone())))
            .or_else(|| self.by_env.get(&env))
            .or((!self.all.is_empty()).then_some(&self.all))?;
        let steps = (c.train.epochs * c.train.steps_per_epoch) as f64;
        Some(median(rates) * steps)
    }
}

fn median(xs: &[f64]) -> f64 {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}
