//! The numbers the Python package (`python/tests`) must equal bit for bit: the GP teacher fitted on a committed
//! demonstrations file with the default configuration, advising on fixed states, and a sparse-reach trajectory
//! for a fixed seed and fixed actions. This test recomputes them with the Rust crates and checks them against
//! the committed `python/tests/data/rust_fixtures.json`, so the file cannot drift from the code; pytest then
//! checks the Python bindings against the same file. After a deliberate change of the numbers:
//! `TAG_BLESS_PY_FIXTURES=1 cargo test -p tag-integration-tests --test python_fixtures`.

use std::path::PathBuf;

use serde_json::{Value, json};
use tag_envs::{Demonstrations, Env, SparseReachFamily};
use tag_policy::{GpTeacher, GpTeacherConfig, Teacher};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The states the teacher advises on: inside the unit square the L = 10 observations live in.
fn advice_states() -> Vec<Vec<f64>> {
    (0..20)
        .map(|i| {
            (0..4)
                .map(|d| 0.5 + 0.5 * (0.7 * i as f64 + 1.3 * d as f64).sin())
                .collect()
        })
        .collect()
}

/// The actions of the trajectory.
fn trajectory_action(t: usize) -> Vec<f64> {
    vec![(0.4 * t as f64).cos(), (0.9 * t as f64).sin()]
}

fn compute() -> Value {
    let demos_rel = "data/demos/sparse-reach-L10.jsonl";
    let demos = Demonstrations::load(&root().join(demos_rel)).unwrap();
    let mut teacher = GpTeacher::fit(&demos, &GpTeacherConfig::default()).unwrap();
    let states = advice_states();
    let mut actions = Vec::new();
    let mut sigma2 = Vec::new();
    for s in &states {
        let (a, v) = teacher.advise(s).unwrap().unwrap();
        actions.push(a);
        sigma2.push(v);
    }

    let (size, seed, steps) = (10, 3, 60);
    let mut env = SparseReachFamily::RandomTarget.make(size).unwrap();
    let mut obs = vec![env.reset(Some(seed)).unwrap()];
    let (mut rewards, mut terminated, mut truncated) = (Vec::new(), Vec::new(), Vec::new());
    let mut acts = Vec::new();
    for t in 0..steps {
        let a = trajectory_action(t);
        let r = env.step(&a).unwrap();
        rewards.push(r.reward);
        terminated.push(r.terminated);
        truncated.push(r.truncated);
        acts.push(a);
        // After an episode ends the next observation is the next episode's first (reset without a seed:
        // the env's stream continues).
        obs.push(if r.done() {
            env.reset(None).unwrap()
        } else {
            r.obs
        });
    }
    json!({
        "teacher": {
            "demos": demos_rel,
            "config": "default",
            "states": states,
            "actions": actions,
            "sigma2": sigma2,
        },
        "sparse_reach": {
            "size": size,
            "seed": seed,
            "actions": acts,
            "obs": obs,
            "rewards": rewards,
            "terminated": terminated,
            "truncated": truncated,
        },
    })
}

#[test]
fn python_fixtures_are_the_rust_numbers() {
    let path = root().join("python/tests/data/rust_fixtures.json");
    let now = compute();
    if std::env::var_os("TAG_BLESS_PY_FIXTURES").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, serde_json::to_string_pretty(&now).unwrap() + "\n").unwrap();
    }
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "{}: {e}; create it with TAG_BLESS_PY_FIXTURES=1 cargo test -p tag-integration-tests --test python_fixtures",
            path.display()
        )
    });
    let committed: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(
        committed,
        now,
        "{} differs from what the Rust crates compute; if the change is deliberate, bless it \
         (TAG_BLESS_PY_FIXTURES=1) and rerun the Python tests",
        path.display()
    );
    // The trajectory crosses episode ends, so the Python env's reset-without-seed is checked too.
    let ended = |k: &str| {
        now["sparse_reach"][k]
            .as_array()
            .unwrap()
            .iter()
            .any(|v| v == true)
    };
    assert!(ended("terminated") || ended("truncated"));
}
