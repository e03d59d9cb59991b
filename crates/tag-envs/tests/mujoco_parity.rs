//! Parity with Gymnasium 1.4 / mujoco 3.17.0: replays `data/golden/*.json` (written by
//! `scripts/gymnasium_golden.py`) from the same initial states with the same actions, and matches
//! observations and rewards to 1e-9 and the terminated/truncated flags exactly.
#![cfg(feature = "mujoco")]

use serde::Deserialize;
use tag_envs::mujoco::{Locomotion, locomotion};
use tag_envs::{DelayedReward, Env};

#[derive(Deserialize)]
struct Golden {
    env: String,
    gymnasium: String,
    mujoco: String,
    steps: usize,
    episodes: Vec<Episode>,
}

#[derive(Deserialize)]
struct Episode {
    qpos: Vec<f64>,
    qvel: Vec<f64>,
    obs0: Vec<f64>,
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

fn load(file: &str) -> Golden {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../data/golden")
        .join(file);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// Replays every golden episode; returns (steps, terminations, truncations, max obs diff, max reward diff).
fn replay(kind: Locomotion, file: &str) -> (usize, usize, usize, f64, f64) {
    let g = load(file);
    assert_eq!(g.gymnasium, "1.4.0");
    assert_eq!(g.mujoco, "3.17.0");
    let mut env = locomotion(kind).unwrap();
    assert_eq!(env.id(), g.env);
    let (mut n, mut term, mut trunc, mut dobs, mut drew) = (0, 0, 0, 0.0f64, 0.0f64);
    for (k, ep) in g.episodes.iter().enumerate() {
        env.reset(Some(k as u64)).unwrap();
        let obs0 = env.inner_mut().set_state(&ep.qpos, &ep.qvel).unwrap();
        dobs = dobs.max(max_abs_diff(&obs0, &ep.obs0));
        for (t, s) in ep.steps.iter().enumerate() {
            let r = env.step(&s.action).unwrap();
            let d = max_abs_diff(&r.obs, &s.obs);
            assert!(
                d <= 1e-9,
                "{} episode {k} step {t}: obs differs by {d}",
                g.env
            );
            let dr = (r.reward - s.reward).abs();
            assert!(
                dr <= 1e-9,
                "{} episode {k} step {t}: reward {} vs {}",
                g.env,
                r.reward,
                s.reward
            );
            assert_eq!(
                r.terminated, s.terminated,
                "{} episode {k} step {t}: terminated",
                g.env
            );
            assert_eq!(
                r.truncated, s.truncated,
                "{} episode {k} step {t}: truncated",
                g.env
            );
            dobs = dobs.max(d);
            drew = drew.max(dr);
            n += 1;
            term += usize::from(r.terminated);
            trunc += usize::from(r.truncated);
        }
    }
    assert_eq!(n, g.steps);
    println!(
        "{}: {n} steps, {term} terminated, {trunc} truncated, max |Δobs| {dobs:e}, max |Δr| {drew:e}",
        g.env
    );
    (n, term, trunc, dobs, drew)
}

#[test]
fn hopper_v5_matches_gymnasium() {
    let (n, term, _, dobs, drew) = replay(Locomotion::Hopper, "hopper-v5.json");
    assert!(n >= 1000 && term >= 3);
    assert!(dobs <= 1e-9 && drew <= 1e-9);
}

#[test]
fn walker2d_v5_matches_gymnasium() {
    let (n, term, _, dobs, drew) = replay(Locomotion::Walker2d, "walker2d-v5.json");
    assert!(n >= 1000 && term >= 3);
    assert!(dobs <= 1e-9 && drew <= 1e-9);
}

#[test]
fn half_cheetah_v5_matches_gymnasium() {
    // HalfCheetah never terminates; the golden run crosses the 1000-step time limit once.
    let (n, term, trunc, dobs, drew) = replay(Locomotion::HalfCheetah, "halfcheetah-v5.json");
    assert!(n >= 1000 && term == 0 && trunc == 1);
    assert!(dobs <= 1e-9 && drew <= 1e-9);
}

#[test]
fn spaces_reset_noise_and_bad_input() {
    for (kind, obs_dim, act_dim, h) in [
        (Locomotion::Hopper, 11, 3, 25),
        (Locomotion::Walker2d, 17, 6, 20),
        (Locomotion::HalfCheetah, 17, 6, 10),
    ] {
        let mut env = tag_envs::mujoco::delayed(kind).unwrap();
        assert_eq!(env.interval(), h);
        assert_eq!(env.observation_space().dim(), obs_dim);
        assert_eq!(env.action_space().dim(), act_dim);
        assert_eq!(env.action_space().low(), vec![-1.0; act_dim].as_slice());
        assert_eq!(env.action_space().high(), vec![1.0; act_dim].as_slice());
        assert_eq!(env.max_episode_steps(), Some(1000));
        let a = env.reset(Some(3)).unwrap();
        let b = env.reset(Some(3)).unwrap();
        let c = env.reset(Some(4)).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_eq!(a.len(), obs_dim);
        // Reset noise stays within its scale around qpos0 (uniform for qpos).
        let inner = env.inner().inner();
        let scale = kind.spec().reset_noise_scale;
        for (q, q0) in inner.qpos().iter().zip(inner.init_qpos()) {
            assert!((q - q0).abs() <= scale);
        }
        assert!(env.step(&vec![0.0; act_dim + 1]).is_err());
        let mut nan = vec![0.0; act_dim];
        nan[act_dim - 1] = f64::NAN;
        assert!(env.step(&nan).is_err());
        assert!(env.step(&vec![0.1; act_dim]).is_ok());
    }
}

#[test]
fn delayed_hopper_pays_dense_sum() {
    let mut env = DelayedReward::new(locomotion(Locomotion::Hopper).unwrap(), 25).unwrap();
    let mut dense = 0.0;
    let mut paid = 0.0;
    env.reset(Some(1)).unwrap();
    for t in 1..=1000 {
        let a = [(t as f64 * 0.1).sin(), (t as f64 * 0.2).cos(), 0.3];
        let r = env.step(&a).unwrap();
        dense += r.info.dense_reward.unwrap();
        paid += r.reward;
        if t % 25 != 0 && !r.done() {
            assert_eq!(r.reward, 0.0);
        }
        if r.done() {
            break;
        }
    }
    assert!((paid - dense).abs() < 1e-9, "paid {paid} dense {dense}");
}

#[test]
fn locomotion_envs_are_send() {
    fn send<T: Send>(_: &T) {}
    send(&tag_envs::mujoco::delayed(Locomotion::Hopper).unwrap());
}
