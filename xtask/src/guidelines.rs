//! `cargo xtask guideline-dataset-size` (Appendix A) and `cargo xtask guideline-t-gp` (Appendix C) on
//! sparse-reach: thin wrappers around `tag_policy::guidelines`.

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
    let rows =
        guidelines::t_gp_guideline(&mut env, &mut teacher, &demos, noise, return_fraction, seed)?;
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
