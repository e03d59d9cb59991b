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
            1,
            d.provenance.seed,
            &d.provenance.date,
            &d.provenance.command,
        )
        .unwrap();
        let stale = format!(
            "{} is stale: rerun `cargo xtask-mujoco demos --env {}`",
            path.display(),
            robot.delayed_id()
        );
        if recorded_on_this_kind_of_cpu() {
            assert_eq!(fresh.episodes, d.episodes, "{stale}");
        } else {
            same_up_to_round_off(&fresh, &d, &stale);
        }
    }
}

/// Whether this CPU's gemm kernels are those the committed demonstrations were recorded with: AVX-512's, the
/// project's Xeon (`docs/design.md`, "Numerics and the CPU").
fn recorded_on_this_kind_of_cpu() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Pairs of each episode compared on another kind of CPU, and how close. The expert's f32 products round
/// differently under AVX2's kernels, and the rollouts part: measured on an AVX2 AMD EPYC against the committed
/// files, the largest difference in a state or action is ≤ 3.3·10⁻⁶ over the first 5 steps on every robot,
/// then grows (Walker2d 1·10⁻² by step 50, and its first episode ends at another step; HalfCheetah 5 by step 50; Hopper ≤
/// 3.4·10⁻⁵ throughout). A stale file (another expert, seed or env) differs by far more at its first step.
const ROUND_OFF_STEPS: usize = 5;
const ROUND_OFF_TOL: f64 = 1e-4;

/// On a CPU whose kernels round differently: the same number of pairs, the same first episode's seed and reset
/// state (no product is involved there), and its first [`ROUND_OFF_STEPS`] pairs within [`ROUND_OFF_TOL`].
fn same_up_to_round_off(fresh: &Demonstrations, committed: &Demonstrations, stale: &str) {
    eprintln!(
        "this CPU has no AVX-512: the committed demonstrations (recorded with AVX-512 kernels) are compared up \
         to round-off over each first episode's first {ROUND_OFF_STEPS} steps"
    );
    assert_eq!(fresh.len(), committed.len(), "{stale}");
    let (f, c) = (&fresh.episodes[0], &committed.episodes[0]);
    assert_eq!(f.seed, c.seed, "{stale}");
    assert_eq!(f.states[0], c.states[0], "{stale}");
    for t in 0..ROUND_OFF_STEPS {
        for (x, y) in f.states[t]
            .iter()
            .chain(&f.actions[t])
            .zip(c.states[t].iter().chain(&c.actions[t]))
        {
            assert!(
                (x - y).abs() <= ROUND_OFF_TOL,
                "step {t}: {x} vs {y}; {stale}"
            );
        }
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
