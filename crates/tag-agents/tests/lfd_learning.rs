//! The learning-from-demonstration baselines learn where they should: sparse-reach L = 10 with its target
//! fixed at the centre (`sparse-reach-fixed`), from the 50 committed expert pairs of that env. The fixed target
//! is the setting in which 50 pairs describe the whole task (every episode asks for the same behaviour), so an
//! imitation learner that works must solve it; on the random-target env 50 pairs cover a few of the targets
//! only, which is what Table II measures, not whether the method works.

use std::path::Path;

use tag_agents::{
    AdversarialConfig, AdversarialCore, Agent, Bottleneck, DiscriminatorConfig, EpochRecord,
    SacConfig, SacFd, SacFdConfig, TrainConfig, TrainOptions, train,
};
use tag_envs::{Demonstrations, SparseReachFamily};

fn demos() -> Demonstrations {
    Demonstrations::load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../data/demos/sparse-reach-fixed-L10.jsonl"),
    )
    .unwrap()
}

/// The tables' SAC settings at this size: 64-64 nets, batch 64, warm-up 200.
fn sac(seed: u64) -> SacConfig {
    SacConfig {
        hidden: vec![64, 64],
        batch_size: 64,
        warmup_steps: 200,
        seed,
        ..SacConfig::default()
    }
}

fn run(agent: &mut dyn Agent, epochs: usize) -> Vec<EpochRecord> {
    let fam = SparseReachFamily::parse("sparse-reach-fixed").unwrap();
    let (mut env, mut test_env) = (fam.make(10).unwrap(), fam.make(10).unwrap());
    let cfg = TrainConfig {
        epochs,
        steps_per_epoch: 200,
        eval_episodes: 10,
        train_seed: 0,
        ..TrainConfig::default()
    };
    let mut recs = Vec::new();
    train(
        agent,
        &mut env,
        TrainOptions::new(&mut test_env, &cfg, &mut recs),
    )
    .unwrap();
    let curve: Vec<String> = recs.iter().map(|r| format!("{:.0}", r.eval_mean)).collect();
    println!("{}: {}", agent.name(), curve.join(" "));
    recs
}

fn best(recs: &[EpochRecord]) -> f64 {
    recs.iter()
        .map(|r| r.eval_mean)
        .fold(f64::NEG_INFINITY, f64::max)
}

#[test]
fn sacfd_learns_the_fixed_target_reach() {
    let cfg = SacFdConfig {
        sac: sac(0),
        ..SacFdConfig::default()
    };
    let mut a = SacFd::new(4, &[-1.0; 2], &[1.0; 2], cfg, &demos()).unwrap();
    let recs = run(&mut a, 30);
    assert!(best(&recs) >= 90.0, "best epoch {}", best(&recs));
}

fn adversarial(kind: Bottleneck) -> Vec<EpochRecord> {
    let cfg = AdversarialConfig {
        sac: sac(0),
        disc: DiscriminatorConfig {
            hidden: vec![64, 64],
            batch_size: 64,
            ..DiscriminatorConfig::default()
        },
    };
    let mut a = AdversarialCore::learner(kind, 4, &[-1.0; 2], &[1.0; 2], cfg, &demos()).unwrap();
    run(&mut a, 40)
}

#[test]
fn gail_sac_learns_the_fixed_target_reach() {
    let recs = adversarial(Bottleneck::None);
    assert!(best(&recs) >= 90.0, "best epoch {}", best(&recs));
}

#[test]
fn vail_sac_learns_the_fixed_target_reach() {
    let recs = adversarial(Bottleneck::Variational);
    assert!(best(&recs) >= 90.0, "best epoch {}", best(&recs));
}
