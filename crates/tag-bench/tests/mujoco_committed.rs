//! The committed MuJoCo files hold: each robot's demonstrations are what its committed expert records today, and
//! a GP teacher fitted on Hopper's plays dense Hopper, alone, near the expert's return.
#![cfg(feature = "mujoco")]

use std::path::{Path, PathBuf};

use tag_bench::expert::{demos_path, expert_path, record_demos};
use tag_envs::Demonstrations;
use tag_envs::mujoco::{Locomotion, MAX_EPISODE_STEPS, locomotion};
use tag_gp::Family;
use tag_policy::{GpTeacher, GpTeacherConfig, KernelConfig, teacher_episode};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn committed_demonstrations_match_a_fresh_recording() {
    let root = root();
    for robot in Locomotion::ALL {
        let path = demos_path(&root, robot);
        let d = Demonstrations::load(&path).unwrap();
        let spec = robot.spec();
        assert_eq!(
            (d.len(), d.state_dim, d.action_dim),
            (1000, spec.obs_dim, spec.action_dim)
        );
        let fresh = record_demos(
            robot,
            &expert_path(&root, robot),
            1000,
            d.provenance.seed,
            &d.provenance.date,
            &d.provenance.command,
        )
        .unwrap();
        assert_eq!(
            fresh.episodes,
            d.episodes,
            "{} is stale: rerun `cargo xtask-mujoco demos --env {}`",
            path.display(),
            robot.delayed_id()
        );
    }
}

/// Measured (2026-12-15, `mujoco_teacher_study`): this teacher alone returns 3357.8 over 10 episodes against the
/// expert's 3348.6, and σ² < T_gp = 0.0025 on 84 % of the states it visits. Asserted with a margin: at least
/// 80 % of the expert's committed evaluation on 3 episodes, and σ² < T_gp on at least half the states.
#[test]
fn the_gp_teacher_alone_plays_hopper_near_the_expert() {
    let root = root();
    let demos = Demonstrations::load(&demos_path(&root, Locomotion::Hopper)).unwrap();
    let cfg = GpTeacherConfig {
        kernel: KernelConfig {
            family: Family::Matern32,
            ..KernelConfig::default()
        },
        ..GpTeacherConfig::default()
    };
    let mut teacher = GpTeacher::fit(&demos, &cfg).unwrap();
    let eval: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(root.join("data/experts/hopper-v5.eval.json")).unwrap(),
    )
    .unwrap();
    let expert = eval["evaluation_mean"].as_f64().unwrap();
    let mut env = locomotion(Locomotion::Hopper).unwrap();
    let (mut total, mut confident, mut states) = (0.0, 0, 0);
    for i in 0..3 {
        let ep = teacher_episode(
            &mut teacher,
            &mut env,
            Some(1_000_000_000 + i),
            MAX_EPISODE_STEPS,
            |s| s.to_vec(),
        )
        .unwrap();
        total += ep.ret;
        confident += ep.sigma2.iter().filter(|&&v| v < 0.0025).count();
        states += ep.sigma2.len();
    }
    let mean = total / 3.0;
    assert!(
        mean >= 0.8 * expert,
        "teacher alone {mean:.1} < 80 % of the expert's {expert:.1}"
    );
    assert!(
        2 * confident >= states,
        "sigma2 < T_gp on {confident} of {states} states"
    );
}
