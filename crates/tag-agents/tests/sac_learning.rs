//! SAC: bit-identical runs for one seed, and learning on Pendulum-v1 (Gymnasium dynamics).

use tag_agents::{EpochRecord, Sac, SacConfig, TrainConfig, TrainOptions, train};
use tag_envs::Env;

fn run(seed: u64, sac_cfg: SacConfig, cfg: &TrainConfig) -> Vec<EpochRecord> {
    let mut env = tag_envs::pendulum().unwrap();
    let mut test_env = tag_envs::pendulum().unwrap();
    let space = env.action_space().clone();
    let obs_dim = env.observation_space().dim();
    let mut sac = Sac::new(
        obs_dim,
        space.low(),
        space.high(),
        SacConfig { seed, ..sac_cfg },
    )
    .unwrap();
    let mut records = Vec::new();
    train(
        &mut sac,
        &mut env,
        TrainOptions::new(&mut test_env, cfg, &mut records),
    )
    .unwrap();
    records
}

#[test]
fn same_seed_bit_identical_eval_returns() {
    let sac = SacConfig {
        hidden: vec![32, 32],
        batch_size: 32,
        warmup_steps: 200,
        ..SacConfig::default()
    };
    let cfg = TrainConfig {
        epochs: 2,
        steps_per_epoch: 400,
        eval_episodes: 2,
        train_seed: 5,
        ..TrainConfig::default()
    };
    let bits = |rs: &[EpochRecord]| {
        rs.iter()
            .flat_map(|r| r.eval_returns.iter().map(|x| x.to_bits()))
            .collect::<Vec<_>>()
    };
    let a = run(1, sac.clone(), &cfg);
    let b = run(1, sac.clone(), &cfg);
    let c = run(2, sac, &cfg);
    assert_eq!(bits(&a), bits(&b));
    assert_ne!(bits(&a), bits(&c));
    let loss_bits = |rs: &[EpochRecord]| {
        rs.iter()
            .flat_map(|r| r.losses.iter().map(|(_, v)| v.to_bits()))
            .collect::<Vec<_>>()
    };
    assert_eq!(loss_bits(&a), loss_bits(&b));
    assert!(!a[1].losses.is_empty());
}

/// SAC learns Pendulum-v1: 10 epochs of 1000 steps (10 000 env steps, 9 000 gradient steps), 64-64 networks,
/// batch 64. Random play scores about −1200 to −1500; the last evaluation (10 episodes) must beat −300.
/// Measured (seed 0): −1469 after epoch 0, −206 after epoch 9, ≈ 25 s on 2 cores. See `docs/agents.md`.
#[test]
fn sac_learns_pendulum() {
    let records = run(0, pendulum_sac(), &pendulum_cfg());
    for r in &records {
        println!(
            "epoch {} steps {} eval {:.1} ± {:.1} alpha {:?} {:.1}s",
            r.epoch,
            r.env_steps,
            r.eval_mean,
            r.eval_std,
            r.losses.iter().find(|(n, _)| n == "alpha"),
            r.wall_time_s
        );
    }
    let first = records[0].eval_mean;
    let last = records.last().unwrap().eval_mean;
    assert!(
        first < -900.0,
        "an untrained actor should fail, got {first}"
    );
    assert!(last > -300.0, "last eval mean {last} (threshold -300)");
    assert_eq!(records.last().unwrap().env_steps, 10_000);
}

pub fn pendulum_sac() -> SacConfig {
    SacConfig {
        hidden: vec![64, 64],
        batch_size: 64,
        warmup_steps: 1000,
        ..SacConfig::default()
    }
}

pub fn pendulum_cfg() -> TrainConfig {
    TrainConfig {
        epochs: 10,
        steps_per_epoch: 1000,
        eval_episodes: 10,
        train_seed: 0,
        ..TrainConfig::default()
    }
}
