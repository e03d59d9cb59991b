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
use crate::cell_config::Cell;
use crate::cell_env::runnable;
use crate::error::{BenchError, Result};
use crate::plan::{Plan, ReproduceOptions};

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
    /// Its own wall time, when it is finished in the results directory (reusable).
    pub measured_s: Option<f64>,
    /// Estimated peak memory of the process running it ([`memory_bytes`]).
    pub memory_bytes: u64,
}

/// The most core-hours a run may be estimated at without `--yes` (the committed quick Table IV, the largest
/// committed run, is 5.8): a number typed one digit too long is a question, not a week of CPU.
pub const MAX_CORE_HOURS_UNASKED: f64 = 12.0;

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
            let (status, measured_s) = match (cached(&opts.out, &cell), runnable(&cell.config)) {
                (Cached::Finished(summary), _) => (DryStatus::Reusable, Some(summary.wall_time_s)),
                (_, Err(e)) => (DryStatus::Unavailable(e.to_string()), None),
                (Cached::Absent | Cached::Stale(_), Ok(())) => (DryStatus::ToRun, None),
            };
            let memory = memory_bytes(&cell);
            let estimate_s = estimate_s(&rates, &cell);
            DryCell {
                cell,
                status,
                estimate_s,
                measured_s,
                memory_bytes: memory,
            }
        })
        .collect();
    Ok(DryRun {
        cells,
        committed_cells: rates.cells,
    })
}

/// The estimated core-seconds of each of `cells` that has an estimate, by cell id: [`dry_run`]'s estimate, from
/// the committed runs under `root`.
pub fn core_seconds(root: &Path, cells: &[&Cell]) -> BTreeMap<String, f64> {
    let rates = Rates::committed(root);
    cells
        .iter()
        .filter_map(|c| Some((c.id.clone(), estimate_s(&rates, c)?)))
        .collect()
}

/// One cell's estimated core-seconds: the committed rate of cells like it, scaled by its cost factor.
fn estimate_s(rates: &Rates, cell: &Cell) -> Option<f64> {
    rates.estimate(cell).map(|s| s * cost_factor(cell))
}

/// Refuses a run whose cost the estimate puts out of reach unless `yes`: a cell to run whose memory estimate
/// exceeds `machine_bytes` (`None`: unknown, not checked), or cells to run estimated at more than
/// [`MAX_CORE_HOURS_UNASKED`] core-hours. The error gives the estimate and says how to go on.
pub fn check_affordable(d: &DryRun, machine_bytes: Option<u64>, yes: bool) -> Result<()> {
    if yes {
        return Ok(());
    }
    let to_run = d.cells.iter().filter(|c| c.status == DryStatus::ToRun);
    if let Some(total) = machine_bytes
        && let Some(c) = to_run.clone().max_by_key(|c| c.memory_bytes)
        && c.memory_bytes > total
    {
        return Err(BenchError::Invalid {
            file: c.cell.label(),
            message: format!(
                "cell {} needs about {:.1} GB by its config (networks, replay buffer, rollouts; \
                 crates/tag-bench/src/estimate.rs says how it is reckoned), more than this machine's {:.1} GB: \
                 give it smaller networks or buffers, or pass --yes to run it anyway",
                c.cell.id,
                c.memory_bytes as f64 / 1e9,
                total as f64 / 1e9
            ),
        });
    }
    let hours = d.core_hours_to_run();
    if hours > MAX_CORE_HOURS_UNASKED {
        return Err(BenchError::Invalid {
            file: "the grid".into(),
            message: format!(
                "its {} cells to run are estimated at {hours:.1} core-hours (more than {MAX_CORE_HOURS_UNASKED}; \
                 `--dry-run` lists them): pass --yes to run it, or fewer tables, seeds or epochs",
                to_run.count()
            ),
        });
    }
    Ok(())
}

/// This machine's memory (`MemTotal` of `/proc/meminfo`), `None` where it cannot be read.
pub fn machine_memory_bytes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kib.checked_mul(1024)
}

/// A learner config's field, wherever it sits (the LfD learners nest SAC's config): the first found.
fn field<'a>(v: &'a serde_json::Value, name: &str) -> Option<&'a serde_json::Value> {
    match v {
        serde_json::Value::Object(m) => m
            .get(name)
            .or_else(|| m.values().find_map(|x| field(x, name))),
        _ => None,
    }
}

/// Every `hidden` list of a learner config (the policy's and value networks', a discriminator's).
fn hidden_lists(v: &serde_json::Value, out: &mut Vec<Vec<u64>>) {
    if let serde_json::Value::Object(m) = v {
        for (k, x) in m {
            if k == "hidden"
                && let Some(a) = x.as_array()
            {
                out.push(a.iter().filter_map(serde_json::Value::as_u64).collect());
            } else {
                hidden_lists(x, out);
            }
        }
    }
}

/// Parameters of one MLP with these hidden widths between `inputs` and `outputs`, in f64 (no overflow).
fn mlp_params(inputs: f64, hidden: &[u64], outputs: f64) -> f64 {
    let mut widths = vec![inputs];
    widths.extend(hidden.iter().map(|&w| w as f64));
    widths.push(outputs);
    widths.windows(2).map(|w| (w[0] + 1.0) * w[1]).sum()
}

/// What the estimates read off a cell's config: its env's dimensions, its learner's networks and fields.
struct Shape {
    obs: f64,
    act: f64,
    /// The learner's config as its fields (read by name: the estimates span every learner's type).
    learner: serde_json::Value,
    /// Every `hidden` list of the learner (the policy's and value networks', a discriminator's).
    hidden: Vec<Vec<u64>>,
}

impl Shape {
    /// `None` for a cell without a learner (the GP alone).
    fn of(cell: &Cell) -> Option<Self> {
        let c = &cell.config;
        let learner = serde_json::to_value(c.learner.as_ref()?).ok()?;
        let (obs, act) = crate::cell_env::env_dims(&c.env, c.size).unwrap_or((1, 1));
        let mut hidden = Vec::new();
        hidden_lists(&learner, &mut hidden);
        Some(Self {
            obs: obs as f64,
            act: act as f64,
            learner,
            hidden,
        })
    }

    /// A numeric learner field, wherever it sits.
    fn num(&self, name: &str) -> Option<f64> {
        field(&self.learner, name).and_then(serde_json::Value::as_f64)
    }

    /// Parameters of an MLP with these hidden widths from (state, action) to twice the action.
    fn params(&self, hidden: &[u64]) -> f64 {
        mlp_params(self.obs + self.act, hidden, 2.0 * self.act)
    }
}

/// The cell's peak memory in bytes, reckoned from its config: a base (the binary, candle, MuJoCo), each
/// network's parameters twenty times over (actor and two critics, their targets, gradients and Adam's two
/// moments), a batch's activations, the replay buffer at its fullest (capacity or every step of the run),
/// and an on-policy epoch's rollout. The exact GP teacher's matrices are bounded apart (at most
/// `tag_gp::MAX_EXACT_POINTS` pairs, 0.4 GB) and not counted. An estimate to catch numbers far out of reach, not
/// a measurement.
pub fn memory_bytes(cell: &Cell) -> u64 {
    const BASE: f64 = 200e6;
    let c = &cell.config;
    let steps = c.train.epochs as f64 * c.train.steps_per_epoch as f64;
    let mut bytes = BASE;
    if let Some(sh) = Shape::of(cell) {
        let batch = sh
            .num("batch_size")
            .or(sh.num("minibatch_size"))
            .unwrap_or(64.0);
        for h in &sh.hidden {
            bytes += 20.0 * 4.0 * sh.params(h);
            bytes += 15.0 * 4.0 * batch * h.iter().map(|&w| w as f64).sum::<f64>();
        }
        if let Some(capacity) = sh.num("buffer_capacity") {
            bytes += capacity.min(steps) * (2.0 * sh.obs + sh.act + 2.0) * 4.0;
        }
        if sh.num("rollout_steps").is_some() || sh.num("update_epochs").is_some() {
            bytes += c.train.steps_per_epoch as f64 * (sh.obs + sh.act + 6.0) * 8.0;
        }
    }
    bytes += c.train.eval_episodes as f64 * 64.0;
    if bytes >= u64::MAX as f64 {
        u64::MAX
    } else {
        bytes as u64
    }
}

/// How much more a step of this cell costs than the committed cells' (whose rates the estimate uses): the
/// gradient steps per env step, and the networks' parameters beyond 256-256's (the largest committed).
fn cost_factor(cell: &Cell) -> f64 {
    let Some(sh) = Shape::of(cell) else {
        return 1.0;
    };
    // `update_every` batches the updates (that many env steps, then that many times `updates_per_step`
    // gradient steps): per env step, `updates_per_step` either way.
    let updates = sh.num("updates_per_step").unwrap_or(1.0);
    let reference = sh.params(&[256, 256]);
    let widest = sh.hidden.iter().map(|h| sh.params(h)).fold(0.0, f64::max);
    updates.max(1.0) * (widest / reference).max(1.0)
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
