//! DDPG learns Pendulum-v1 (Gymnasium dynamics).

use tag_agents::{Ddpg, DdpgConfig, TrainConfig, TrainOptions, train};
use tag_envs::Env;

fn run(seed: u64) -> Vec<tag_agents::EpochRecord> {
    let mut env = tag_envs::pendulum().unwrap();
    let mut test_env = tag_envs::pendulum().unwrap();
    let space = env.action_space().clone();
    let cfg = DdpgConfig {
        hidden: vec![64, 64],
        batch_size: 64,
        warmup_steps: 1000,
        seed,
        ..DdpgConfig::default()
    };
    let mut ddpg = Ddpg::new(3, space.low(), space.high(), cfg).unwrap();
    let tc = TrainConfig {
        epochs: 10,
        steps_per_epoch: 1000,
        eval_episodes: 10,
        train_seed: seed,
        ..TrainConfig::default()
    };
    let mut rs = Vec::new();
    train(
        &mut ddpg,
        &mut env,
        TrainOptions::new(&mut test_env, &tc, &mut rs),
    )
    .unwrap();
    rs
}

/// 10 epochs of 1000 steps (10 000 env steps), 64-64 networks, batch 64, warm-up 1000, exploration σ = 0.1.
/// Threshold: epoch 0 < −900, last evaluation (10 episodes) > −300. Measured: seed 0 −1471 → −201; seeds 1, 2
/// (checked once by hand) end at −207 and −205. ≈ 17 s. See `docs/agents.md`.
#[test]
fn ddpg_learns_pendulum() {
    let rs = run(0);
    println!(
        "eval {:?}",
        rs.iter().map(|r| r.eval_mean.round()).collect::<Vec<_>>()
    );
    let (first, last) = (rs[0].eval_mean, rs.last().unwrap().eval_mean);
    assert!(
        first < -900.0,
        "an untrained actor should fail, got {first}"
    );
    assert!(last > -300.0, "last eval mean {last} (threshold -300)");
    let again = run(0);
    let bits = |rs: &[tag_agents::EpochRecord]| {
        rs.iter()
            .flat_map(|r| r.eval_returns.iter().map(|x| x.to_bits()))
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(&rs), bits(&again), "same seed, same returns");
}

#[test]
fn ddpg_non_finite_loss_and_bad_config_are_errors() {
    use tag_agents::{Agent, AgentError, Transition};
    let bad = DdpgConfig {
        tau: 0.0,
        ..DdpgConfig::default()
    };
    let msg = Ddpg::new(1, &[-1.0], &[1.0], bad)
        .err()
        .unwrap()
        .to_string();
    assert!(msg.contains("tau"), "{msg}");
    let cfg = DdpgConfig {
        hidden: vec![8],
        batch_size: 4,
        warmup_steps: 4,
        ..DdpgConfig::default()
    };
    let mut d = Ddpg::new(1, &[-1.0], &[1.0], cfg).unwrap();
    for _ in 0..4 {
        d.observe(&Transition {
            obs: vec![0.0],
            action: vec![0.0],
            reward: 1e38,
            next_obs: vec![0.0],
            terminated: true,
            truncated: false,
            guided: false,
        })
        .unwrap();
    }
    let err = d
        .update()
        .expect_err("an infinite critic loss must be an error");
    assert!(matches!(
        err,
        AgentError::NonFiniteLoss {
            learner: "DDPG",
            loss: "critic",
            ..
        }
    ));
}
