//! A run's plan: what it was asked for ([`ReproduceOptions`]) and every input it needs, loaded and checked before
//! any cell runs ([`Plan`]): each table's paper file and spec, expanded into cells.

use std::path::PathBuf;

use crate::error::{BenchError, Result};
use crate::grid::{GridOverrides, expand};
use crate::paper::{PaperTable, TABLES};
use crate::spec::ExperimentSpec;

/// What a run of [`crate::reproduce::reproduce`] should do.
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
    /// Only these methods of each table ([`GridOverrides::algorithms`]).
    pub algorithms: Option<Vec<crate::method::Method>>,
    /// Draw progress bars.
    pub progress: bool,
}

impl ReproduceOptions {
    /// `tables` of `preset` from the workspace at `root` into `out`, as the spec says: one job, no override, no
    /// progress bars.
    pub fn new(
        root: impl Into<PathBuf>,
        out: impl Into<PathBuf>,
        tables: &[u32],
        preset: &str,
    ) -> Self {
        Self {
            root: root.into(),
            out: out.into(),
            tables: tables.to_vec(),
            preset: preset.into(),
            jobs: 1,
            seeds: None,
            epochs: None,
            env: None,
            reading: None,
            algorithms: None,
            progress: false,
        }
    }
}

impl ReproduceOptions {
    /// The env family replacing the specs' own, when it is not the default `sparse-reach`.
    pub fn env_override(&self) -> Option<&str> {
        self.env.as_deref().filter(|e| *e != "sparse-reach")
    }
}

/// One table of a run: the paper's table, its spec and the spec's cells.
pub struct PlannedTable {
    /// 1 … 4.
    pub table: u32,
    /// The paper's numbers and claims.
    pub paper: PaperTable,
    /// The spec (`data/experiments/table-N.toml`).
    pub spec: ExperimentSpec,
    /// The spec's grid at the run's preset.
    pub cells: Vec<crate::cell_config::Cell>,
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
            algorithms: opts.algorithms.clone(),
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
    pub fn cells(&self) -> Vec<crate::cell_config::Cell> {
        let mut seen = std::collections::HashSet::new();
        self.tables
            .iter()
            .flat_map(|t| t.cells.iter())
            .filter(|c| seen.insert(c.id.clone()))
            .cloned()
            .collect()
    }

    /// The cells this build cannot run (a MuJoCo cell without the `mujoco` feature), each with why and what to
    /// do. Cheap: builds no env.
    pub fn unavailable(&self) -> Vec<(crate::cell_config::Cell, String)> {
        self.cells()
            .into_iter()
            .filter_map(|c| match crate::cell_env::runnable(&c.config) {
                Ok(()) => None,
                Err(e) => Some((c, e.to_string())),
            })
            .collect()
    }
}
