//! TAG-SAC on sparse-reach L = 10 with the GP teacher fitted on the committed 50 demonstration pairs.

mod common;

use tag_agents::{EpochRecord, Guide, Sac, SacConfig, TrainConfig, TrainOptions, train};
use tag_envs::Env;
use tag_policy::RewardShaping;

fn run(seed: u64, guided: bool, epochs: usize) -> Vec<EpochRecord> {
    let mut env = tag_envs::sparse_reach(10).unwrap();
    let mut test_env = tag_envs::sparse_reach(10).unwrap();
    let space = env.action_space().clone();
    let obs_dim = env.observation_space().dim();
    let sac_cfg = SacConfig {
        hidden: vec![64, 64],
        batch_size: 64,
        warmup_steps: 200,
        seed,
        ..SacConfig::default()
    };
    let mut sac = Sac::new(obs_dim, space.low(), space.high(), sac_cfg).unwrap();
    let cfg = TrainConfig {
        epochs,
        steps_per_epoch: 10 * env.max_episode_steps().unwrap(),
        eval_episodes: 10,
        train_seed: seed,
        shaping: Some(RewardShaping { c: 1.0 }),
        ..TrainConfig::default()
    };
    let mut policy = common::sparse_reach_guide(10, seed);
    let guide: Option<&mut dyn Guide> = if guided { Some(&mut policy) } else { None };
    let mut records = Vec::new();
    train(
        &mut sac,
        &mut env,
        TrainOptions::new(&mut test_env, &cfg, &mut records).guide(guide),
    )
    .unwrap();
    records
}

#[test]
fn tag_sac_same_seed_bit_identical() {
    let key = |rs: &[EpochRecord]| {
        rs.iter()
            .flat_map(|r| {
                r.eval_returns
                    .iter()
                    .chain(&[r.guided_ratio])
                    .map(|x| x.to_bits())
                    .collect::<Vec<_>>()
            })
            .collect::<Vec<_>>()
    };
    let (a, b) = (run(1, true, 3), run(1, true, 3));
    assert_eq!(key(&a), key(&b));
    assert!(a.iter().any(|r| r.guided_ratio > 0.0));
}

/// Budget: 30 epochs of 10 × 20 = 200 steps (6000 env steps), SAC 64-64, batch 64, warm-up 200, δ = 0.1,
/// c = 1. Threshold: some evaluation (10 episodes) within the budget ≥ 80 ("reaches": the target set for this test).
/// Measured (seed 0, our Adam, 2026-12-13): 9 after epoch 0, 98 in epochs 19–23, then a decline to 56 at
/// epoch 29 once the T_r gate has switched the teacher off (reported in `docs/agents.md`, not tuned away;
/// unguided SAC declines the same way, as the paper describes for SAC in Fig. 6). ≈ 20–50 s.
#[test]
fn tag_sac_reaches_80_on_sparse_reach_10() {
    let rs = run(0, true, 30);
    println!(
        "eval {:?} guided % {:?}",
        rs.iter().map(|r| r.eval_mean.round()).collect::<Vec<_>>(),
        rs.iter()
            .map(|r| (r.guided_ratio * 100.0).round())
            .collect::<Vec<_>>(),
    );
    let best = rs
        .iter()
        .map(|r| r.eval_mean)
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(best >= 80.0, "best eval mean {best} (threshold 80)");
    assert!(rs[0].eval_mean < 50.0, "epoch 0 should not have solved it");
    // The teacher was followed in epoch 0 (κ = −∞) ...
    assert!(rs[0].guided_ratio > 0.0);
    // ... and never in an epoch that follows an evaluation with κ ≥ T_r = 80 (eq. 16's gate).
    for w in rs.windows(2) {
        if w[0].eval_mean >= 80.0 {
            assert_eq!(w[1].guided_ratio, 0.0, "epoch {}", w[1].epoch);
        }
    }
}
