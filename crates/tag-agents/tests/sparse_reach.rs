//! Each learner of Table I, and TD3, on sparse-reach with and without TAG (the GP teacher fitted on the committed
//! demonstrations): learning thresholds, eq. 16's T_r gate, the paper's DDPG failure mode, and determinism.
//! The setup is `common/mod.rs`; `examples/sparse_reach_curves.rs` prints the curves of any of these runs.

mod common;

use common::{Learner, key, run, show};
use tag_agents::EpochRecord;

/// Epochs of 10 × 20 = 200 env steps: VPG makes one policy-gradient step per epoch (Algorithm 1), so it
/// needs many more epochs than PPO, which makes 10 passes of 64-sample minibatches per epoch.
const VPG_EPOCHS: usize = 300;
const PPO_EPOCHS: usize = 100;
/// TD3's budget on L = 10, with and without TAG.
const TD3_EPOCHS: usize = 60;

/// A TAG run that ends at ≥ 80, with the teacher gated as eq. 16 says ([`check_gate`]).
fn check_tag_run(rs: &[EpochRecord]) {
    let last = rs.last().unwrap().eval_mean;
    assert!(last >= 80.0, "last eval mean {last} (threshold 80)");
    check_gate(rs);
}

/// Epoch 0 has not solved it; the teacher was followed in epoch 0 (κ = −∞), and eq. 16's T_r gate held
/// ([`check_t_r_gate`]).
fn check_gate(rs: &[EpochRecord]) {
    assert!(rs[0].eval_mean < 50.0, "epoch 0 should not have solved it");
    assert!(rs[0].guided_ratio > 0.0);
    check_t_r_gate(rs);
}

/// The teacher was never followed in an epoch that follows an evaluation with κ ≥ T_r = 80 (eq. 16's gate).
fn check_t_r_gate(rs: &[EpochRecord]) {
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
    let rs = run(Learner::Vpg, 10, 0, true, VPG_EPOCHS);
    show("TAG-VPG", &rs);
    check_tag_run(&rs);
}

/// Budget: 100 epochs of 200 steps (20 000 env steps), PPO 64-64, ε = 0.2, λ = 0.95, 10 passes of
/// minibatches of 64, gradient norm ≤ 0.5, δ = 0.1. Threshold: the last evaluation ≥ 80. Measured (seed 0):
/// first ≥ 80 at epoch 36, ≥ 80 from epoch 40 on, 98 at the end; ≈ 10 s. See `docs/agents.md`.
#[test]
fn tag_ppo_reaches_80_on_sparse_reach_10() {
    let rs = run(Learner::Ppo, 10, 0, true, PPO_EPOCHS);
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
        let rs = run(l, 10, 0, false, epochs);
        show(&format!("{l:?} (no teacher)"), &rs);
        assert!(rs.iter().all(|r| r.guided_ratio == 0.0));
        let last = rs.last().unwrap().eval_mean;
        assert!(last >= 80.0, "{l:?} without teacher: last eval mean {last}");
    }
}

/// Two 3-epoch TAG runs of each learner with seed 1 are bit-identical (evaluation returns, guided ratios, loss
/// means), the teacher acted and the learner updated; seed 2 gives another run. ≈ 10 s.
#[test]
fn the_same_seed_gives_the_same_run() {
    for l in Learner::ALL {
        let (a, b) = (run(l, 10, 1, true, 3), run(l, 10, 1, true, 3));
        assert_eq!(key(&a), key(&b), "{l:?}");
        assert!(a.iter().any(|r| r.guided_ratio > 0.0), "{l:?}");
        // A policy-based learner updates every epoch; a value-based one once its warm-up (200 steps) is over.
        let updated = |r: &EpochRecord| !r.losses.is_empty();
        if l.value_based() {
            assert!(a.iter().skip(1).all(updated), "{l:?}");
        } else {
            assert!(a.iter().all(updated), "{l:?}");
        }
        let c = run(l, 10, 2, true, 3);
        assert_ne!(key(&a), key(&c), "{l:?}: seeds 1 and 2 gave the same run");
    }
}

/// TAG-DDPG on L = 10. Budget: 40 epochs of 200 steps, DDPG 64-64, batch 64, warm-up 200, exploration σ 0.1,
/// δ = 0.1, c = 1. Threshold: some evaluation within the budget ≥ 80, and epoch 0 below 50. Measured (seed 0,
/// warm-up drawn in f32, 2026-12-25, AMD EPYC): −1 after epoch 0, first ≥ 80 at epoch 30, 87–97 in epochs 30–42,
/// then a decline to 47 by epoch 59 (unguided DDPG: first ≥ 80 at epoch 47, 56 at epoch 59).
#[test]
fn tag_ddpg_reaches_80_on_sparse_reach_10() {
    let rs = run(Learner::Ddpg, 10, 0, true, 40);
    show("TAG-DDPG", &rs);
    let best = rs.iter().map(|r| r.eval_mean).fold(f64::MIN, f64::max);
    assert!(best >= 80.0, "best eval mean {best} (threshold 80)");
    assert!(rs[0].eval_mean < 50.0, "epoch 0 should not have solved it");
}

/// TAG-TD3 and TD3 on L = 10: DDPG's sizes (TD3's own settings at their defaults: d = 2, σ̃ = 0.2, c = 0.5),
/// 60 epochs of 200 steps, δ = 0.1, c = 1. Threshold: TAG-TD3's last evaluation ≥ 80, the teacher followed in
/// some epoch (seed 0: under 0.5 % of the steps of epochs 0–3, ≈ 2 % of epochs 4–6) and eq. 16's T_r gate; TD3
/// alone reaches ≥ 80 within the budget. Measured (seed 0, 2026-12-25, AMD EPYC):
/// TAG-TD3 first ≥ 80 at epoch 46, ≥ 80 from epoch 49 on, 98 at the end; TD3 alone first ≥ 80 at epoch 36,
/// between 66 and 98 after it. One seed: nothing is asserted about which learns faster. ≈ 12 s.
#[test]
fn tag_td3_and_td3_reach_80_on_sparse_reach_10() {
    let rs = run(Learner::Td3, 10, 0, true, TD3_EPOCHS);
    show("TAG-TD3", &rs);
    let last = rs.last().unwrap().eval_mean;
    assert!(last >= 80.0, "last eval mean {last} (threshold 80)");
    assert!(
        rs.iter().any(|r| r.guided_ratio > 0.0),
        "the teacher never acted"
    );
    check_t_r_gate(&rs);
    let alone = run(Learner::Td3, 10, 0, false, TD3_EPOCHS);
    show("TD3", &alone);
    assert!(alone.iter().all(|r| r.guided_ratio == 0.0));
    let best = alone.iter().map(|r| r.eval_mean).fold(f64::MIN, f64::max);
    assert!(best >= 80.0, "TD3 without teacher: best eval mean {best}");
}

/// The paper's failure mode (Table I, Fig. 5(c2)): without a teacher DDPG on L = 20 learns to take tiny steps
/// to avoid the step penalty, and neither reaches the target nor moves at full speed. Budget: 20 epochs of
/// 400 steps. Threshold: every evaluation of the last 10 epochs lies in [−10, 20) (reaching the target pays
/// +100; 40 full steps without reaching cost −20). Measured (seed 0): between −9 and 8 throughout 30 epochs.
#[test]
fn without_teacher_ddpg_takes_tiny_steps_on_sparse_reach_20() {
    let rs = run(Learner::Ddpg, 20, 0, false, 20);
    show("DDPG", &rs);
    for r in &rs[10..] {
        assert!(
            (-10.0..20.0).contains(&r.eval_mean),
            "epoch {}: eval mean {} outside [-10, 20)",
            r.epoch,
            r.eval_mean
        );
    }
}

/// Budget: 30 epochs of 10 × 20 = 200 steps (6000 env steps), SAC 64-64, batch 64, warm-up 200, δ = 0.1,
/// c = 1. Threshold: some evaluation (10 episodes) within the budget ≥ 80 ("reaches": the target set for this test).
/// Measured (seed 0, our Adam, 2026-12-13): 9 after epoch 0, 98 in epochs 19–23, then a decline to 56 at
/// epoch 29 once the T_r gate has switched the teacher off (reported in `docs/agents.md`, not tuned away;
/// unguided SAC declines the same way, as the paper describes for SAC in Fig. 6). ≈ 20–50 s.
#[test]
fn tag_sac_reaches_80_on_sparse_reach_10() {
    let rs = run(Learner::Sac, 10, 0, true, 30);
    show("TAG-SAC", &rs);
    let best = rs
        .iter()
        .map(|r| r.eval_mean)
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(best >= 80.0, "best eval mean {best} (threshold 80)");
    check_gate(&rs);
}
