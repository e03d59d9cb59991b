//! `cargo xtask guideline-dataset-size` (Appendix A) and `cargo xtask guideline-t-gp` (Appendix C): thin
//! wrappers around `tag_policy::guidelines` (sparse-reach) and `tag_bench::guidelines` (delayed MuJoCo).

use anyhow::{Context, Result};
use tag_envs::{Demonstrations, SparseReachExpert, sparse_reach};
use tag_policy::guidelines::{self, DatasetSizeConfig};
use tag_policy::{GpTeacher, GpTeacherConfig, GuidedParams};

use crate::workspace_root;

/// Appendix A on sparse-reach of size `size`: prints m against the guided ratio.
pub fn dataset_size(
    size: u32,
    threshold: f64,
    steps: usize,
    max_trajectories: usize,
    seed: u64,
    run_all: bool,
) -> Result<()> {
    let mut env = sparse_reach(size)?;
    let cfg = DatasetSizeConfig {
        teacher: GpTeacherConfig::default(),
        guided: GuidedParams::paper_sparse_reach(0.05),
        ratio_threshold: threshold,
        max_trajectories,
        steps,
        seed,
        run_all,
    };
    let rows = guidelines::dataset_size_guideline(&mut env, &mut SparseReachExpert, &cfg)?;
    println!(
        "Appendix A, sparse-reach L = {size}: teacher on m expert trajectories + uniform random policy"
    );
    println!(
        "(beta = {}, T_gp = {}, {steps} steps per m, threshold {:.0} %, seed {seed})\n",
        cfg.guided.beta,
        cfg.guided.t_gp,
        threshold * 100.0
    );
    println!("| m | pairs | guided ratio | fitted length-scales |\n|---|---|---|---|");
    for r in &rows {
        let ls: Vec<String> = r.length_scales.iter().map(|l| format!("{l:.3}")).collect();
        println!(
            "| {} | {} | {:.3} | {} |",
            r.trajectories,
            r.pairs,
            r.guided_ratio,
            ls.join(", ")
                + if r.degenerate {
                    " (degenerate: at the upper bound)"
                } else {
                    ""
                }
        );
    }
    match rows
        .iter()
        .find(|r| r.guided_ratio >= threshold && !r.degenerate)
    {
        Some(r) => println!(
            "\nsuggested number of trajectories: {} ({} pairs)",
            r.trajectories, r.pairs
        ),
        None => println!("\nno m up to {max_trajectories} reached the threshold"),
    }
    Ok(())
}

/// Appendix C on sparse-reach of size `size`: prints the noise level against rollout success and σ².
pub fn t_gp(size: u32, noise: &[f64], return_fraction: f64, seed: u64) -> Result<()> {
    let path = workspace_root().join(format!("data/demos/sparse-reach-L{size}.jsonl"));
    let demos = Demonstrations::load(&path)
        .with_context(|| format!("run `cargo xtask demos` to create {}", path.display()))?;
    let mut teacher = GpTeacher::fit(&demos, &GpTeacherConfig::default())?;
    let mut env = sparse_reach(size)?;
    let reference = guidelines::Reference::first_episode(&demos)?;
    let rows = guidelines::t_gp_guideline(
        &mut env,
        &mut teacher,
        &reference,
        None,
        noise,
        return_fraction,
        seed,
    )?;
    println!(
        "Appendix C, sparse-reach L = {size}: the teacher rolls out demonstration episode 0 on noisy states"
    );
    println!(
        "(success: terminates like the expert with >= {:.0} % of its return; seed {seed})\n",
        return_fraction * 100.0
    );
    println!(
        "| noise std | success | return | mean sigma^2 | max sigma^2 |\n|---|---|---|---|---|"
    );
    for r in &rows {
        println!(
            "| {:.3} | {} | {:.2} | {:.5} | {:.5} |",
            r.noise, r.success, r.episode_return, r.mean_sigma2, r.max_sigma2
        );
    }
    match guidelines::t_gp_upper_bound(&rows) {
        Some(b) => println!(
            "\nupper bound for T_gp (mean sigma^2 at the first failing noise level): {b:.5}"
        ),
        None => println!(
            "\nthe teacher succeeded at every noise level tried: no upper bound found; try larger noise"
        ),
    }
    Ok(())
}

/// Appendix A on a delayed MuJoCo robot (`delayed-hopper`, …): Table IV's teacher on 1000 pairs spread over m
/// episodes and on m whole episodes, each row's random hybrid, held-out confidence and costs; prints the table
/// and writes it to `data/guidelines/<env>-dataset-size.json` after every row.
#[cfg(feature = "mujoco")]
pub fn mujoco_dataset_size(
    env: &str,
    threshold: f64,
    steps: usize,
    spread: &[usize],
    whole: &[usize],
    max_exact_pairs: usize,
    seed: u64,
) -> Result<()> {
    use tag_bench::guidelines::{self as g, Way};
    let kind = mujoco_kind(env)?;
    let root = workspace_root();
    if !(threshold > 0.0 && threshold <= 1.0) || steps == 0 {
        anyhow::bail!("--threshold must lie in (0, 1] and --steps be at least 1");
    }
    let mut rows: Vec<(Way, usize)> = spread.iter().map(|&m| (Way::Spread, m)).collect();
    rows.extend(whole.iter().map(|&m| (Way::Whole, m)));
    if let Some(&(w, m)) = rows.iter().find(|(_, m)| *m == 0 || *m > 1000) {
        anyhow::bail!("--{} {m}: give m between 1 and 1000", w.name());
    }
    let spread_arg = spread
        .iter()
        .map(usize::to_string)
        .collect::<Vec<_>>()
        .join(",");
    let whole_arg = whole
        .iter()
        .map(usize::to_string)
        .collect::<Vec<_>>()
        .join(",");
    let command = format!(
        "cargo xtask-mujoco guideline-dataset-size --env {env} --threshold {threshold} --steps {steps} \
         --spread {spread_arg} --whole {whole_arg} --max-exact-pairs {max_exact_pairs} --seed {seed}"
    );
    let options = g::DatasetSizeOptions {
        kind,
        beta: TABLE_4_BETA,
        t_gp: TABLE_4_T_GP,
        delta: TABLE_4_DELTA,
        threshold,
        steps,
        held_out_episodes: 5,
        spread_pairs: 1000,
        rows,
        max_exact_pairs,
        seed,
        provenance: provenance(&root, &command),
    };
    let path = g::table_path(&root, env, "dataset-size");
    let table = g::dataset_size(&root, &options, &path, |r| {
        eprintln!(
            "{env} {} m = {}: {} pairs, guided {:.2} %, held-out confident {:.1} %, fit {:.0} s",
            r.way.name(),
            r.m,
            r.pairs,
            100.0 * r.guided_ratio,
            100.0 * r.confident_held_out,
            r.fit_s
        );
    })?;
    println!("Appendix A, {env}\n\n{}", table.markdown());
    println!("written: {}", path.display());
    Ok(())
}

/// Appendix C on a delayed MuJoCo robot with the teacher of the row that Appendix A chose
/// (`data/guidelines/<env>-dataset-size.json`); writes `data/guidelines/<env>-t-gp.json`.
#[cfg(feature = "mujoco")]
pub fn mujoco_t_gp(env: &str, noise: &[f64], return_fraction: f64, seed: u64) -> Result<()> {
    use tag_bench::guidelines::{self as g, DatasetSizeTable};
    let kind = mujoco_kind(env)?;
    let root = workspace_root();
    let a_path = g::table_path(&root, env, "dataset-size");
    let table: DatasetSizeTable = g::load(&a_path).with_context(|| {
        format!("run `cargo xtask-mujoco guideline-dataset-size --env {env}` first")
    })?;
    let row = table
        .chosen()
        .with_context(|| format!("{}: no rows", a_path.display()))?
        .clone();
    let noise_arg = noise
        .iter()
        .map(f64::to_string)
        .collect::<Vec<_>>()
        .join(",");
    let command = format!(
        "cargo xtask-mujoco guideline-t-gp --env {env} --noise {noise_arg} --return-fraction {return_fraction} \
         --seed {seed}"
    );
    let options = g::TgpOptions {
        noise: noise.to_vec(),
        return_fraction,
        seed,
        provenance: provenance(&root, &command),
    };
    let out = g::t_gp(kind, &root, &table, &row, 1000, &options)?;
    let path = g::table_path(&root, env, "t-gp");
    g::save(&out, &path)?;
    println!("Appendix C, {env}\n\n{}", out.markdown());
    println!("written: {}", path.display());
    Ok(())
}

#[cfg(not(feature = "mujoco"))]
pub fn mujoco_dataset_size(
    env: &str,
    _threshold: f64,
    _steps: usize,
    _spread: &[usize],
    _whole: &[usize],
    _max_exact_pairs: usize,
    _seed: u64,
) -> Result<()> {
    mujoco_kind(env).map(|_| ())
}

#[cfg(not(feature = "mujoco"))]
pub fn mujoco_t_gp(env: &str, _noise: &[f64], _return_fraction: f64, _seed: u64) -> Result<()> {
    mujoco_kind(env).map(|_| ())
}

/// Table IV's gates (`data/experiments/table-4.toml`, `[tag]`): β and T_gp the paper's (Section V-A-2), δ ours.
#[cfg(feature = "mujoco")]
const TABLE_4_BETA: f64 = 0.5;
#[cfg(feature = "mujoco")]
const TABLE_4_T_GP: f64 = 0.0025;
#[cfg(feature = "mujoco")]
const TABLE_4_DELTA: f64 = 0.1;

#[cfg(feature = "mujoco")]
fn mujoco_kind(env: &str) -> Result<tag_envs::mujoco::Locomotion> {
    let robot = env.strip_prefix("delayed-").with_context(|| {
        format!("--env {env}: give sparse-reach, delayed-hopper, delayed-walker2d or delayed-halfcheetah")
    })?;
    Ok(tag_bench::expert::parse_env(robot)?)
}

#[cfg(not(feature = "mujoco"))]
fn mujoco_kind(env: &str) -> Result<()> {
    if env.strip_prefix("delayed-").is_none() {
        anyhow::bail!(
            "--env {env}: give sparse-reach, delayed-hopper, delayed-walker2d or delayed-halfcheetah"
        );
    }
    anyhow::bail!(
        "--env {env} needs the MuJoCo build: run `cargo xtask setup`, then `cargo xtask-mujoco ...`"
    )
}

/// The command, the commit and the machine, for a table's provenance.
#[cfg(feature = "mujoco")]
fn provenance(root: &std::path::Path, command: &str) -> String {
    let machine = tag_bench::provenance::Machine::here(root);
    format!(
        "`{command}` at {} on {}",
        tag_bench::provenance::git_commit(root),
        machine.describe()
    )
}
