//! `cargo xtask`: the tag-rs command line. Thin: every subcommand calls library code or cargo.

mod demos;
mod guidelines;
mod migrate;
mod reproduce;
mod setup;

use std::process::{Command, ExitCode};

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "cargo xtask",
    about = "tag-rs tasks: reproduce the TAG paper's tables, set up, test"
)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Reproduce the paper's tables and figures (Tables I-IV, Figs. 5-7), our numbers beside the paper's: here,
    /// or on a Slurm cluster (--launcher slurm; docs/cluster.md).
    ReproduceTable(reproduce::Args),
    /// Run one cell of a grid by id into its results directory, as a cluster's array task does (the job script
    /// that `reproduce-table --launcher slurm` writes calls it). Resumes the cell from its checkpoint; on SIGTERM
    /// it checkpoints at the epoch's end and exits with status 75.
    #[command(hide = true)]
    RunCell {
        #[command(flatten)]
        grid: reproduce::GridArgs,
        /// The cell's id.
        #[arg(long, conflicts_with_all = ["cells_file", "index"])]
        cell: Option<String>,
        /// A submission's list of cell ids, one per line (with --index).
        #[arg(long, requires = "index")]
        cells_file: Option<std::path::PathBuf>,
        /// The line of --cells-file to run (the array task's index).
        #[arg(long, requires = "cells_file")]
        index: Option<usize>,
        /// The commit the cell's summary records (the submitting checkout's; default: this checkout's).
        #[arg(long)]
        commit: Option<String>,
    },
    /// Carry a results directory of the first cell-id scheme over to today's ids, cell by cell, after checking
    /// that each cell ran what today's grid would run (then rerun reproduce-table on it to redraw the tables).
    MigrateResults {
        /// The preset the directory was run at.
        #[arg(long)]
        preset: String,
        /// The --seeds it was run with.
        #[arg(long)]
        seeds: Option<u32>,
        /// The --epochs it was run with.
        #[arg(long)]
        epochs: Option<usize>,
        /// The --env it was run with.
        #[arg(long)]
        env: Option<String>,
        /// The results directory.
        #[arg(long)]
        out: std::path::PathBuf,
    },
    /// Fetch what the optional features need (MuJoCo's library and model files) under `target/`.
    Setup,
    /// Write the parts of the docs made from the committed runs (docs/results/): the presets' costs (the
    /// README's and docs/reproduction.md's tables, docs/results/preset-costs.json that --help reads) and the
    /// README's crop of the paper run's Fig. 5. Run it after committing a run.
    RenderDocs {
        /// Write nothing; fail if any of them is not what the committed runs give (the tests run this).
        #[arg(long)]
        check: bool,
    },
    /// Train a MuJoCo expert (SAC on the dense v5 env) into `data/experts/`; resumes a killed run from its
    /// checkpoint under `target/experts/<env>/`. Needs the `mujoco` feature: `cargo xtask-mujoco`.
    TrainExpert {
        /// `hopper`, `walker2d` or `halfcheetah`.
        #[arg(long)]
        env: String,
        /// Env steps of training (a multiple of 5000).
        #[arg(long, default_value_t = 1_000_000)]
        steps: usize,
        /// Seed of the learner and of the training env.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Seconds between checkpoints.
        #[arg(long, default_value_t = 120.0)]
        checkpoint_every: f64,
        /// Where the expert goes (default: data/experts/ of the workspace).
        #[arg(long)]
        out: Option<std::path::PathBuf>,
        /// Where the run keeps its checkpoint, records and log (default: target/experts/<env>/).
        #[arg(long)]
        work: Option<std::path::PathBuf>,
    },
    /// Record demonstrations into `data/demos/`: the scripted sparse-reach expert's, or (with `cargo
    /// xtask-mujoco`) a committed MuJoCo expert's on its delayed env.
    Demos {
        /// `sparse-reach` (random target, the tables' default), `sparse-reach-fixed` (target at the centre), or
        /// `delayed-hopper`, `delayed-walker2d`, `delayed-halfcheetah` (the expert of `data/experts/`).
        #[arg(long, default_value = "sparse-reach")]
        env: String,
        /// Arena sizes L, comma-separated.
        #[arg(long, value_delimiter = ',', default_value = "10,20,30,40,50")]
        sizes: Vec<u32>,
        /// State-action pairs per size (default: the paper's 50 on sparse-reach, 1000 on MuJoCo).
        #[arg(long)]
        pairs: Option<usize>,
        /// Base seed: episode i is reset with seed + i.
        #[arg(long, default_value_t = demos::DEFAULT_SEED)]
        seed: u64,
        /// Spread the pairs over this many seeded episodes: each gives its first pairs / episodes (rounded up)
        /// and is run to its end unrecorded; an episode that ends sooner leaves the rest to further episodes.
        /// Default 1: the pairs of as few whole episodes as they take, the last one cut.
        #[arg(long, default_value_t = 1)]
        episodes: usize,
        /// Output directory (default: data/demos/ of the workspace).
        #[arg(long)]
        out: Option<std::path::PathBuf>,
    },
    /// Appendix A: the guided ratio of teacher + random policy against the number m of demonstration trajectories.
    GuidelineDatasetSize {
        /// `sparse-reach` (with --size), or `delayed-hopper`, `delayed-walker2d`, `delayed-halfcheetah`
        /// (Table IV's teacher and gates; needs the MuJoCo build, `cargo xtask-mujoco`).
        #[arg(long, default_value = "sparse-reach")]
        env: String,
        /// Sparse-reach size L.
        #[arg(long, default_value_t = 10)]
        size: u32,
        /// Guided-ratio threshold (the paper: 20 %).
        #[arg(long, default_value_t = 0.2)]
        threshold: f64,
        /// Env steps of the hybrid per m (default: 5000 on sparse-reach; on MuJoCo 10 000, TAG-SAC's warm-up).
        #[arg(long)]
        steps: Option<usize>,
        /// Largest m tried (sparse-reach).
        #[arg(long, default_value_t = 20)]
        max_trajectories: usize,
        /// MuJoCo: the m of the rows with the paper's 1000 pairs spread over m episodes.
        #[arg(long, value_delimiter = ',', default_value = "1,2,5,10,20,50")]
        spread: Vec<usize>,
        /// MuJoCo: the m of the rows of m whole episodes (m = 1 is spread's m = 1).
        #[arg(long, value_delimiter = ',', default_value = "2,5,10,20,50")]
        whole: Vec<usize>,
        /// MuJoCo: the most pairs an exact GP teacher is fitted on; larger sets get the local GP.
        #[arg(long, default_value_t = 1000)]
        max_exact_pairs: usize,
        /// Seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Keep going after the threshold is reached (sparse-reach; MuJoCo always runs every row).
        #[arg(long)]
        all: bool,
    },
    /// Appendix C: the noise on the teacher's input at which it stops reproducing a demonstration, and its sigma^2.
    GuidelineTGp {
        /// `sparse-reach` (with --size), or `delayed-hopper`, `delayed-walker2d`, `delayed-halfcheetah` (the
        /// teacher of the row that `guideline-dataset-size` chose, from data/guidelines/).
        #[arg(long, default_value = "sparse-reach")]
        env: String,
        /// Sparse-reach size L.
        #[arg(long, default_value_t = 10)]
        size: u32,
        /// Noise standard deviations to try, in order (sparse-reach: normalised state units; MuJoCo: times
        /// the demonstrations' per-dimension state std). Default: 0,0.01,0.02,0.03,0.05,0.075,0.1,0.15,0.2,0.3,0.5
        /// on sparse-reach, 0,0.01,0.02,0.05,0.1,0.2,0.5,1 on MuJoCo.
        #[arg(long, value_delimiter = ',')]
        noise: Option<Vec<f64>>,
        /// A rollout succeeds with at least this fraction of the demonstration's return.
        #[arg(long, default_value_t = 0.9)]
        return_fraction: f64,
        /// Seed of the noise.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Run `setup`, then every test of the workspace with every feature, in the release profile: the tests then
    /// share their compiled dependencies with this binary and with `cargo xtask-mujoco` (one build, not two).
    Test {
        /// Extra arguments passed to `cargo test` (after `--`).
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
}

/// `xtask … | head -1` closes stdout early. Rust starts a program with SIGPIPE ignored, so the next `println!`
/// fails with EPIPE and panics; with the default action restored the program ends as other Unix tools do,
/// killed by SIGPIPE without a message. A run killed so resumes as from any other kill (its cells checkpoint).
fn end_quietly_when_stdout_closes() {
    #[cfg(unix)]
    // SAFETY: installs the default disposition, no handler code; called first in main, before any thread.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

fn main() -> ExitCode {
    end_quietly_when_stdout_closes();
    let cli = Cli::parse();
    if matches!(
        cli.command,
        Cmd::ReproduceTable { .. }
            | Cmd::RunCell { .. }
            | Cmd::TrainExpert { .. }
            | Cmd::GuidelineDatasetSize { .. }
            | Cmd::GuidelineTGp { .. }
    ) && std::env::var_os("RAYON_NUM_THREADS").is_none()
    {
        // Every cell runs on one thread (tag-bench's pool gives each worker a one-thread rayon pool), but
        // candle reads RAYON_NUM_THREADS on every matmul and, unset, splits each small product into as many
        // tasks as the machine has cores, all queued on that one thread: measured, GAIL-SAC's cells took twice
        // as long. The split does not change the numbers (a cell's records are the same either way).
        // SAFETY: nothing else runs yet (no thread has been spawned), so no one reads the environment
        // concurrently.
        unsafe { std::env::set_var("RAYON_NUM_THREADS", "1") };
    }
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Cmd::ReproduceTable(a) => reproduce::run(a),
        Cmd::RunCell {
            grid,
            cell,
            cells_file,
            index,
            commit,
        } => reproduce::run_cell(&grid, cell, cells_file, index, commit),
        Cmd::MigrateResults {
            preset,
            seeds,
            epochs,
            env,
            out,
        } => migrate::run(migrate::Args {
            preset,
            seeds,
            epochs,
            env,
            out,
        }),
        Cmd::Setup => setup::run(),
        Cmd::RenderDocs { check } => {
            let changed = tag_bench::docs::render(&workspace_root(), check)?;
            match (check, changed.is_empty()) {
                (_, true) => println!("the generated docs are current"),
                (true, false) => bail!(
                    "not what the committed runs give: {}; run `cargo xtask render-docs` and commit the result",
                    changed.join(", ")
                ),
                (false, false) => println!("wrote {}", changed.join(", ")),
            }
            Ok(())
        }
        Cmd::GuidelineDatasetSize {
            env,
            size,
            threshold,
            steps,
            max_trajectories,
            spread,
            whole,
            max_exact_pairs,
            seed,
            all,
        } => match env.as_str() {
            "sparse-reach" => guidelines::dataset_size(
                size,
                threshold,
                steps.unwrap_or(5000),
                max_trajectories,
                seed,
                all,
            ),
            robot => guidelines::mujoco_dataset_size(
                robot,
                threshold,
                steps.unwrap_or(10_000),
                &spread,
                &whole,
                max_exact_pairs,
                seed,
            ),
        },
        Cmd::GuidelineTGp {
            env,
            size,
            noise,
            return_fraction,
            seed,
        } => match env.as_str() {
            "sparse-reach" => guidelines::t_gp(
                size,
                noise
                    .as_deref()
                    .unwrap_or(&[0.0, 0.01, 0.02, 0.03, 0.05, 0.075, 0.1, 0.15, 0.2, 0.3, 0.5]),
                return_fraction,
                seed,
            ),
            robot => guidelines::mujoco_t_gp(
                robot,
                noise
                    .as_deref()
                    .unwrap_or(&[0.0, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0]),
                return_fraction,
                seed,
            ),
        },
        Cmd::Demos {
            env,
            sizes,
            pairs,
            seed,
            episodes,
            out,
        } => demos::run(&env, &sizes, pairs, seed, episodes, out),
        Cmd::TrainExpert {
            env,
            steps,
            seed,
            checkpoint_every,
            out,
            work,
        } => train_expert(&env, steps, seed, checkpoint_every, out, work),
        Cmd::Test { args } => {
            setup::run()?;
            let status = Command::new(env!("CARGO"))
                .args(["test", "--release", "--workspace", "--all-features"])
                .args(&args)
                .current_dir(workspace_root())
                .status()
                .context("could not start cargo test")?;
            if !status.success() {
                bail!("cargo test failed ({status})");
            }
            Ok(())
        }
    }
}

#[cfg(feature = "mujoco")]
fn train_expert(
    env: &str,
    steps: usize,
    seed: u64,
    checkpoint_every: f64,
    out: Option<std::path::PathBuf>,
    work: Option<std::path::PathBuf>,
) -> Result<()> {
    use tag_bench::expert;
    let kind = expert::parse_env(env)?;
    if !(checkpoint_every.is_finite() && checkpoint_every >= 0.0) {
        bail!("--checkpoint-every {checkpoint_every}: give a number of seconds >= 0");
    }
    let root = workspace_root();
    let name = expert::env_name(kind);
    let work = work.unwrap_or_else(|| root.join("target/experts").join(name));
    // One run per work directory (its checkpoint and records).
    let _lock = tag_bench::ResultsLock::acquire(&work)?;
    let log_path = work.join("train.log");
    log_to(&log_path)?;
    eprintln!(
        "training the {name} expert; progress in {}",
        log_path.display()
    );
    let out = out.unwrap_or_else(|| root.join("data/experts"));
    let report = expert::train_expert(&expert::ExpertOptions {
        env: kind,
        steps,
        seed,
        out: out.clone(),
        work,
        checkpoint_every_s: checkpoint_every,
        git_commit: tag_bench::provenance::git_commit(&root),
        command: format!(
            "cargo xtask-mujoco train-expert --env {name} --steps {steps} --seed {seed}"
        ),
    })?;
    println!(
        "{}: {} env steps in {:.0} s of training; the expert (epoch {}'s actor) over 10 deterministic \
         episodes {:.1} ± {:.1} (target {}); written to {}",
        report.env,
        report.env_steps,
        report.training_wall_time_s,
        report.selected_epoch.0,
        report.evaluation_mean,
        report.evaluation_std,
        report.target,
        out.display()
    );
    Ok(())
}

#[cfg(not(feature = "mujoco"))]
fn train_expert(
    _env: &str,
    _steps: usize,
    _seed: u64,
    _checkpoint_every: f64,
    _out: Option<std::path::PathBuf>,
    _work: Option<std::path::PathBuf>,
) -> Result<()> {
    bail!(
        "this xtask was built without MuJoCo: run `cargo xtask setup`, then `cargo xtask-mujoco train-expert ...`"
    )
}

/// Sends the `tracing` events (ours and the libraries') to `path`, appended, without colour codes.
fn log_to(path: &std::path::Path) -> Result<()> {
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .with_context(|| format!("opening {}", path.display()))?;
    let _ = tracing_subscriber::fmt()
        .with_writer(std::sync::Mutex::new(log))
        .with_ansi(false)
        .try_init();
    Ok(())
}

/// The workspace root: the parent of this crate's manifest directory.
pub fn workspace_root() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("xtask lives one level below the workspace root")
        .to_path_buf()
}
