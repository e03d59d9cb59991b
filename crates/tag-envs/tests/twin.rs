//! The Python twin of sparse-reach (`scripts/twin/sparse_reach.py`) against the Rust env: every episode of
//! `tests/data/twin_trajectory.json` (written by `scripts/twin/make_trajectory.py`) is replayed action by action,
//! and the reset observation, every step's observation and reward (to 1e-12) and both flags must be equal.

use serde::Deserialize;
use tag_envs::{Env, SparseReachFamily};

#[derive(Deserialize)]
struct Doc {
    envs: Vec<TwinEnv>,
}

#[derive(Deserialize)]
struct TwinEnv {
    family: String,
    size: u32,
    max_steps: usize,
    episodes: Vec<Episode>,
}

#[derive(Deserialize)]
struct Episode {
    kind: String,
    seed: Option<u64>,
    reset_obs: Vec<f64>,
    steps: Vec<Step>,
}

#[derive(Deserialize)]
struct Step {
    action: Vec<f64>,
    obs: Vec<f64>,
    reward: f64,
    terminated: bool,
    truncated: bool,
}

const TOL: f64 = 1e-12;

#[derive(Default)]
struct Tally {
    values: usize,
    bit_identical: usize,
    max_diff: f64,
}

impl Tally {
    fn check(&mut self, what: &dyn Fn() -> String, rust: f64, twin: f64) {
        let d = (rust - twin).abs();
        assert!(
            d <= TOL,
            "{}: Rust {rust:?} vs twin {twin:?} (|Δ| = {d:e})",
            what()
        );
        self.values += 1;
        self.bit_identical += usize::from(rust.to_bits() == twin.to_bits());
        self.max_diff = self.max_diff.max(d);
    }

    fn check_vec(&mut self, what: &dyn Fn() -> String, rust: &[f64], twin: &[f64]) {
        assert_eq!(rust.len(), twin.len(), "{}: lengths differ", what());
        for (i, (r, t)) in rust.iter().zip(twin).enumerate() {
            self.check(&|| format!("{}[{i}]", what()), *r, *t);
        }
    }
}

#[test]
fn python_twin_trajectories_replay_in_the_rust_env() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/twin_trajectory.json"
    );
    let text = std::fs::read_to_string(path).expect("read twin_trajectory.json");
    let doc: Doc = serde_json::from_str(&text).expect("parse twin_trajectory.json");
    let mut tally = Tally::default();
    let (mut episodes, mut steps, mut terminated, mut truncated, mut both) = (0, 0, 0, 0, 0);
    let mut families = std::collections::BTreeSet::new();
    for e in &doc.envs {
        let mut env = SparseReachFamily::parse(&e.family)
            .unwrap()
            .make(e.size)
            .unwrap();
        assert_eq!(env.max_episode_steps(), Some(e.max_steps));
        families.insert(e.family.clone());
        for (k, ep) in e.episodes.iter().enumerate() {
            let at = |t: usize| {
                format!(
                    "{} L={} episode {k} ({}) step {t}",
                    e.family, e.size, ep.kind
                )
            };
            let obs = env.reset(ep.seed).unwrap();
            tally.check_vec(&|| format!("{} reset obs", at(0)), &obs, &ep.reset_obs);
            assert!(!ep.steps.is_empty());
            for (t, s) in ep.steps.iter().enumerate() {
                let r = env.step(&s.action).unwrap();
                tally.check_vec(&|| format!("{} obs", at(t + 1)), &r.obs, &s.obs);
                tally.check(&|| format!("{} reward", at(t + 1)), r.reward, s.reward);
                assert_eq!(r.terminated, s.terminated, "{} terminated", at(t + 1));
                assert_eq!(r.truncated, s.truncated, "{} truncated", at(t + 1));
                let last = t + 1 == ep.steps.len();
                assert_eq!(r.done(), last, "{}: episode end", at(t + 1));
                steps += 1;
            }
            let end = ep.steps.last().unwrap();
            terminated += usize::from(end.terminated);
            truncated += usize::from(end.truncated);
            both += usize::from(end.terminated && end.truncated);
            episodes += 1;
        }
    }
    // The file covers what it claims to: both families, episodes that reach the target, truncated ones, one that
    // does both on the same step, unseeded resets, actions outside the box and longer than 1.
    assert_eq!(families.len(), 2);
    assert!(terminated > 0 && truncated > 0 && both > 0);
    let all: Vec<&Episode> = doc.envs.iter().flat_map(|e| &e.episodes).collect();
    assert!(all.iter().any(|ep| ep.seed.is_none()));
    let actions = || all.iter().flat_map(|ep| &ep.steps).map(|s| &s.action);
    assert!(actions().any(|a| a.iter().any(|x| x.abs() > 1.0)));
    assert!(actions().any(|a| a.iter().all(|x| x.abs() <= 1.0) && a[0].hypot(a[1]) > 1.0));
    println!(
        "twin: {episodes} episodes, {steps} steps ({terminated} terminated, {truncated} truncated, {both} both); \
         {} values compared, {} bit-identical, max |Δ| = {:e}",
        tally.values, tally.bit_identical, tally.max_diff
    );
}
