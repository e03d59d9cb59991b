//! `cargo xtask reproduce-table`: the paper's tables and figures, ours beside the paper's (tag-bench).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use tag_bench::ResultsLock;
use tag_bench::check::{Expected, check};
use tag_bench::plan::ReproduceOptions;
use tag_bench::render::{ReproduceReport, unavailable_summary};
use tag_bench::report::load_results;
use tag_bench::reproduce::{collect_locked, reproduce_locked};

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
    #[arg(long, value_delimiter = ',')]
    pub algorithms: Option<Vec<String>>,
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
    fn to_args(&self, out: &Path) -> Vec<String> {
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
            v.extend(["--algorithms".into(), a.join(",")]);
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

fn tables(s: &str) -> Result<Vec<u32>> {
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
fn overrides(a: &Args) -> Result<Vec<String>> {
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

/// The expected file of `--check` / `--write-expected`, after refusing the combinations that would compare a
/// run with bands of another grid, or overwrite committed bands with them. Checked before any cell runs.
fn expected_file(a: &Args, root: &std::path::Path, out: &Path) -> Result<Option<PathBuf>> {
    if !a.check && !a.write_expected && a.expected.is_none() {
        return Ok(None);
    }
    if a.check && a.write_expected {
        bail!(
            "--check and --write-expected together: a run checked against bands written from itself always \
             passes; write the bands in one run, check later runs against them"
        );
    }
    if !a.check && !a.write_expected {
        bail!("--expected FILE is the file of --check or --write-expected; give one of them");
    }
    let over = overrides(a)?;
    let path = match &a.expected {
        Some(p) => p.clone(),
        None if over.is_empty() => tag_bench::check::default_expected(root, &a.grid.preset),
        None => {
            let what = if a.check {
                "--check"
            } else {
                "--write-expected"
            };
            bail!(
                "{what} with {}: the bands of data/expected/{}.toml are those of the preset as committed \
                 (every table, its seeds, epochs and env); {} Drop the overrides, or name another file with \
                 --expected FILE",
                over.join(" "),
                a.grid.preset,
                if a.check {
                    "this run's grid is another one, so every cell would be compared with the wrong band."
                } else {
                    "this run's bands would replace them."
                }
            )
        }
    };
    // Resolved, so that no spelling of a committed bands file (`..`, a link) slips past the rule below.
    let path = if a.write_expected {
        tag_bench::check::writable_expected(root, &a.grid.preset, &path, &over, out)?
    } else {
        tag_bench::check::resolve_path(&path)
    };
    if a.check {
        let e = Expected::load(&path).with_context(|| {
            format!(
                "--check needs the expected file {} (write it with --write-expected)",
                path.display()
            )
        })?;
        if e.preset != a.grid.preset {
            bail!(
                "{} holds the bands of preset `{}`, this run is preset `{}`",
                path.display(),
                e.preset,
                a.grid.preset
            );
        }
    }
    Ok(Some(path))
}

pub fn run(a: Args) -> Result<()> {
    let root = crate::workspace_root();
    if a.status {
        return status(&a, &root);
    }
    let jobs = a.jobs.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    if jobs == 0 {
        bail!("--jobs 0: give at least 1");
    }
    if a.launcher == Launcher::Slurm && a.jobs.is_some() {
        bail!(
            "--jobs is the local launcher's; with --launcher slurm, --max-parallel throttles the array"
        );
    }
    let progress = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let mut opts = a.grid.options(&root, jobs, progress)?;
    let expected_path = expected_file(&a, &root, &opts.out)?;
    if a.dry_run {
        return dry_run(&opts);
    }
    let commit = tag_bench::provenance::git_commit(&root);
    if tag_bench::provenance::is_dirty(&commit) && !a.status {
        eprintln!(
            "warning: the working tree has uncommitted changes; the cells record commit {commit} (the digest \
             names the diff). Commit first for a run others can reproduce."
        );
    }
    // The grid expanded once before anything is created: a preset, reading, env or count that does not exist
    // is an error here, not after a results directory, its lock and its log were made (`--preset ../x` would
    // make them outside results/).
    let plan = tag_bench::plan::Plan::load(&opts)?;
    // Bands written without the cells this build cannot run would drop them from every later check.
    if a.write_expected
        && let Some((cell, why)) = plan.unavailable().into_iter().next()
    {
        bail!(
            "--write-expected: this build cannot run {} ({}), so the bands would leave it out: {why}",
            cell.label(),
            cell.id
        );
    }
    // What running would cost, before anything is created: a cell beyond this machine's memory (a local run's
    // only: a cluster's nodes are not this machine), or more core-hours than a run should take unasked.
    if !a.collect && !a.status {
        let d = tag_bench::estimate::dry_run(&opts)?;
        let machine = match a.launcher {
            Launcher::Local => tag_bench::estimate::machine_memory_bytes(),
            Launcher::Slurm => None,
        };
        tag_bench::estimate::check_affordable(&d, machine, a.yes)?;
    }
    // Absolute from here on: a cluster task's script names the directory, whatever the submitter's cwd.
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("creating {}", opts.out.display()))?;
    opts.out = std::fs::canonicalize(&opts.out)
        .with_context(|| format!("resolving {}", opts.out.display()))?;
    let slurm_opts = match a.launcher {
        Launcher::Slurm => Some(tag_bench::slurm::SlurmOptions::new(
            a.slurm.partition.clone(),
            a.slurm.time.clone(),
            a.slurm.cpus_per_task,
            a.slurm.max_parallel,
            a.slurm.signal_margin,
        )?),
        Launcher::Local => None,
    };
    let out = opts.out.clone();
    // One writer per results directory: taken before anything is written there, the log included.
    let lock = ResultsLock::acquire(&out)?;
    let log_path = out.join("run.log");
    crate::log_to(&log_path)?;
    let t0 = std::time::Instant::now();
    let rep = if a.collect {
        eprintln!(
            "reproduce-table --collect: tables {:?}, preset {}, from {}",
            opts.tables,
            opts.preset,
            out.display()
        );
        collect_locked(&opts, &lock)?
    } else if let Some(so) = &slurm_opts {
        match submit(&a, &opts, so, &root, lock)? {
            Some(lock) => collect_locked(&opts, &lock)?,
            None => {
                if a.check || a.write_expected {
                    bail!(
                        "--check and --write-expected need every cell finished: run this command again (or                          with --collect) once the array is done"
                    );
                }
                return Ok(());
            }
        }
    } else {
        eprintln!(
            "reproduce-table: tables {:?}, preset {}, {jobs} jobs, out {} (log: {})",
            opts.tables,
            opts.preset,
            out.display(),
            log_path.display()
        );
        reproduce_locked(&opts, &lock)?
    };
    finish(&a, &rep, &out, expected_path.as_deref(), t0)
}

/// Submits the grid's unfinished cells as one Slurm job array. Returns the lock again when there was nothing to
/// submit and every cell is finished (then the caller renders the tables), `None` otherwise.
fn submit(
    a: &Args,
    opts: &ReproduceOptions,
    so: &tag_bench::slurm::SlurmOptions,
    root: &Path,
    lock: ResultsLock,
) -> Result<Option<ResultsLock>> {
    use tag_bench::slurm;
    let slurm = slurm::Slurm::find()?;
    let plan = tag_bench::plan::Plan::load(opts)?;
    let cells = plan.cells();
    let out = opts.out.clone();
    let git_commit = tag_bench::provenance::git_commit(root);
    let mut task_args = vec!["run-cell".to_string()];
    task_args.extend(a.grid.to_args(&out));
    task_args.extend(["--commit".into(), git_commit.clone()]);
    // What a task must see as the submitting command did.
    let env = [
        tag_bench::runner::CHECKPOINT_EVERY_ENV,
        "TAG_ENVS_MUJOCO_ASSETS",
    ]
    .into_iter()
    .filter_map(|k| std::env::var(k).ok().map(|v| (k.to_string(), v)))
    .collect();
    let exe = std::env::current_exe().context("finding this binary")?;
    let req = slurm::SubmitRequest {
        out: &out,
        options: so,
        exe: &exe,
        task_args,
        git_commit: &git_commit,
        command: std::env::args().collect::<Vec<_>>().join(" "),
        env,
    };
    let o = slurm::submit(&req, &cells, &slurm, lock)?;
    match &o.submission {
        Some(s) => {
            println!(
                "submitted {} cell(s) as Slurm job array {} ({} finished earlier, {} running or queued, {} not                  available in this build); scripts and logs in {}",
                s.cells.len(),
                s.job_id.as_deref().unwrap_or("?"),
                o.finished,
                o.in_flight,
                o.unavailable,
                out.join(slurm::SLURM_DIR).join(&s.name).display()
            );
            println!(
                "watch: the same command with --status; when done: the same command again (or with --collect)"
            );
            Ok(None)
        }
        None if o.in_flight > 0 => {
            println!(
                "nothing to submit: {} cell(s) finished, {} running or queued (--status lists them)",
                o.finished, o.in_flight
            );
            Ok(None)
        }
        None => {
            println!(
                "every cell is finished ({} not available in this build): rendering the tables",
                o.unavailable
            );
            Ok(Some(ResultsLock::acquire(&out)?))
        }
    }
}

/// `--status`: where each cell of the grid stands.
fn status(a: &Args, root: &Path) -> Result<()> {
    use tag_bench::slurm::{self, CellState};
    let opts = a.grid.options(root, 1, false)?;
    let cells = tag_bench::plan::Plan::load(&opts)?.cells();
    // Without Slurm here (or with its controller down) the status is the results directory's alone.
    let (queue, no_queue) = match slurm::Slurm::find() {
        Ok(s) => match s.queue() {
            Ok(q) => (Some(q), ""),
            Err(e) => {
                eprintln!("no queue: {e}");
                (
                    None,
                    " (squeue failed, as said above: the queue is not shown)",
                )
            }
        },
        Err(_) => (None, " (no squeue on the PATH: the queue is not shown)"),
    };
    let states = slurm::status(&opts.out, &cells, queue.as_deref())?;
    let mut counts: std::collections::BTreeMap<&str, usize> = Default::default();
    for s in &states {
        *counts.entry(s.word()).or_default() += 1;
    }
    let summary: Vec<String> = counts.iter().map(|(w, n)| format!("{n} {w}")).collect();
    println!(
        "{} cells in {}: {}{}",
        cells.len(),
        opts.out.display(),
        summary.join(", "),
        no_queue
    );
    for (c, s) in cells.iter().zip(&states) {
        let detail = match s {
            CellState::Finished | CellState::NotStarted => continue,
            CellState::Running {
                job,
                host,
                progress,
            } => {
                let at = progress.as_ref().map_or(String::from(", before its first epoch"), |p| {
                    format!(", epoch {} of {}, ETA {:.0} s", p.epochs, p.of, p.eta_s)
                });
                format!(
                    "on {host}{}{at}",
                    job.as_ref()
                        .map_or(String::from(" (local run)"), |j| format!(" ({j})"))
                )
            }
            CellState::Checkpointed {
                epochs_done,
                epochs,
            } => format!("checkpoint after epoch {epochs_done} of {epochs}; the next run resumes it there"),
            CellState::Restarts { why } => format!("will restart: {why}"),
            CellState::Queued { job, state } => format!("{job} {state}"),
            CellState::Stopped { message } => message.clone(),
            CellState::Failed { message, .. } => message.clone(),
            CellState::Lost { log_tail } if log_tail.is_empty() => {
                "killed, or failed before it could say why (it left no log); a resubmission reruns it".into()
            }
            CellState::Lost { .. } => {
                "killed, or failed before it could say why (its log below); a resubmission reruns it".into()
            }
            CellState::Unavailable(r) => r.clone(),
        };
        println!("{:<13} {} ({}): {detail}", s.word(), c.label(), c.id);
        if let CellState::Failed { log_tail, .. } | CellState::Lost { log_tail } = s {
            for l in log_tail {
                println!("    | {l}");
            }
        }
    }
    Ok(())
}

/// Prints what a run or a collection gave and applies --check / --write-expected.
fn finish(
    a: &Args,
    rep: &ReproduceReport,
    out: &Path,
    expected_path: Option<&Path>,
    t0: std::time::Instant,
) -> Result<()> {
    let (mut ran, mut cached, mut unfinished, mut failed) = (0, 0, 0, Vec::new());
    for o in &rep.outcomes {
        if let Some(why) = &o.rerun_because {
            println!(
                "rerun {} ({}): its files on disk were not reused: {why}",
                o.cell.label(),
                o.cell.id
            );
        }
        match &o.status {
            tag_bench::CellStatus::Ran(_) => ran += 1,
            tag_bench::CellStatus::Cached(_) => cached += 1,
            tag_bench::CellStatus::Failed(e) => failed.push(format!("{}: {e}", o.cell.label())),
            tag_bench::CellStatus::Unavailable(_) => {}
            tag_bench::CellStatus::Unfinished(_) => unfinished += 1,
        }
    }
    println!(
        "{} cells: {ran} ran, {cached} finished earlier, {} failed, {unfinished} not finished, in {:.1} s",
        rep.outcomes.len(),
        failed.len(),
        t0.elapsed().as_secs_f64()
    );
    for u in unavailable_summary(&rep.outcomes) {
        println!("not run: {u}");
    }
    for t in &rep.tables {
        let count = |w: &str| t.claims.iter().filter(|c| c.ours.word() == w).count();
        println!(
            "Table {}: claims {} held, {} inconclusive, {} did not hold, {} not available -> {}",
            t.table,
            count("held"),
            count("inconclusive"),
            count("did not hold"),
            count("not available"),
            out.join(format!("table-{}.md", t.table)).display()
        );
    }
    println!("{}", tag_bench::report::agreement_line(&rep.tables));
    println!("all results: {}", rep.readme.display());
    for f in &failed {
        eprintln!("failed: {f}");
    }
    let results = load_results(out)?;
    let finished = ran + cached;
    if let Some(path) = expected_path.filter(|_| a.write_expected) {
        // Bands from part of a grid would drop the rest from every later check.
        if finished == 0 || unfinished > 0 || !failed.is_empty() {
            bail!(
                "--write-expected needs every cell of the grid finished ({finished} finished, {unfinished} not \
                 finished, {} failed); {} is unchanged",
                failed.len(),
                path.display()
            );
        }
        Expected::from_run(&results).write(path)?;
        println!("wrote {}", path.display());
    } else if let Some(path) = expected_path {
        if finished == 0 {
            bail!(
                "--check: no cell of the grid is finished in {}, so nothing can be checked (run the grid, or \
                 --collect a directory that holds its cells)",
                out.display()
            );
        }
        let e = Expected::load(path)?;
        let failures = check(&e, &results);
        if !failures.is_empty() {
            for f in &failures {
                eprintln!("check: {f}");
            }
            bail!(
                "{} regression(s) against {}",
                failures.len(),
                path.display()
            );
        }
        println!(
            "check: every cell within its band and every enforced claim (one that held beyond the bands) still holds ({})",
            path.display()
        );
    }
    if !failed.is_empty() {
        bail!("{} cell(s) failed", failed.len());
    }
    Ok(())
}

/// The exit status of a task stopped on SIGTERM after checkpointing (BSD's `EX_TEMPFAIL`: try again).
pub const STOPPED_EXIT: i32 = 75;

/// `run-cell`: one cell of the grid by id, as an array task runs it.
pub fn run_cell(
    grid: &GridArgs,
    cell: Option<String>,
    cells_file: Option<PathBuf>,
    index: Option<usize>,
    commit: Option<String>,
) -> Result<()> {
    let root = crate::workspace_root();
    let id = match (cell, cells_file, index) {
        (Some(id), None, None) => id,
        (None, Some(f), Some(i)) => tag_bench::slurm::cell_of_index(&f, i)?,
        _ => bail!("give --cell ID, or --cells-file FILE with --index N"),
    };
    let _ = tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(false)
        .try_init();
    let stop = tag_agents::StopFlag::default();
    signal_hook::flag::register(signal_hook::consts::SIGTERM, stop.shared())
        .context("installing the SIGTERM handler")?;
    let job = match (
        std::env::var("SLURM_ARRAY_JOB_ID"),
        std::env::var("SLURM_ARRAY_TASK_ID"),
    ) {
        (Ok(j), Ok(t)) => Some(format!("{j}_{t}")),
        _ => std::env::var("SLURM_JOB_ID").ok(),
    };
    let opts = tag_bench::task::TaskOptions {
        reproduce: grid.options(&root, 1, false)?,
        git_commit: commit.unwrap_or_else(|| tag_bench::provenance::git_commit(&root)),
        stop,
        job,
        log: None,
        lock_wait: tag_bench::task::SHARED_LOCK_WAIT,
    };
    use tag_bench::task::TaskOutcome;
    match tag_bench::task::run_task(&opts, &id)? {
        TaskOutcome::Ran(s) => println!(
            "{} ({id}): final return {:.2} in {:.1} s",
            s.label, s.outcome.final_return, s.wall_time_s
        ),
        TaskOutcome::AlreadyFinished(s) => {
            println!("{} ({id}): finished earlier, nothing ran", s.label)
        }
        TaskOutcome::Stopped { epochs_done } => {
            println!(
                "{id}: stopped on SIGTERM after {epochs_done} epochs, checkpointed; a resubmission resumes it"
            );
            std::process::exit(STOPPED_EXIT);
        }
    }
    Ok(())
}

/// `--dry-run`: the grid as it stands in the results directory, and what running it would cost.
fn dry_run(opts: &ReproduceOptions) -> Result<()> {
    use tag_bench::estimate::DryStatus;
    let d = tag_bench::estimate::dry_run(opts)?;
    println!(
        "reproduce-table --dry-run: tables {:?}, preset {}, results directory {}",
        opts.tables,
        opts.preset,
        opts.out.display()
    );
    // Per method and row: cells to run and their estimate.
    let mut rows: std::collections::BTreeMap<(String, String), (usize, usize, f64)> =
        Default::default();
    for c in &d.cells {
        let key = (
            c.cell.config.algorithm.name().to_string(),
            c.cell.config.row_label(),
        );
        let e = rows.entry(key).or_default();
        e.0 += 1;
        if c.status == DryStatus::ToRun {
            e.1 += 1;
            e.2 += c.estimate_s.unwrap_or(0.0);
        }
    }
    println!(
        "{:<28} {:<10} {:>6} {:>7} {:>10}",
        "method", "row", "cells", "to run", "core-min"
    );
    for ((m, r), (n, run, s)) in &rows {
        println!("{m:<28} {r:<10} {n:>6} {run:>7} {:>10.1}", s / 60.0);
    }
    let (to_run, reusable) = (d.count(&DryStatus::ToRun), d.count(&DryStatus::Reusable));
    let unavailable = d.cells.len() - to_run - reusable;
    let hours = d.core_hours_to_run();
    println!(
        "{} cells: {to_run} to run, {reusable} reusable, {unavailable} not runnable in this build{}",
        d.cells.len(),
        if unavailable > 0 {
            " (MuJoCo: cargo xtask setup, then cargo xtask-mujoco)"
        } else {
            ""
        }
    );
    println!(
        "estimated {hours:.2} core-hours to run, about {:.1} min on {} cores (from {} committed cells' wall times{})",
        hours * 60.0 / opts.jobs as f64,
        opts.jobs,
        d.committed_cells,
        match d.unestimated() {
            0 => String::new(),
            n => format!("; {n} cells have no estimate"),
        }
    );
    if let Some(c) = d
        .cells
        .iter()
        .filter(|c| c.status == DryStatus::ToRun)
        .max_by_key(|c| c.memory_bytes)
    {
        println!(
            "largest memory estimate: {:.2} GB ({}){}",
            c.memory_bytes as f64 / 1e9,
            c.cell.label(),
            tag_bench::estimate::machine_memory_bytes().map_or(String::new(), |m| format!(
                ", of this machine's {:.1} GB",
                m as f64 / 1e9
            ))
        );
    }
    if hours > tag_bench::estimate::MAX_CORE_HOURS_UNASKED {
        println!(
            "more than {} core-hours: running it needs --yes",
            tag_bench::estimate::MAX_CORE_HOURS_UNASKED
        );
    }
    Ok(())
}
