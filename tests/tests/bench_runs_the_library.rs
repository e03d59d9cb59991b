//! Across crates: a `tag-bench` cell runs exactly what the libraries run when used on their own. The SACfD
//! cell of Table II's smoke grid, run by `tag_bench::runner::run_cell`, gives bit for bit the records of the
//! same learner built by hand from `tag-agents`, on `tag-envs`' env and demonstrations, from the cell's
//! resolved config.

use std::path::{Path, PathBuf};

use tag_agents::{EpochRecord, SacFd, TrainOptions, train};
use tag_bench::cell::load_records;
use tag_bench::runner::run_cell;
use tag_envs::{Demonstrations, Env};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn key(rs: &[EpochRecord]) -> Vec<Vec<u64>> {
    rs.iter()
        .map(|r| {
            let mut k: Vec<u64> = r.eval_returns.iter().map(|x| x.to_bits()).collect();
            k.extend(r.train_returns.iter().map(|x| x.to_bits()));
            k.extend(r.losses.iter().map(|(_, v)| v.to_bits()));
            k.push(r.env_steps as u64);
            k
        })
        .collect()
}

#[test]
fn a_bench_cell_equals_the_library_run_of_its_config() {
    let root = root();
    let spec = tag_bench::ExperimentSpec::load_table(&root, 2).unwrap();
    let cells = tag_bench::expand(&spec, "smoke", &Default::default(), &root).unwrap();
    let cell = cells
        .iter()
        .find(|c| c.config.algorithm.id() == "sacfd")
        .unwrap();
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("bench-runs-the-library");
    let _ = std::fs::remove_dir_all(&out);
    let opts = tag_bench::runner::RunOptions {
        root: root.clone(),
        out: out.clone(),
        jobs: 1,
        progress: false,
        git_commit: "test".into(),
        checkpoint_every_s: tag_bench::runner::DEFAULT_CHECKPOINT_EVERY_S,
        stop: Default::default(),
    };
    run_cell(cell, &opts, &|_| {}).unwrap();
    let from_bench = load_records(&out, &cell.id).unwrap();

    // The same run from the libraries alone.
    let c = &cell.config;
    let Some(tag_bench::learner::LearnerConfig::SacFd(cfg)) = c.learner.clone() else {
        panic!("a SACfD cell has a SACfD config: {:?}", c.learner)
    };
    let d = c.demos.as_ref().unwrap();
    let demos = Demonstrations::load(&root.join(&d.path)).unwrap();
    let fam = tag_envs::SparseReachFamily::parse(&c.env).unwrap();
    let (mut env, mut test_env) = (fam.make(c.size).unwrap(), fam.make(c.size).unwrap());
    let (low, high) = (
        env.action_space().low().to_vec(),
        env.action_space().high().to_vec(),
    );
    let mut agent = SacFd::new(env.observation_space().dim(), &low, &high, cfg, &demos).unwrap();
    let mut by_hand = Vec::new();
    train(
        &mut agent,
        &mut env,
        TrainOptions::new(&mut test_env, &c.train, &mut by_hand),
    )
    .unwrap();

    assert_eq!(from_bench.len(), c.train.epochs);
    assert!(
        by_hand
            .iter()
            .any(|r| r.losses.iter().any(|(n, _)| *n == "bc")),
        "SACfD learned"
    );
    assert_eq!(key(&from_bench), key(&by_hand));
}
