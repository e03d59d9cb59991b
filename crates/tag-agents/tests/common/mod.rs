//! What the sparse-reach tests share: each learner at the tables' sizes, the paper's guided policy around the GP
//! teacher fitted on the committed demonstrations, one training run, and how a run is compared and printed.
//! `examples/sparse_reach_curves.rs` includes this file too.

#![allow(dead_code)] // each includer uses a part

use std::path::Path;

use tag_agents::{
    Agent, Ddpg, DdpgConfig, EpochRecord, Guide, Ppo, PpoConfig, Sac, SacConfig, Td3, Td3Config,
    TrainConfig, TrainOptions, Vpg, VpgConfig, train,
};
use tag_envs::{Demonstrations, Env};
use tag_policy::{GpTeacher, GpTeacherConfig, GuidedParams, GuidedPolicy, RewardShaping};

/// The GP teacher (`GpTeacherConfig::default()`) fitted on `data/demos/sparse-reach-L{size}.jsonl`, inside a
/// guided policy with the paper's β = 0.5, T_gp = 0.04, T_r = 80 and our δ = 0.1, its ξ stream seeded with
/// `seed`. The fit runs on one rayon thread: with more, tag-gp's fit is not bit-reproducible from run to run
/// (measured 01:09 UTC 2026-12-13), and a seed must fix the whole run.
pub fn sparse_reach_guide(size: u32, seed: u64) -> GuidedPolicy<GpTeacher> {
    let demos = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(format!("../../data/demos/sparse-reach-L{size}.jsonl"));
    let demos = Demonstrations::load(&demos).unwrap();
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let teacher = one
        .install(|| GpTeacher::fit(&demos, &GpTeacherConfig::default()))
        .unwrap();
    GuidedPolicy::new(
        teacher,
        &GuidedParams::paper_sparse_reach(0.1),
        vec![-1.0; 2],
        vec![1.0; 2],
        seed,
    )
    .unwrap()
}

/// The learners of Table I, and TD3.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Learner {
    Vpg,
    Ppo,
    Ddpg,
    Sac,
    Td3,
}

impl Learner {
    pub const ALL: [Learner; 5] = [
        Learner::Vpg,
        Learner::Ppo,
        Learner::Ddpg,
        Learner::Sac,
        Learner::Td3,
    ];

    /// Parses `vpg`, `ppo`, `ddpg`, `sac` or `td3`.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL
            .into_iter()
            .find(|l| format!("{l:?}").eq_ignore_ascii_case(s))
    }

    /// DDPG, SAC and TD3: eq. 24 shapes their rewards under a teacher.
    pub fn value_based(self) -> bool {
        matches!(self, Learner::Ddpg | Learner::Sac | Learner::Td3)
    }
}

/// The learner at the tables' sizes for sparse-reach (4-D observations, 2-D actions in [−1, 1]²): SAC, DDPG and
/// TD3 64-64, batch 64, warm-up 200 (TD3's own settings at their defaults); VPG and PPO their defaults (64-64)
/// with one rollout of `steps` per epoch.
pub fn learner(l: Learner, steps: usize, seed: u64) -> Box<dyn Agent> {
    let (obs, low, high) = (4, &[-1.0; 2], &[1.0; 2]);
    let ddpg = DdpgConfig {
        hidden: vec![64, 64],
        batch_size: 64,
        warmup_steps: 200,
        seed,
        ..DdpgConfig::default()
    };
    match l {
        Learner::Vpg => Box::new(
            Vpg::new(
                obs,
                low,
                high,
                VpgConfig {
                    rollout_steps: steps,
                    seed,
                    ..VpgConfig::default()
                },
            )
            .unwrap(),
        ),
        Learner::Ppo => Box::new(
            Ppo::new(
                obs,
                low,
                high,
                PpoConfig {
                    rollout_steps: steps,
                    seed,
                    ..PpoConfig::default()
                },
            )
            .unwrap(),
        ),
        Learner::Ddpg => Box::new(Ddpg::new(obs, low, high, ddpg).unwrap()),
        Learner::Td3 => Box::new(
            Td3::new(
                obs,
                low,
                high,
                Td3Config {
                    ddpg,
                    ..Td3Config::default()
                },
            )
            .unwrap(),
        ),
        Learner::Sac => Box::new(
            Sac::new(
                obs,
                low,
                high,
                SacConfig {
                    hidden: vec![64, 64],
                    batch_size: 64,
                    warmup_steps: 200,
                    seed,
                    ..SacConfig::default()
                },
            )
            .unwrap(),
        ),
    }
}

/// `epochs` epochs of 10 × 2L steps of `l` on sparse-reach L = `size` (10 evaluation episodes each); with
/// `guided`, the teacher of [`sparse_reach_guide`], and for the value-based learners the shaping c = 1 of eq. 24
/// (the loop never shapes a policy-based learner's rewards; their config leaves it unset).
pub fn run(l: Learner, size: u32, seed: u64, guided: bool, epochs: usize) -> Vec<EpochRecord> {
    let mut env = tag_envs::sparse_reach(size).unwrap();
    let mut test_env = tag_envs::sparse_reach(size).unwrap();
    let steps = 10 * env.max_episode_steps().unwrap();
    let mut agent = learner(l, steps, seed);
    let cfg = TrainConfig {
        epochs,
        steps_per_epoch: steps,
        eval_episodes: 10,
        train_seed: seed,
        shaping: l.value_based().then_some(RewardShaping { c: 1.0 }),
        ..TrainConfig::default()
    };
    let mut policy = sparse_reach_guide(size, seed);
    let guide: Option<&mut dyn Guide> = if guided { Some(&mut policy) } else { None };
    let mut records = Vec::new();
    train(
        agent.as_mut(),
        &mut env,
        TrainOptions::new(&mut test_env, &cfg, &mut records).guide(guide),
    )
    .unwrap();
    records
}

/// A run's numbers as bits: every evaluation return, guided ratio and loss mean, epoch by epoch.
pub fn key(rs: &[EpochRecord]) -> Vec<u64> {
    rs.iter()
        .flat_map(|r| {
            r.eval_returns
                .iter()
                .chain(&[r.guided_ratio])
                .chain(r.losses.iter().map(|(_, v)| v))
                .map(|x| x.to_bits())
                .collect::<Vec<_>>()
        })
        .collect()
}

/// Prints a run's curve: when it first reached 80 and held it, its evaluations and its guided share.
pub fn show(tag: &str, rs: &[EpochRecord]) {
    let first = rs.iter().position(|r| r.eval_mean >= 80.0);
    let stable = (0..rs.len()).find(|&i| rs[i..].iter().all(|r| r.eval_mean >= 80.0));
    println!(
        "{tag}: first epoch >= 80: {first:?}; >= 80 from epoch {stable:?} on; last {:.1}",
        rs.last().map_or(f64::NAN, |r| r.eval_mean)
    );
    println!(
        "{tag}: eval {:?}\n{tag}: guided % {:?}",
        rs.iter().map(|r| r.eval_mean.round()).collect::<Vec<_>>(),
        rs.iter()
            .map(|r| (r.guided_ratio * 100.0).round())
            .collect::<Vec<_>>(),
    );
}
