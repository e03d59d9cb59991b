//! The MuJoCo expert pipeline end to end on a tiny budget: train (here: only the random warm-up), save the
//! actor, reload it, and record demonstrations with it on the delayed env.
#![cfg(feature = "mujoco")]

use std::path::PathBuf;

use tag_bench::expert::{ExpertOptions, STEPS_PER_EPOCH, record_demos, train_expert};
use tag_envs::Env;
use tag_envs::mujoco::{Locomotion, MAX_EPISODE_STEPS, locomotion};

#[test]
fn a_saved_expert_replays_its_evaluation_and_records_demonstrations() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("expert");
    let _ = std::fs::remove_dir_all(&dir);
    let opts = ExpertOptions {
        env: Locomotion::Hopper,
        steps: STEPS_PER_EPOCH,
        seed: 5,
        out: dir.join("out"),
        work: dir.join("work"),
        checkpoint_every_s: 60.0,
        git_commit: "test".into(),
        command: "test".into(),
    };
    // A budget that is not a whole number of epochs is refused before any work.
    let e = train_expert(&ExpertOptions {
        steps: 4000,
        ..opts.clone()
    })
    .unwrap_err()
    .to_string();
    assert!(e.contains("multiple") && !dir.join("work").exists(), "{e}");

    let report = train_expert(&opts).unwrap();
    assert_eq!(report.env, "Hopper-v5");
    assert_eq!(report.env_steps, STEPS_PER_EPOCH);
    assert_eq!(report.evaluation_returns.len(), 10);
    // One epoch: its actor is the one kept, and (no learning in the warm-up) the final one too.
    assert_eq!(report.selected_epoch, (0, report.last_epoch_return));
    assert_eq!(report.selection_from_epoch, 0);
    assert_eq!(
        report.final_actor_evaluation_mean,
        tag_agents::mean_std(&report.evaluation_returns).0
    );
    let weights = dir.join("out/hopper-v5.safetensors");
    for f in &report.files {
        assert!(dir.join("out").join(f).is_file(), "{f} missing");
    }

    // The saved actor, reloaded, gives the report's evaluation again, bit for bit.
    let policy = tag_agents::SacPolicy::load(&weights).unwrap();
    let mut env = locomotion(Locomotion::Hopper).unwrap();
    for (i, &want) in report.evaluation_returns.iter().enumerate() {
        let mut obs = env.reset(Some(report.evaluation_seed + i as u64)).unwrap();
        let mut ret = 0.0;
        for _ in 0..MAX_EPISODE_STEPS {
            let s = env.step(&policy.act(&obs).unwrap()).unwrap();
            ret += s.reward;
            if s.done() {
                break;
            }
            obs = s.obs;
        }
        assert_eq!(
            ret.to_bits(),
            want.to_bits(),
            "episode {i}: {ret} vs {want}"
        );
    }

    // Demonstrations on the delayed env: deterministic, 11-D states, the undelayed return as r_max.
    let record = || {
        record_demos(
            Locomotion::Hopper,
            &weights,
            300,
            1,
            7,
            "2026-01-01",
            "test",
        )
        .unwrap()
    };
    let d = record();
    assert_eq!((d.len(), d.state_dim, d.action_dim), (300, 11, 3));
    assert_eq!(d.provenance.env, "Hopper-v5");
    assert!(d.max_return().unwrap().is_finite());
    assert_eq!(record().episodes, d.episodes);
}
