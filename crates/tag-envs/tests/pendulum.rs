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
