//! `Env::snapshot` / `Env::restore`: a restored env continues exactly as the original (checkpoints rely on it).

use tag_envs::{DelayedReward, Env, EnvError, EpisodeStatistics, pendulum, sparse_reach};

/// Steps `env` `n` times with a fixed action sequence, resetting (without a seed) at episode ends, and
/// returns every observation and reward as bits.
fn roll(env: &mut dyn Env, n: usize, act: &dyn Fn(usize) -> Vec<f64>) -> Vec<u64> {
    let mut out = Vec::new();
    for i in 0..n {
        let s = env.step(&act(i)).unwrap();
        out.extend(s.obs.iter().map(|x| x.to_bits()));
        out.push(s.reward.to_bits());
        out.push(u64::from(s.terminated) | u64::from(s.truncated) << 1);
        if s.done() {
            out.extend(env.reset(None).unwrap().iter().map(|x| x.to_bits()));
        }
    }
    out
}

fn check(make: &dyn Fn() -> Box<dyn Env>, act: &dyn Fn(usize) -> Vec<f64>) {
    let mut a = make();
    a.reset(Some(7)).unwrap();
    roll(&mut *a, 37, act);
    let snap = a.snapshot().unwrap();
    let text = serde_json::to_string(&snap).unwrap();
    let continued = roll(&mut *a, 200, act);
    let mut b = make();
    b.restore(&serde_json::from_str(&text).unwrap()).unwrap();
    assert_eq!(roll(&mut *b, 200, act), continued);
}

#[test]
fn sparse_reach_stack_resumes_bit_identically() {
    let act = |i: usize| vec![((i * 7) % 5) as f64 * 0.3 - 0.6, 0.4];
    check(&|| Box::new(sparse_reach(10).unwrap()), &act);
    check(
        &|| {
            Box::new(EpisodeStatistics::new(
                DelayedReward::new(sparse_reach(20).unwrap(), 5).unwrap(),
            ))
        },
        &act,
    );
}

#[test]
fn pendulum_resumes_bit_identically() {
    check(&|| Box::new(pendulum().unwrap()), &|i| {
        vec![((i % 9) as f64 - 4.0) * 0.5]
    });
}

#[test]
fn a_foreign_snapshot_is_an_error_not_a_panic() {
    let mut p = pendulum().unwrap();
    p.reset(Some(0)).unwrap();
    let snap = p.snapshot().unwrap();
    let mut s = sparse_reach(10).unwrap();
    let err = s.restore(&snap).unwrap_err();
    assert!(matches!(err, EnvError::Snapshot { .. }), "{err}");
}

/// The MuJoCo stacks the tables use (the delayed envs: `DelayedReward` over `TimeLimit` over the robot), snapped
/// mid-episode and restored into a freshly built env, continue bit for bit through episode ends and the resets
/// that follow (the reset RNG is in the snapshot). The actions are a fixed, state-independent sequence.
#[cfg(feature = "mujoco")]
#[test]
fn mujoco_stacks_resume_bit_identically() {
    use tag_envs::mujoco::{Locomotion, delayed};
    for kind in [
        Locomotion::Hopper,
        Locomotion::Walker2d,
        Locomotion::HalfCheetah,
    ] {
        let m = kind.spec().id.len(); // a cheap, kind-dependent phase for the action pattern
        let act_dim = match kind {
            Locomotion::Hopper => 3,
            _ => 6,
        };
        let act = move |i: usize| -> Vec<f64> {
            (0..act_dim)
                .map(|j| (((i + m) * (j + 3)) % 11) as f64 / 5.0 - 1.0)
                .collect()
        };
        check(&|| Box::new(delayed(kind).unwrap()), &act);
    }
}

/// A Hopper snapshot restored into Walker2d is refused with a message, and the Walker2d env is left usable.
#[cfg(feature = "mujoco")]
#[test]
fn a_mujoco_snapshot_of_another_robot_is_refused() {
    use tag_envs::mujoco::{Locomotion, locomotion};
    let mut h = locomotion(Locomotion::Hopper).unwrap();
    h.reset(Some(1)).unwrap();
    let snap = h.snapshot().unwrap();
    let mut w = locomotion(Locomotion::Walker2d).unwrap();
    w.reset(Some(1)).unwrap();
    let err = w.restore(&snap).unwrap_err();
    assert!(
        matches!(&err, EnvError::Snapshot { message, .. } if message.contains("Hopper-v5")),
        "{err}"
    );
    w.step(&[0.0; 6]).unwrap();
}
