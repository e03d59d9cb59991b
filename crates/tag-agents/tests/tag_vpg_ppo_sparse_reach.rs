//! TAG-VPG and TAG-PPO on sparse-reach L = 10 with the GP teacher fitted on the committed 50 demonstration
//! pairs, the same learners without a teacher on the same budget, and determinism.

mod common;

use tag_agents::{
    Agent, EpochRecord, Guide, Ppo, PpoConfig, TrainConfig, TrainOptions, Vpg, VpgConfig, train,
};
use tag_envs::Env;

#[derive(Clone, Copy, Debug)]
enum Learner {
    Vpg,
    Ppo,
}

fn run(learner: Learner, seed: u64, guided: bool, epochs: usize) -> Vec<EpochRecord> {
    let mut env = tag_envs::sparse_reach(10).unwrap();
    let mut test_env = tag_envs::sparse_reach(10).unwrap();
    let space = env.action_space().clone();
    let obs_dim = env.observation_space().dim();
    let steps = 10 * env.max_episode_steps().unwrap();
    let mut agent: Box<dyn Agent> = match learner {
        Learner::Vpg => Box::new(
            Vpg::new(
                obs_dim,
                space.low(),
                space.high(),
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
                obs_dim,
                space.low(),
                space.high(),
                PpoConfig {
                    rollout_steps: steps,
                    seed,
                    ..PpoConfig::default()
                },
            )
            .unwrap(),
        ),
    };
    let cfg = TrainConfig {
        epochs,
        steps_per_epoch: steps,
        eval_episodes: 10,
        train_seed: seed,
        // Policy-based learners are never shaped (the loop skips it); left unset.
        shaping: None,
        ..TrainConfig::default()
    };
    let mut policy = common::sparse_reach_guide(10, seed);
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

fn show(tag: &str, rs: &[EpochRecord]) {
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

/// Epochs of 10 × 20 = 200 env steps: VPG makes one policy-gradient step per epoch (Algorithm 1), so it
/// needs many more epochs than PPO, which makes 10 passes of 64-sample minibatches per epoch.
const VPG_EPOCHS: usize = 300;
const PPO_EPOCHS: usize = 100;

fn check_tag_run(rs: &[EpochRecord]) {
    let last = rs.last().unwrap().eval_mean;
    assert!(last >= 80.0, "last eval mean {last} (threshold 80)");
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

/// Budget: 300 epochs of 200 steps (60 000 env steps, 300 policy steps), VPG 64-64, λ = 0.97, 80 critic
/// steps per epoch, δ = 0.1. Threshold: the last evaluation (10 episodes) ≥ 80. Measured (seed 0): first ≥ 80 at
/// epoch 201, ≥ 80 from epoch 216 on, 98 at the end; ≈ 45 s alone. See `docs/agents.md`.
#[test]
fn tag_vpg_reaches_80_on_sparse_reach_10() {
    let rs = run(Learner::Vpg, 0, true, VPG_EPOCHS);
    show("TAG-VPG", &rs);
    check_tag_run(&rs);
}

/// Budget: 100 epochs of 200 steps (20 000 env steps), PPO 64-64, ε = 0.2, λ = 0.95, 10 passes of
/// minibatches of 64, gradient norm ≤ 0.5, δ = 0.1. Threshold: the last evaluation ≥ 80. Measured (seed 0):
/// first ≥ 80 at epoch 36, ≥ 80 from epoch 40 on, 98 at the end; ≈ 10 s. See `docs/agents.md`.
#[test]
fn tag_ppo_reaches_80_on_sparse_reach_10() {
    let rs = run(Learner::Ppo, 0, true, PPO_EPOCHS);
    show("TAG-PPO", &rs);
    check_tag_run(&rs);
}

/// PPO's budget without a teacher: twice TAG-PPO's. Seed 0 learns L = 10 at a different epoch on each kind of
/// CPU (gemm's AVX-512 and AVX2 kernels round differently, and learning amplifies it): ≥ 80 from epoch ≈ 68 on
/// the AVX-512 Xeon, first ≥ 80 at epoch 111 on an AVX2 AMD EPYC (57 at epoch 100). On the AVX2 machine seeds
/// 0–3 first reach 80 at epochs 111, 51, 78, 58 and all end at 97.8 after 200 epochs (`docs/agents.md`).
const PPO_EPOCHS_NO_TEACHER: usize = 200;

/// VPG and PPO without a teacher, same seed as the TAG tests; VPG with TAG-VPG's budget, PPO with
/// [`PPO_EPOCHS_NO_TEACHER`]. The paper's Table I has VPG 97.7 ± 1.0 and PPO 48 ± 50 at L = 10 (last epoch):
/// without TAG they still learn L = 10. Asserted: no guided step and the last evaluation ≥ 80 for both (what
/// seed 0 does here on both kinds of CPU; see `docs/agents.md` for the numbers). Nothing is asserted about which
/// learns faster: one seed cannot say.
#[test]
fn vpg_and_ppo_without_teacher_sparse_reach_10() {
    for (l, epochs) in [
        (Learner::Vpg, VPG_EPOCHS),
        (Learner::Ppo, PPO_EPOCHS_NO_TEACHER),
    ] {
        let rs = run(l, 0, false, epochs);
        show(&format!("{l:?} (no teacher)"), &rs);
        assert!(rs.iter().all(|r| r.guided_ratio == 0.0));
        let last = rs.last().unwrap().eval_mean;
        assert!(last >= 80.0, "{l:?} without teacher: last eval mean {last}");
    }
}

#[test]
fn tag_vpg_and_ppo_same_seed_bit_identical() {
    let key = |rs: &[EpochRecord]| {
        rs.iter()
            .flat_map(|r| {
                r.eval_returns
                    .iter()
                    .chain(&[r.guided_ratio])
                    .chain(r.losses.iter().map(|(_, v)| v))
                    .map(|x| x.to_bits())
                    .collect::<Vec<_>>()
            })
            .collect::<Vec<_>>()
    };
    for l in [Learner::Vpg, Learner::Ppo] {
        let (a, b) = (run(l, 1, true, 3), run(l, 1, true, 3));
        assert_eq!(key(&a), key(&b), "{l:?}");
        assert!(a.iter().any(|r| r.guided_ratio > 0.0));
        assert!(a.iter().all(|r| !r.losses.is_empty()));
        let c = run(l, 2, true, 3);
        assert_ne!(key(&a), key(&c), "{l:?}: seeds 1 and 2 gave the same run");
    }
}

/// Prints learning curves (`EPOCHS`, `SEED`, `LEARNERS` such as `Vpg+,Ppo-`); not part of the suite.
#[test]
#[ignore]
fn explore() {
    let epochs: usize = std::env::var("EPOCHS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(60);
    let seed: u64 = std::env::var("SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    for (l, g) in [
        (Learner::Vpg, true),
        (Learner::Vpg, false),
        (Learner::Ppo, true),
        (Learner::Ppo, false),
    ] {
        let which = std::env::var("LEARNERS").unwrap_or_default();
        if !which.is_empty() && !which.contains(&format!("{l:?}{}", if g { "+" } else { "-" })) {
            continue;
        }
        let t = std::time::Instant::now();
        let rs = run(l, seed, g, epochs);
        show(&format!("{l:?} guided={g}"), &rs);
        println!(
            "  {:.1} s, losses {:?}",
            t.elapsed().as_secs_f64(),
            rs.last().unwrap().losses
        );
    }
}
