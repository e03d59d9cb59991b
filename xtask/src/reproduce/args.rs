//! The command line of `reproduce-table`: the grid, the launcher, and the regression options.

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use tag_bench::plan::ReproduceOptions;

/// The grid of a run: which tables, at which preset, with which overrides, into which directory. The same for
/// `reproduce-table` and a cluster task's `run-cell`, so that a task expands the grid its submission did.
#[derive(clap::Args, Clone, Debug)]
pub struct GridArgs {
    /// Which tables: 1, 2, 3, 4 (or I-IV), a comma-separated list (1,3), or all.
    #[arg(long, default_value = "all", value_parser = parse_table_arg)]
    pub table: String,
    /// Preset (the costs are the committed runs' on 2 cores; --dry-run estimates any grid).
    #[arg(long, default_value = "standard", value_parser = preset_values())]
    pub preset: String,
    /// Replaces the preset's number of seeds.
    #[arg(long)]
    pub seeds: Option<u32>,
    /// Replaces the preset's epochs (timing probes; the cells get other ids).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Env family for every table. Another family's run is named <preset>-<env> (its default results
    /// directory).
    #[arg(long, value_parser = env_values())]
    pub env: Option<String>,
    /// A reading of the paper's setup, data/readings/<NAME>.toml: learner settings applied to every method alike
    /// (docs/reproduction.md, "Readings"). Its run is named <preset>[-<env>]-<NAME>.
    #[arg(long, value_name = "NAME", value_parser = reading_values())]
    pub reading: Option<String>,
    /// Only these methods of each table, comma-separated (e.g. sac,tag-sac): part of a grid, the same cells
    /// and ids as the full grid's.
    #[arg(long, value_delimiter = ',', value_parser = parse_method)]
    pub algorithms: Option<Vec<tag_bench::Method>>,
    /// Output directory (default: results/<preset>/, or results/<preset>-<env>/ with --env).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// The presets of `data/experiments/` (`tag_bench::costs::PRESETS`; a test checks that the list is the specs'
/// own), each with what it is for and its cost as `cargo xtask render-docs` last measured it from the committed
/// runs (`docs/results/preset-costs.json`; without that file, no cost).
fn preset_values() -> clap::builder::PossibleValuesParser {
    let costs = tag_bench::costs::committed_costs(&crate::workspace_root()).unwrap_or_default();
    clap::builder::PossibleValuesParser::new(tag_bench::costs::PRESETS.map(|(name, what)| {
        let help = match costs.iter().find(|c| c.preset == name) {
            Some(c) => format!("{what}: {}", tag_bench::costs::help_line(c)),
            None => what.to_string(),
        };
        clap::builder::PossibleValue::new(name).help(help)
    }))
}

fn env_values() -> clap::builder::PossibleValuesParser {
    clap::builder::PossibleValuesParser::new([
        clap::builder::PossibleValue::new("sparse-reach")
            .help("a random target in every episode (the default reading)"),
        clap::builder::PossibleValue::new("sparse-reach-fixed")
            .help("the target at the centre in every episode (docs/reproduction.md)"),
    ])
}

/// The readings of `data/readings/` (their file stems), listed in `--help`.
fn reading_values() -> clap::builder::PossibleValuesParser {
    let mut names: Vec<String> = std::fs::read_dir(crate::workspace_root().join("data/readings"))
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let p = e.path();
            (p.extension()? == "toml").then(|| p.file_stem()?.to_str().map(str::to_string))?
        })
        .collect();
    names.sort();
    clap::builder::PossibleValuesParser::new(names)
}

/// `--table`: checked when the command line is parsed, kept as given (a cluster task is handed the same string).
fn parse_method(s: &str) -> std::result::Result<tag_bench::Method, String> {
    tag_bench::Method::parse(s).map_err(|e| e.to_string())
}

fn parse_table_arg(s: &str) -> std::result::Result<String, String> {
    tables(s).map(|_| s.to_string()).map_err(|e| e.to_string())
}

impl GridArgs {
    /// The results directory: `--out`, else `results/<preset>[-<env>]/` of the workspace.
    pub fn out_dir(&self, root: &Path) -> PathBuf {
        let mut run_name = match self.env.as_deref() {
            None | Some("sparse-reach") => self.preset.clone(),
            Some(env) => format!("{}-{env}", self.preset),
        };
        if let Some(r) = &self.reading {
            run_name = format!("{run_name}-{r}");
        }
        self.out
            .clone()
            .unwrap_or_else(|| root.join("results").join(run_name))
    }

    /// The library's options of this grid.
    pub fn options(&self, root: &Path, jobs: usize, progress: bool) -> Result<ReproduceOptions> {
        Ok(ReproduceOptions {
            root: root.to_path_buf(),
            out: self.out_dir(root),
            tables: tables(&self.table)?,
            preset: self.preset.clone(),
            jobs,
            seeds: self.seeds,
            epochs: self.epochs,
            env: self.env.clone(),
            reading: self.reading.clone(),
            algorithms: self.algorithms.clone(),
            progress,
        })
    }

    /// The same grid as command-line arguments, the results directory absolute (for a cluster task).
    pub(super) fn to_args(&self, out: &Path) -> Vec<String> {
        let mut v = vec![
            "--table".into(),
            self.table.clone(),
            "--preset".into(),
            self.preset.clone(),
        ];
        if let Some(s) = self.seeds {
            v.extend(["--seeds".into(), s.to_string()]);
        }
        if let Some(e) = self.epochs {
            v.extend(["--epochs".into(), e.to_string()]);
        }
        if let Some(env) = &self.env {
            v.extend(["--env".into(), env.clone()]);
        }
        if let Some(a) = &self.algorithms {
            let ids: Vec<String> = a.iter().map(|m| m.id()).collect();
            v.extend(["--algorithms".into(), ids.join(",")]);
        }
        if let Some(r) = &self.reading {
            v.extend(["--reading".into(), r.clone()]);
        }
        v.extend(["--out".into(), out.display().to_string()]);
        v
    }
}

/// Where the cells run.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Launcher {
    /// On this machine's cores (`--jobs`).
    Local,
    /// As one Slurm job array of the unfinished cells (docs/cluster.md).
    Slurm,
}

/// The `sbatch` options of `--launcher slurm`.
#[derive(clap::Args, Clone, Debug)]
#[command(next_help_heading = "Slurm (with --launcher slurm; docs/cluster.md)")]
pub struct SlurmArgs {
    /// Slurm partition of the array (default: the cluster's default partition).
    #[arg(long)]
    pub partition: Option<String>,
    /// Time limit of each array task, HH:MM:SS or D-HH:MM:SS (default: the partition's).
    #[arg(long)]
    pub time: Option<String>,
    /// CPUs reserved per task. A cell computes on one thread whatever this is, so that its numbers are a local
    /// run's; more is for clusters that hand out memory per CPU.
    #[arg(long, default_value_t = 1)]
    pub cpus_per_task: u32,
    /// At most this many tasks of the array at once (sbatch's `%K` throttle; default: no limit).
    #[arg(long)]
    pub max_parallel: Option<u32>,
    /// Seconds before the time limit at which a task is sent SIGTERM: it checkpoints at its epoch's end and exits.
    #[arg(long, default_value_t = tag_bench::slurm::DEFAULT_SIGNAL_MARGIN_S)]
    pub signal_margin: u32,
}

/// The options of `reproduce-table`.
#[derive(clap::Args, Clone, Debug)]
pub struct Args {
    #[command(flatten)]
    pub grid: GridArgs,
    /// Cells run in parallel (default: the number of cores; local launcher).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Print the grid (cells to run, cells reusable from the results directory, cells this build cannot run)
    /// and the estimated core-hours to run, from the committed runs' wall times; run nothing, write nothing.
    #[arg(long)]
    pub dry_run: bool,
    /// Run even when the estimate (`--dry-run`'s) puts a cell above this machine's memory or the cells to run
    /// above 12 core-hours; without it such a run is refused before anything is written.
    #[arg(long)]
    pub yes: bool,
    /// Where the cells run: local (this machine) or slurm (one sbatch job array of the unfinished cells, each
    /// task a `run-cell`; run the command again, or with --collect, once they are done).
    #[arg(long, value_enum, default_value_t = Launcher::Local, help_heading = "Slurm (with --launcher slurm; docs/cluster.md)")]
    pub launcher: Launcher,
    #[command(flatten)]
    pub slurm: SlurmArgs,
    /// Render the tables, figures and README from the cells on disk, running none (after a cluster run).
    #[arg(long)]
    pub collect: bool,
    /// List the grid's cells as finished / running / pending / stopped / failed / lost (from the results
    /// directory and squeue), with the last log lines of failed tasks; runs and writes nothing.
    #[arg(long)]
    pub status: bool,
    /// Compare the finals with data/expected/<preset>.toml (on a CPU without AVX-512:
    /// data/expected/<preset>-avx2.toml); exit non-zero on a regression. With
    /// --seeds, --epochs, --table or --env the run is another grid: name its bands with --expected.
    #[arg(long, help_heading = "Regression against committed bands")]
    pub check: bool,
    /// Write data/expected/<preset>.toml from this run (bands from the seed spread), once every cell of the
    /// grid finished. A file of data/expected/ is written only as the preset's own, with no override; with
    /// overrides, --expected FILE must name a file outside data/expected/.
    #[arg(long, help_heading = "Regression against committed bands")]
    pub write_expected: bool,
    /// The expected file of --check or --write-expected (default: data/expected/<preset>.toml, refused
    /// with overrides).
    #[arg(long, help_heading = "Regression against committed bands")]
    pub expected: Option<PathBuf>,
}

pub(super) fn tables(s: &str) -> Result<Vec<u32>> {
    if s == "all" {
        return Ok(tag_bench::paper::TABLES.to_vec());
    }
    s.split(',')
        .map(|t| match t.trim() {
            "1" | "I" => Ok(1),
            "2" | "II" => Ok(2),
            "3" | "III" => Ok(3),
            "4" | "IV" => Ok(4),
            other => bail!("--table {other}: give 1, 2, 3, 4 or all"),
        })
        .collect()
}

/// The overrides of a run that make its numbers another preset's than the committed one: with any of them, the
/// default expected file (`data/expected/<preset>.toml`) neither describes the run nor may be overwritten by it.
pub(super) fn overrides(a: &Args) -> Result<Vec<String>> {
    let mut v = Vec::new();
    let g = &a.grid;
    if let Some(s) = g.seeds {
        v.push(format!("--seeds {s}"));
    }
    if let Some(e) = g.epochs {
        v.push(format!("--epochs {e}"));
    }
    let mut asked = tables(&g.table)?;
    asked.sort_unstable();
    asked.dedup();
    if asked != tag_bench::paper::TABLES {
        v.push(format!("--table {}", g.table));
    }
    if let Some(env) = g.env.as_deref().filter(|e| *e != "sparse-reach") {
        v.push(format!("--env {env}"));
    }
    if let Some(r) = &g.reading {
        v.push(format!("--reading {r}"));
    }
    Ok(v)
}
