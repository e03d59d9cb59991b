//! The appendix guidelines as library functions: dataset size (Appendix A) and the T_gp calibration
//! (Appendix C). `cargo xtask guideline-dataset-size` and `cargo xtask guideline-t-gp` print their tables.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};
use tag_envs::{Demonstrations, Env, Expert};
use tag_gp::Kernel;

use crate::error::{PolicyError, Result};
use crate::guided::{GuidedParams, GuidedPolicy, GuidedStats};
use crate::teacher::{GpTeacher, GpTeacherConfig, Teacher};

/// One row of the Appendix A table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetSizeRow {
    /// Demonstration trajectories the teacher was fitted on.
    pub trajectories: usize,
    /// State–action pairs in them.
    pub pairs: usize,
    /// Share of the random policy's steps that the teacher guided.
    pub guided_ratio: f64,
    /// The fitted length-scale of each action component's GP.
    pub length_scales: Vec<f64>,
    /// A length-scale sits on its upper bound: the GP fitted a constant (e.g. one trajectory with one
    /// action) and is confident everywhere, which says nothing about generalisation. Such a row never stops
    /// the search.
    pub degenerate: bool,
}

/// Settings of the Appendix A guideline.
#[derive(Clone, Debug)]
pub struct DatasetSizeConfig {
    /// How the teacher is fitted.
    pub teacher: GpTeacherConfig,
    /// β and T_gp of the hybrid (T_r is ignored: a random policy is always below it).
    pub guided: GuidedParams,
    /// Stop at the first m whose guided ratio reaches this (the paper: 20 %).
    pub ratio_threshold: f64,
    /// Largest m tried.
    pub max_trajectories: usize,
    /// Env steps of the hybrid per m.
    pub steps: usize,
    /// Seed of the demonstrations (episode i uses seed + i), the hybrid and the random policy.
    pub seed: u64,
    /// Keep going after the threshold is reached (to see the whole curve).
    pub run_all: bool,
}

/// Appendix A: for m = 1, 2, … fits the teacher on m expert trajectories, runs the hybrid of it with a
/// uniformly random policy (eq. 16 with κ = −∞) for `steps` steps, and records the guided ratio; stops at the
/// first m whose ratio reaches the threshold (that m is the suggested n) or at `max_trajectories`.
pub fn dataset_size_guideline<E: Env + ?Sized, X: Expert + ?Sized>(
    env: &mut E,
    expert: &mut X,
    cfg: &DatasetSizeConfig,
) -> Result<Vec<DatasetSizeRow>> {
    if cfg.max_trajectories == 0 || cfg.steps == 0 {
        return Err(PolicyError::InvalidParameter {
            name: "max_trajectories/steps",
            value: 0.0,
            hint: "try at least one trajectory and one step",
        });
    }
    let max_steps = env.max_episode_steps().unwrap_or(1000);
    // Record enough pairs for max_trajectories whole episodes, then keep whole episodes only.
    let all = Demonstrations::record(
        env,
        expert,
        cfg.max_trajectories * max_steps,
        cfg.seed,
        "",
        "dataset_size_guideline",
    )?;
    let (low, high) = (
        env.action_space().low().to_vec(),
        env.action_space().high().to_vec(),
    );
    let mut rows = Vec::new();
    for m in 1..=cfg.max_trajectories.min(all.episodes.len()) {
        let mut demos = all.clone();
        demos.episodes.truncate(m);
        let teacher = GpTeacher::fit(&demos, &cfg.teacher)?;
        let length_scales: Vec<f64> = teacher
            .model()
            .gps()
            .iter()
            .flat_map(|g| g.kernel().length_scales())
            .collect();
        let upper = teacher
            .model()
            .gps()
            .iter()
            .flat_map(|g| g.kernel().bounds())
            .map(|b| b.1.exp())
            .fold(f64::INFINITY, f64::min);
        let degenerate = length_scales.iter().any(|&l| l >= 0.99 * upper);
        let mut guided = GuidedPolicy::new(
            teacher,
            &cfg.guided,
            low.clone(),
            high.clone(),
            cfg.seed ^ 0xA,
        )?;
        let stats = random_hybrid(
            env,
            &mut guided,
            cfg.steps,
            cfg.seed.wrapping_add(10_000),
            cfg.seed ^ 0xB,
        )?;
        let row = DatasetSizeRow {
            trajectories: m,
            pairs: demos.len(),
            guided_ratio: stats.ratio(),
            length_scales,
            degenerate,
        };
        let done = row.guided_ratio >= cfg.ratio_threshold && !row.degenerate && !cfg.run_all;
        rows.push(row);
        if done {
            break;
        }
    }
    Ok(rows)
}

/// Appendix A's step 2: the hybrid of `guided` (eq. 16) with a uniformly random agent runs `steps` env steps,
/// from `env.reset(reset_seed)` (later episodes continue the env's own seeding); the agent's actions are drawn
/// from a ChaCha8 stream seeded with `agent_seed`. κ is −∞ (a random agent's test return is below any T_r), so
/// the returned counts are the ξ < β and σ²(s) < T_gp gates alone: TAG-SAC's uniform warm-up under eq. 16.
pub fn random_hybrid<E: Env + ?Sized, T: Teacher>(
    env: &mut E,
    guided: &mut GuidedPolicy<T>,
    steps: usize,
    reset_seed: u64,
    agent_seed: u64,
) -> Result<GuidedStats> {
    let (low, high) = (
        env.action_space().low().to_vec(),
        env.action_space().high().to_vec(),
    );
    let before = guided.stats();
    let mut rng = ChaCha8Rng::seed_from_u64(agent_seed);
    let mut obs = env.reset(Some(reset_seed))?;
    for _ in 0..steps {
        let d = guided.decide(&obs, f64::NEG_INFINITY, |_| {
            Ok::<_, PolicyError>(
                (0..low.len())
                    .map(|i| rng.random_range(low[i]..=high[i]))
                    .collect(),
            )
        })?;
        let step = env.step(&d.action)?;
        obs = if step.done() {
            env.reset(None)?
        } else {
            step.obs
        };
    }
    let after = guided.stats();
    Ok(GuidedStats {
        steps: after.steps - before.steps,
        guided: after.guided - before.guided,
        asked: after.asked - before.asked,
    })
}

/// The share of `states` on which the teacher is confident, σ²(s) < `t_gp` (eq. 16's gate); 0 for no states.
pub fn confident_share<T: Teacher + ?Sized>(
    teacher: &mut T,
    states: &[Vec<f64>],
    t_gp: f64,
) -> Result<f64> {
    let mut a = vec![0.0; teacher.action_dim()];
    let mut n = 0usize;
    for s in states {
        if let Some(v) = teacher.advise_gated(s, t_gp, &mut a)? {
            n += usize::from(v < t_gp);
        }
    }
    Ok(n as f64 / states.len().max(1) as f64)
}

/// The demonstration an Appendix C rollout tries to reproduce: its start (reset seed), its return and whether
/// it ended by termination.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Reference {
    /// Reset seed of the episode's start.
    pub seed: u64,
    /// The episode's (full, undelayed) return.
    pub episode_return: f64,
    /// The episode ended by termination, not by its time limit.
    pub terminated: bool,
}

impl Reference {
    /// Episode 0 of `demos` (its recorded seed, full return and ending).
    pub fn first_episode(demos: &Demonstrations) -> Result<Self> {
        let ep = demos
            .episodes
            .first()
            .ok_or_else(|| PolicyError::Demonstrations("no episodes".into()))?;
        let seed = ep
            .seed
            .ok_or_else(|| PolicyError::Demonstrations("episode 0 has no recorded seed".into()))?;
        Ok(Self {
            seed,
            episode_return: ep.episode_return(),
            terminated: ep.terminated,
        })
    }
}

/// One row of the Appendix C table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TgpRow {
    /// Standard deviation η of the Gaussian noise added to the teacher's input.
    pub noise: f64,
    /// Whether the teacher, acting on noisy states, still reproduced the demonstration (see
    /// [`t_gp_guideline`]).
    pub success: bool,
    /// Return of the noisy rollout.
    pub episode_return: f64,
    /// Mean σ²(s + noise) the teacher reported along the rollout.
    pub mean_sigma2: f64,
    /// Largest σ²(s + noise) along the rollout.
    pub max_sigma2: f64,
}

/// Appendix C: the teacher rolls out the `reference` demonstration from its start (its seed), acting on
/// s + η · scale ⊙ N(0, I) for growing η (`scale`: one factor per state dimension, e.g. the demonstrations'
/// per-dimension std; `None`: 1 in every dimension); a rollout fails when it does not reach the reference's
/// outcome (terminated as the expert did) with at least `return_fraction` of its return. The σ² shown at the
/// first failing η bounds T_gp from above. One rollout per η; the table stops at the first failure.
pub fn t_gp_guideline<E: Env + ?Sized>(
    env: &mut E,
    teacher: &mut GpTeacher,
    reference: &Reference,
    scale: Option<&[f64]>,
    noise_levels: &[f64],
    return_fraction: f64,
    seed: u64,
) -> Result<Vec<TgpRow>> {
    let dim = env.observation_space().dim();
    let ones = vec![1.0; dim];
    let scale = scale.unwrap_or(&ones);
    if scale.len() != dim {
        return Err(PolicyError::DimensionMismatch {
            what: "Appendix C noise scale",
            expected: dim,
            got: scale.len(),
        });
    }
    if let Some(&bad) = scale.iter().find(|v| !(v.is_finite() && **v >= 0.0)) {
        return Err(PolicyError::InvalidParameter {
            name: "noise scale",
            value: bad,
            hint: "each state dimension's noise factor must be finite and >= 0",
        });
    }
    let (start_seed, target) = (reference.seed, reference.episode_return);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut rows = Vec::new();
    for &eta in noise_levels {
        if !(eta.is_finite() && eta >= 0.0) {
            return Err(PolicyError::InvalidParameter {
                name: "noise level",
                value: eta,
                hint: "noise levels must be finite and >= 0",
            });
        }
        let normal =
            Normal::new(0.0, eta.max(1e-300)).map_err(|_| PolicyError::InvalidParameter {
                name: "noise level",
                value: eta,
                hint: "noise levels must be finite and >= 0",
            })?;
        let max_steps = env.max_episode_steps().unwrap_or(1_000_000);
        let run =
            crate::rollout::teacher_episode(teacher, env, Some(start_seed), max_steps, |obs| {
                obs.iter()
                    .zip(scale)
                    .map(|(v, c)| {
                        if eta > 0.0 {
                            v + c * normal.sample(&mut rng)
                        } else {
                            *v
                        }
                    })
                    .collect()
            })?;
        if run.unadvised > 0 {
            return Err(PolicyError::Demonstrations(
                "the GP teacher gave no advice".into(),
            ));
        }
        let (ret, terminated) = (run.ret, run.terminated);
        let n = run.sigma2.len().max(1);
        let sum_s2: f64 = run.sigma2.iter().sum();
        let max_s2 = run.sigma2.iter().copied().fold(0.0f64, f64::max);
        let success = terminated == reference.terminated && ret >= return_fraction * target;
        rows.push(TgpRow {
            noise: eta,
            success,
            episode_return: ret,
            mean_sigma2: sum_s2 / n as f64,
            max_sigma2: max_s2,
        });
        if !success {
            break;
        }
    }
    Ok(rows)
}

/// The Appendix C upper bound on T_gp from a table: the mean σ² at the first failing noise level.
pub fn t_gp_upper_bound(rows: &[TgpRow]) -> Option<f64> {
    rows.iter().find(|r| !r.success).map(|r| r.mean_sigma2)
}
