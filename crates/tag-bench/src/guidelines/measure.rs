//! Measuring the guidelines' tables on delayed MuJoCo (feature `mujoco`): recording the demonstrations of each
//! row and reading the teacher's guided ratio and confident share off them.

use std::path::Path;
use std::time::Instant;

use tag_envs::Demonstrations;
use tag_envs::mujoco::{Locomotion, delayed};
use tag_gp::{Family, LocalConfig};
use tag_policy::guidelines::{Reference, confident_share, random_hybrid, t_gp_guideline};
use tag_policy::{GpTeacher, GpTeacherConfig, GuidedParams, GuidedPolicy, KernelConfig, Teacher};

use super::{DatasetSizeTable, DemoRow, HELD_OUT_SEED, TgpTable, Way};
use crate::error::{BenchError, Result};
use crate::expert::{env_name, expert_path, record_demos};

/// The base seed of the committed demonstrations (`cargo xtask-mujoco demos`): episode i is reset with
/// seed + i, so every row's episodes are a prefix of the same stream.
pub const DEMO_SEED: u64 = 1_000_000;

/// Settings of the Appendix A measurement.
#[derive(Clone, Debug)]
pub struct DatasetSizeOptions {
    /// The env.
    pub kind: Locomotion,
    /// β, T_gp, δ (T_r is ignored: κ is −∞ for a random agent).
    pub beta: f64,
    /// T_gp.
    pub t_gp: f64,
    /// δ.
    pub delta: f64,
    /// The guided-ratio threshold.
    pub threshold: f64,
    /// Random-hybrid steps per row.
    pub steps: usize,
    /// Held-out expert episodes.
    pub held_out_episodes: usize,
    /// The pairs of a `spread` row.
    pub spread_pairs: usize,
    /// The m of each way, in order.
    pub rows: Vec<(Way, usize)>,
    /// The most pairs of an exact teacher.
    pub max_exact_pairs: usize,
    /// Seed of the hybrid's streams.
    pub seed: u64,
    /// The command, commit and machine, for the table.
    pub provenance: String,
}

/// Table IV's teacher (`data/experiments/table-4.toml`, `[tag.gp]`: Matérn 3/2, ARD), local above
/// `max_exact_pairs` pairs (the `local-gp` reading's leaves: `LocalConfig::default()`).
pub fn teacher_config(pairs: usize, max_exact_pairs: usize) -> GpTeacherConfig {
    GpTeacherConfig {
        kernel: KernelConfig {
            family: Family::Matern32,
            ard: true,
            ..KernelConfig::default()
        },
        local: (pairs > max_exact_pairs).then(LocalConfig::default),
        ..GpTeacherConfig::default()
    }
}

/// The demonstrations of a row: `spread` `spread_pairs` pairs over m episodes, or m whole episodes.
pub fn demos_of(
    kind: Locomotion,
    root: &Path,
    way: Way,
    m: usize,
    spread_pairs: usize,
) -> Result<Demonstrations> {
    let pairs = match way {
        Way::Spread => spread_pairs,
        Way::Whole => m * tag_envs::mujoco::MAX_EPISODE_STEPS,
    };
    record_demos(
        kind,
        &expert_path(root, kind),
        pairs,
        m,
        DEMO_SEED,
        "-",
        "guideline",
    )
}

/// `episodes` whole episodes of the expert on the delayed env from seeds [`HELD_OUT_SEED`] + i: states no
/// teacher was fitted on, where the confident share, the advice's cost and error, and Appendix C's
/// reference (episode 0) are read.
fn held_out(kind: Locomotion, root: &Path, episodes: usize) -> Result<Demonstrations> {
    record_demos(
        kind,
        &expert_path(root, kind),
        episodes * tag_envs::mujoco::MAX_EPISODE_STEPS,
        episodes,
        HELD_OUT_SEED,
        "-",
        "held out",
    )
}

fn bench_err(what: &str) -> impl Fn(tag_policy::PolicyError) -> BenchError + '_ {
    move |source| BenchError::Policy {
        cell: what.to_string(),
        source,
    }
}

/// The random hybrid's guided stats for `teacher` at (β, T_gp, δ), over `steps` steps of the delayed env.
fn hybrid(
    kind: Locomotion,
    teacher: GpTeacher,
    beta: f64,
    t_gp: f64,
    delta: f64,
    steps: usize,
    seed: u64,
) -> Result<(tag_policy::GuidedStats, GpTeacher)> {
    let what = format!("random hybrid on delayed {}", env_name(kind));
    let mut env = delayed(kind).map_err(|source| BenchError::Env {
        cell: what.clone(),
        source,
    })?;
    let space = tag_envs::Env::action_space(&env).clone();
    let params = GuidedParams {
        beta,
        t_gp,
        t_r: f64::INFINITY,
        delta: vec![delta],
    };
    let mut guided = GuidedPolicy::new(
        teacher,
        &params,
        space.low().to_vec(),
        space.high().to_vec(),
        seed,
    )
    .map_err(bench_err(&what))?;
    let stats = random_hybrid(
        &mut env,
        &mut guided,
        steps,
        1_000_000_000 + seed,
        seed ^ 0xB,
    )
    .map_err(bench_err(&what))?;
    Ok((stats, guided.teacher().clone()))
}

/// Appendix A on one robot: per row, fit the teacher, run the random hybrid, read the confident share and
/// the advice time on held-out expert episodes. The table is saved to `save_to` after every row (a killed
/// measurement keeps its finished rows), and `on_row` sees each row as it finishes.
pub fn dataset_size(
    root: &Path,
    o: &DatasetSizeOptions,
    save_to: &Path,
    mut on_row: impl FnMut(&DemoRow),
) -> Result<DatasetSizeTable> {
    let name = format!("delayed-{}", env_name(o.kind));
    let held_out = held_out(o.kind, root, o.held_out_episodes)?;
    let held_states: Vec<Vec<f64>> = held_out.states();
    let mut table = DatasetSizeTable {
        env: name.clone(),
        beta: o.beta,
        t_gp: o.t_gp,
        delta: o.delta,
        threshold: o.threshold,
        steps: o.steps,
        held_out_episodes: o.held_out_episodes,
        max_exact_pairs: o.max_exact_pairs,
        provenance: o.provenance.clone(),
        rows: Vec::new(),
    };
    for &(way, m) in &o.rows {
        let demos = demos_of(o.kind, root, way, m, o.spread_pairs)?;
        let what = format!("{name} {} m = {m}", way.name());
        let config = teacher_config(demos.len(), o.max_exact_pairs);
        let t = Instant::now();
        let teacher = GpTeacher::fit(&demos, &config).map_err(bench_err(&what))?;
        let fit_s = t.elapsed().as_secs_f64();
        let (stats, mut teacher) =
            hybrid(o.kind, teacher, o.beta, o.t_gp, o.delta, o.steps, o.seed)?;
        let confident_held_out =
            confident_share(&mut teacher, &held_states, o.t_gp).map_err(bench_err(&what))?;
        let mut a = vec![0.0; teacher.action_dim()];
        let t = Instant::now();
        for s in &held_states {
            teacher.advise_into(s, &mut a).map_err(bench_err(&what))?;
        }
        let advice_us = 1e6 * t.elapsed().as_secs_f64() / held_states.len().max(1) as f64;
        table.rows.push(DemoRow {
            way,
            m,
            episodes: demos.episodes.len(),
            pairs: demos.len(),
            local: config.local.is_some(),
            guided_ratio: stats.ratio(),
            confident_asked: stats.confident_share().unwrap_or(0.0),
            confident_held_out,
            fit_s,
            advice_us,
        });
        super::save(&table, save_to)?;
        on_row(table.rows.last().expect("a row was pushed"));
    }
    Ok(table)
}

/// Settings of the Appendix C measurement.
#[derive(Clone, Debug)]
pub struct TgpOptions {
    /// The noise levels η, in order.
    pub noise: Vec<f64>,
    /// A rollout succeeds with at least this fraction of the reference's return.
    pub return_fraction: f64,
    /// Seed of the noise.
    pub seed: u64,
    /// The command, commit and machine.
    pub provenance: String,
}

/// Appendix C on one robot with the teacher of `row` (of `table`, the Appendix A table): the held-out
/// expert episode on seed [`HELD_OUT_SEED`] rolled out on noisy inputs, then the random hybrid at the
/// chosen T_gp.
pub fn t_gp(
    kind: Locomotion,
    root: &Path,
    table: &DatasetSizeTable,
    row: &DemoRow,
    spread_pairs: usize,
    o: &TgpOptions,
) -> Result<TgpTable> {
    let name = format!("delayed-{}", env_name(kind));
    let what = format!("{name} {} m = {}", row.way.name(), row.m);
    let demos = demos_of(kind, root, row.way, row.m, spread_pairs)?;
    let config = teacher_config(demos.len(), table.max_exact_pairs);
    let mut teacher = GpTeacher::fit(&demos, &config).map_err(bench_err(&what))?;
    let held_out = held_out(kind, root, table.held_out_episodes)?;
    let reference = Reference::first_episode(&held_out).map_err(bench_err(&what))?;
    // Each state dimension's noise in its own units: η times the demonstrations' std there.
    let states = demos.states();
    let n = states.len().max(1) as f64;
    let dim = demos.state_dim;
    let mean: Vec<f64> = (0..dim)
        .map(|d| states.iter().map(|s| s[d]).sum::<f64>() / n)
        .collect();
    let std: Vec<f64> = (0..dim)
        .map(|d| (states.iter().map(|s| (s[d] - mean[d]).powi(2)).sum::<f64>() / n).sqrt())
        .collect();
    let mut env = delayed(kind).map_err(|source| BenchError::Env {
        cell: what.clone(),
        source,
    })?;
    let rows = t_gp_guideline(
        &mut env,
        &mut teacher,
        &reference,
        Some(&std),
        &o.noise,
        o.return_fraction,
        o.seed,
    )
    .map_err(bench_err(&what))?;
    let mut out = TgpTable {
        env: name,
        way: row.way,
        m: row.m,
        pairs: demos.len(),
        local: config.local.is_some(),
        return_fraction: o.return_fraction,
        reference_return: reference.episode_return,
        rows,
        guided_ratio_at_chosen: None,
        action_error_held_out: 0.0,
        action_error_confident: None,
        confident_held_out_at_chosen: None,
        provenance: o.provenance.clone(),
    };
    // The advice against the expert's own actions on the held-out episodes.
    let chosen = out.chosen();
    let (mut all, mut n_all, mut conf, mut n_conf, mut states_conf) =
        (0.0, 0usize, 0.0, 0usize, 0usize);
    let mut a = vec![0.0; teacher.action_dim()];
    for (s, expert) in held_out.states().iter().zip(held_out.actions()) {
        let v = teacher.advise_into(s, &mut a).map_err(bench_err(&what))?;
        let err: f64 = a.iter().zip(&expert).map(|(x, y)| (x - y).abs()).sum();
        all += err;
        n_all += a.len();
        if let (Some(v), Some(t)) = (v, chosen)
            && v < t
        {
            conf += err;
            n_conf += a.len();
            states_conf += 1;
        }
    }
    out.action_error_held_out = all / n_all.max(1) as f64;
    out.action_error_confident = (n_conf > 0).then(|| conf / n_conf as f64);
    out.confident_held_out_at_chosen =
        chosen.map(|_| states_conf as f64 / held_out.len().max(1) as f64);
    if let Some(t_gp) = out.chosen() {
        let (stats, _) = hybrid(
            kind,
            teacher,
            table.beta,
            t_gp,
            table.delta,
            table.steps,
            o.seed,
        )?;
        out.guided_ratio_at_chosen = Some(stats.ratio());
    }
    Ok(out)
}
