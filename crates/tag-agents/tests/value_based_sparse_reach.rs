//! DDPG and SAC on sparse-reach with and without the GP teacher (Table I's value-based rows).

mod common;

use tag_agents::{
    Agent, Ddpg, DdpgConfig, EpochRecord, Guide, Sac, SacConfig, TrainConfig, TrainOptions, train,
};
use tag_envs::Env;
use tag_policy::RewardShaping;

#[derive(Clone, Copy, Debug)]
enum Algo {
    Sac,
    Ddpg,
}

/// The learner of the TAG-SAC test (64-64, batch 64, warm-up 200) and the same sizes for DDPG.
fn learner(algo: Algo, seed: u64) -> Box<dyn Agent> {
    match algo {
        Algo::Sac => Box::new(
            Sac::new(
                4,
                &[-1.0; 2],
                &[1.0; 2],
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
        Algo::Ddpg => Box::new(
            Ddpg::new(
                4,
                &[-1.0; 2],
                &[1.0; 2],
                DdpgConfig {
                    hidden: vec![64, 64],
                    batch_size: 64,
                    warmup_steps: 200,
                    seed,
                    ..DdpgConfig::default()
                },
            )
            .unwrap(),
        ),
    }
}

/// `epochs` epochs of 10 × 2L steps on sparse-reach L; with `guided`, the GP teacher of the committed demos
/// (β = 0.5, T_gp = 0.04, T_r = 80, δ = 0.1) and the shaping c = 1 of eq. 24.
fn run(algo: Algo, size: u32, seed: u64, guided: bool, epochs: usize) -> Vec<EpochRecord> {
    let mut env = tag_envs::sparse_reach(size).unwrap();
    let mut test_env = tag_envs::sparse_reach(size).unwrap();
    let mut agent = learner(algo, seed);
    let cfg = TrainConfig {
        epochs,
        steps_per_epoch: 10 * env.max_episode_steps().unwrap(),
        eval_episodes: 10,
        train_seed: seed,
        shaping: Some(RewardShaping { c: 1.0 }),
        ..TrainConfig::default()
    };
    let mut policy = common::sparse_reach_guide(size, seed);
    let guide: Option<&mut dyn Guide> = if guided { Some(&mut policy) } else { None };
    let mut records = Vec::new();
    train(
        &mut *agent,
        &mut env,
        TrainOptions::new(&mut test_env, &cfg, &mut records).guide(guide),
    )
    .unwrap();
    records
}

fn curve(rs: &[EpochRecord]) -> Vec<f64> {
    rs.iter().map(|r| r.eval_mean.round()).collect()
}

/// Prints learning curves: `ALGO=sac|ddpg SIZE=10 SEED=0 EPOCHS=30 GUIDED=0|1 cargo test -p tag-agents
/// --test value_based_sparse_reach explore -- --ignored --nocapture`.
#[test]
#[ignore]
fn explore() {
    let var = |k: &str, d: &str| std::env::var(k).unwrap_or_else(|_| d.to_string());
    let algo = match var("ALGO", "sac").as_str() {
        "ddpg" => Algo::Ddpg,
        _ => Algo::Sac,
    };
    let size: u32 = var("SIZE", "10").parse().unwrap();
    let seed: u64 = var("SEED", "0").parse().unwrap();
    let epochs: usize = var("EPOCHS", "30").parse().unwrap();
    let guided = var("GUIDED", "1") == "1";
    let t = std::time::Instant::now();
    let rs = run(algo, size, seed, guided, epochs);
    println!(
        "{algo:?} L={size} seed={seed} guided={guided}: eval {:?} guided% {:?} ({:.1} s)",
        curve(&rs),
        rs.iter()
            .map(|r| (r.guided_ratio * 100.0).round())
            .collect::<Vec<_>>(),
        t.elapsed().as_secs_f64()
    );
}

/// TAG-DDPG on L = 10. Budget: 30 epochs of 200 steps, DDPG 64-64, batch 64, warm-up 200, exploration σ 0.1,
/// δ = 0.1, c = 1. Threshold: the last evaluation ≥ 80. Measured (seed 0): −1 after epoch 0, 97–98 from epoch
/// 27 on (unguided DDPG on the same budget ends at 46).
#[test]
fn tag_ddpg_reaches_80_on_sparse_reach_10() {
    let rs = run(Algo::Ddpg, 10, 0, true, 30);
    println!("eval {:?}", curve(&rs));
    let last = rs.last().unwrap().eval_mean;
    assert!(last >= 80.0, "last eval mean {last} (threshold 80)");
    assert!(rs[0].eval_mean < 50.0, "epoch 0 should not have solved it");
}

/// The paper's failure mode (Table I, Fig. 5(c2)): without a teacher DDPG on L = 20 learns to take tiny steps
/// to avoid the step penalty, and neither reaches the target nor moves at full speed. Budget: 20 epochs of
/// 400 steps. Threshold: every evaluation of the last 10 epochs lies in [−10, 20) (reaching the target pays
/// +100; 40 full steps without reaching cost −20). Measured (seed 0): between −9 and 8 throughout 30 epochs.
#[test]
fn without_teacher_ddpg_takes_tiny_steps_on_sparse_reach_20() {
    let rs = run(Algo::Ddpg, 20, 0, false, 20);
    println!("eval {:?}", curve(&rs));
    for r in &rs[10..] {
        assert!(
            (-10.0..20.0).contains(&r.eval_mean),
            "epoch {}: eval mean {} outside [-10, 20)",
            r.epoch,
            r.eval_mean
        );
    }
}
