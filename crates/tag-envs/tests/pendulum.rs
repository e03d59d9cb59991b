//! Pendulum-v1 dynamics against numbers computed by hand from Gymnasium's equations.

use std::f64::consts::PI;

use tag_envs::pendulum::{Pendulum, angle_normalize};
use tag_envs::{Env, EnvError, pendulum};

#[test]
fn one_step_matches_the_equations() {
    let mut env = Pendulum::new().unwrap();
    env.set_state(0.5, -0.3).unwrap();
    let r = env.step(&[1.5]).unwrap();
    // newthdot = -0.3 + (15 sin 0.5 + 3·1.5)·0.05 ; newth = 0.5 + newthdot·0.05
    let thdot = -0.3 + (15.0 * 0.5f64.sin() + 4.5) * 0.05;
    let th = 0.5 + thdot * 0.05;
    assert!((r.obs[0] - th.cos()).abs() < 1e-15);
    assert!((r.obs[1] - th.sin()).abs() < 1e-15);
    assert!((r.obs[2] - thdot).abs() < 1e-15);
    let cost = 0.25 + 0.1 * 0.09 + 0.001 * 2.25;
    assert!((r.reward + cost).abs() < 1e-15, "reward {}", r.reward);
    assert!(!r.terminated && !r.truncated);
    // The torque is clipped to 2 and the speed to 8.
    env.set_state(0.0, 7.9).unwrap();
    let r = env.step(&[10.0]).unwrap();
    assert_eq!(r.obs[2], 8.0);
    assert!((r.reward + (0.1 * 7.9 * 7.9 + 0.004)).abs() < 1e-12);
}

#[test]
fn angle_normalize_wraps_like_python() {
    assert!((angle_normalize(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
    assert!((angle_normalize(-3.0 * PI / 2.0) - PI / 2.0).abs() < 1e-12);
    assert!((angle_normalize(0.25) - 0.25).abs() < 1e-15);
}

#[test]
fn reset_ranges_seeding_and_time_limit() {
    let mut env = pendulum().unwrap();
    for s in 0..200 {
        let obs = env.reset(Some(s)).unwrap();
        let [th, thdot] = env.inner().state();
        assert!((-PI..PI).contains(&th) && (-1.0..1.0).contains(&thdot));
        assert_eq!(obs, vec![th.cos(), th.sin(), thdot]);
    }
    let a = env.reset(Some(11)).unwrap();
    let b = env.reset(Some(11)).unwrap();
    let c = env.reset(Some(12)).unwrap();
    assert_eq!(a, b);
    assert_ne!(a, c);
    let mut n = 0;
    loop {
        n += 1;
        if env.step(&[0.0]).unwrap().truncated {
            break;
        }
    }
    assert_eq!(n, 200);
    env.reset(None).unwrap();
    assert!(matches!(
        env.step(&[0.0, 1.0]),
        Err(EnvError::Dimension { .. })
    ));
    assert!(matches!(
        env.step(&[f64::NEG_INFINITY]),
        Err(EnvError::NonFinite { .. })
    ));
}

#[derive(serde::Deserialize)]
struct Golden {
    gymnasium: String,
    steps: usize,
    episodes: Vec<GoldenEpisode>,
}

#[derive(serde::Deserialize)]
struct GoldenEpisode {
    state: [f64; 2],
    obs0: Vec<f64>,
    steps: Vec<GoldenStep>,
}

#[derive(serde::Deserialize)]
struct GoldenStep {
    action: Vec<f64>,
    state: [f64; 2],
    obs: Vec<f64>,
    reward: f64,
    terminated: bool,
    truncated: bool,
}

/// Replays Gymnasium's Pendulum-v1 (data/golden/pendulum-v1.json, from scripts/gymnasium_golden.py) from
/// its start states: the float64 state and the reward to 1e-12, the observation to float32 precision
/// (Gymnasium returns float32 observations, we return f64), the flags exactly.
#[test]
fn matches_gymnasium_pendulum_v1() {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/golden/pendulum-v1.json");
    let g: Golden = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(g.gymnasium, "1.4.0");
    let mut env = pendulum().unwrap();
    let (mut n, mut trunc, mut dstate, mut dr) = (0, 0, 0.0f64, 0.0f64);
    for ep in &g.episodes {
        env.reset(None).unwrap();
        env.inner_mut().set_state(ep.state[0], ep.state[1]).unwrap();
        let [th, thdot] = env.inner().state();
        let obs0 = [th.cos(), th.sin(), thdot];
        for (a, b) in obs0.iter().zip(&ep.obs0) {
            assert!((a - b).abs() <= 1e-6);
        }
        for (t, s) in ep.steps.iter().enumerate() {
            let r = env.step(&s.action).unwrap();
            let st = env.inner().state();
            let d = (st[0] - s.state[0]).abs().max((st[1] - s.state[1]).abs());
            assert!(d <= 1e-12, "step {t}: state {st:?} vs {:?}", s.state);
            assert!(
                (r.reward - s.reward).abs() <= 1e-12,
                "step {t}: reward {} vs {}",
                r.reward,
                s.reward
            );
            for (a, b) in r.obs.iter().zip(&s.obs) {
                assert!(
                    (a - b).abs() <= 1e-6,
                    "step {t}: obs {:?} vs {:?}",
                    r.obs,
                    s.obs
                );
            }
            assert_eq!(
                (r.terminated, r.truncated),
                (s.terminated, s.truncated),
                "step {t}"
            );
            dstate = dstate.max(d);
            dr = dr.max((r.reward - s.reward).abs());
            n += 1;
            trunc += usize::from(r.truncated);
        }
    }
    println!("Pendulum-v1: {n} steps, {trunc} truncated, max |Δstate| {dstate:e}, max |Δr| {dr:e}");
    assert_eq!(n, g.steps);
    assert_eq!(trunc, 3);
}
