//! Sparse-reach: spaces, seeding, dynamics, the expert, bad input.

use tag_envs::sparse_reach::{PAPER_SIZES, approx_optimal_return};
use tag_envs::{
    Env, EnvError, EpisodeStatistics, Expert, SparseReach, SparseReachExpert, sparse_reach,
};

fn rollout(
    env: &mut impl Env,
    seed: u64,
    actions: &[[f64; 2]],
) -> Vec<(Vec<f64>, f64, bool, bool)> {
    let obs = env.reset(Some(seed)).unwrap();
    let mut out = vec![(obs, 0.0, false, false)];
    for a in actions {
        let r = env.step(a).unwrap();
        let done = r.done();
        out.push((r.obs, r.reward, r.terminated, r.truncated));
        if done {
            break;
        }
    }
    out
}

#[test]
fn spaces_and_shapes() {
    for l in PAPER_SIZES {
        let mut env = sparse_reach(l).unwrap();
        assert_eq!(env.observation_space().dim(), 4);
        assert_eq!(env.observation_space().shape(), &[4]);
        assert_eq!(env.observation_space().low(), &[0.0; 4]);
        assert_eq!(env.observation_space().high(), &[1.0; 4]);
        assert_eq!(env.action_space().dim(), 2);
        assert_eq!(env.action_space().low(), &[-1.0; 2]);
        assert_eq!(env.action_space().high(), &[1.0; 2]);
        assert_eq!(env.max_episode_steps(), Some(2 * l as usize));
        assert_eq!(env.id(), format!("SparseReach-L{l}"));
        let obs = env.reset(Some(3)).unwrap();
        assert_eq!(obs.len(), 4);
        assert!(env.observation_space().contains(&obs));
        let r = env.step(&[0.3, -0.2]).unwrap();
        assert_eq!(r.obs.len(), 4);
        assert!(env.observation_space().contains(&r.obs));
    }
}

#[test]
fn same_seed_same_trajectory_different_seeds_differ() {
    let actions: Vec<[f64; 2]> = (0..40)
        .map(|i| [((i as f64) * 0.7).sin(), ((i as f64) * 1.3).cos()])
        .collect();
    let mut a = sparse_reach(20).unwrap();
    let mut b = sparse_reach(20).unwrap();
    let ta = rollout(&mut a, 42, &actions);
    let tb = rollout(&mut b, 42, &actions);
    assert_eq!(ta, tb);
    // Same env, re-seeded after other episodes: still the same trajectory.
    rollout(&mut a, 7, &actions);
    assert_eq!(rollout(&mut a, 42, &actions), ta);
    let tc = rollout(&mut b, 43, &actions);
    assert_ne!(ta[0].0, tc[0].0);
    // reset(None) continues the stream: two unseeded resets differ, and replaying the seed replays them.
    let mut c = sparse_reach(20).unwrap();
    c.reset(Some(5)).unwrap();
    let n1 = c.reset(None).unwrap();
    let n2 = c.reset(None).unwrap();
    assert_ne!(n1, n2);
    c.reset(Some(5)).unwrap();
    assert_eq!(c.reset(None).unwrap(), n1);
}

#[test]
fn step_rules() {
    let mut env = SparseReach::new(10).unwrap();
    env.reset(Some(1)).unwrap();
    let before = env.agent();
    // A long action is scaled down to length 1 and costs 0.5 (clip to [-1,1]² first, then scale).
    let r = env.step(&[3.0, 3.0]).unwrap();
    let len = r.info.extra("step_length").unwrap();
    assert!((len - 1.0).abs() < 1e-12, "step length {len}");
    if !r.terminated {
        assert!((r.reward + 0.5).abs() < 1e-12, "reward {}", r.reward);
    }
    let after = env.agent();
    let moved = ((after[0] - before[0]).powi(2) + (after[1] - before[1]).powi(2)).sqrt();
    assert!(moved <= 1.0 + 1e-12);
    // A short action is taken as is: cost 0.5 × 0.5.
    let mut env = SparseReach::new(10).unwrap();
    env.reset(Some(2)).unwrap();
    let r = env.step(&[0.3, -0.4]).unwrap();
    if !r.terminated {
        assert!((r.reward + 0.25).abs() < 1e-12, "reward {}", r.reward);
    }
    // The agent stays in the arena.
    let mut env = SparseReach::new(10).unwrap();
    env.reset(Some(3)).unwrap();
    for _ in 0..30 {
        let r = env.step(&[-1.0, 0.0]).unwrap();
        if r.done() {
            break;
        }
        assert!(env.agent()[0] >= 0.0);
    }
    // Every reset: target farther than the reach radius, both in the arena, obs = positions / L.
    let mut env = SparseReach::new(10).unwrap();
    for s in 0..500 {
        let obs = env.reset(Some(s)).unwrap();
        assert!(env.distance() > 1.0);
        let (t, a) = (env.target(), env.agent());
        assert_eq!(
            obs,
            vec![t[0] / 10.0, t[1] / 10.0, a[0] / 10.0, a[1] / 10.0]
        );
    }
}

#[test]
fn time_limit_truncates_at_2l() {
    let mut env = sparse_reach(10).unwrap();
    env.reset(Some(9)).unwrap();
    let mut n = 0;
    loop {
        let r = env.step(&[0.0, 0.0]).unwrap();
        n += 1;
        assert!(!r.terminated);
        assert_eq!(r.reward, 0.0);
        if r.truncated {
            break;
        }
    }
    assert_eq!(n, 20);
    assert!(matches!(
        env.step(&[0.0, 0.0]),
        Err(EnvError::NeedsReset { .. })
    ));
}

#[test]
fn expert_reaches_target_every_episode_with_near_optimal_return() {
    for l in PAPER_SIZES {
        let mut env = EpisodeStatistics::new(sparse_reach(l).unwrap());
        let mut expert = SparseReachExpert;
        for seed in 0..1000u64 {
            let mut obs = env.reset(Some(seed)).unwrap();
            loop {
                let a = expert.act(&obs).unwrap();
                let r = env.step(&a).unwrap();
                let done = r.done();
                obs = r.obs;
                if done {
                    break;
                }
            }
        }
        let eps = env.episodes();
        assert_eq!(eps.len(), 1000);
        assert!(
            eps.iter()
                .all(|e| e.terminated && e.success && !e.truncated),
            "L = {l}: an episode failed"
        );
        let mean = eps.iter().map(|e| e.ret).sum::<f64>() / eps.len() as f64;
        let formula = approx_optimal_return(l);
        println!("L = {l}: expert mean return {mean:.3} over 1000 seeds (formula {formula:.3})");
        assert!(
            (mean - formula).abs() < 1.0,
            "L = {l}: mean {mean} vs formula {formula}"
        );
    }
}

#[test]
fn bad_input_is_an_error() {
    let mut env = sparse_reach(10).unwrap();
    assert!(matches!(
        env.step(&[0.0, 0.0]),
        Err(EnvError::NeedsReset { .. })
    ));
    env.reset(Some(0)).unwrap();
    match env.step(&[0.0]) {
        Err(EnvError::Dimension {
            expected: 2,
            got: 1,
            ..
        }) => {}
        other => panic!("expected a dimension error, got {other:?}"),
    }
    match env.step(&[0.0, f64::NAN]) {
        Err(e @ EnvError::NonFinite { index: 1, .. }) => assert!(e.to_string().contains("finite")),
        other => panic!("expected a non-finite error, got {other:?}"),
    }
    assert!(matches!(
        env.step(&[f64::INFINITY, 0.0]),
        Err(EnvError::NonFinite { index: 0, .. })
    ));
    // A rejected action does not consume a step: the episode goes on.
    assert!(env.step(&[0.1, 0.1]).is_ok());
    assert!(matches!(SparseReach::new(1), Err(EnvError::Config(_))));
    assert!(SparseReachExpert.act(&[0.1, 0.2]).is_err());
}

#[test]
fn fixed_target_variant_keeps_the_target_and_draws_the_start() {
    let mut env = SparseReach::new(10)
        .unwrap()
        .with_fixed_target([5.0, 5.0])
        .unwrap();
    assert_eq!(env.fixed_target(), Some([5.0, 5.0]));
    let mut starts = Vec::new();
    for seed in 0..20 {
        let obs = env.reset(Some(seed)).unwrap();
        assert_eq!(
            &obs[..2],
            &[0.5, 0.5],
            "the target is the fixed point, normalised"
        );
        assert!(
            env.distance() > 1.0,
            "the start is outside the reach radius"
        );
        starts.push([obs[2], obs[3]]);
    }
    starts.dedup();
    assert_eq!(starts.len(), 20, "every seed draws its own start");
    // Same seed, same start.
    let a = env.reset(Some(3)).unwrap();
    let b = env.reset(Some(3)).unwrap();
    assert_eq!(a, b);
    // The family names, and the family's env: the centre, 2L steps.
    for f in tag_envs::SparseReachFamily::ALL {
        assert_eq!(tag_envs::SparseReachFamily::parse(f.name()).unwrap(), f);
    }
    assert!(tag_envs::SparseReachFamily::parse("sparse-reach-moving").is_err());
    let mut fam = tag_envs::SparseReachFamily::FixedCentre.make(20).unwrap();
    assert_eq!(fam.max_episode_steps(), Some(40));
    assert_eq!(&fam.reset(Some(0)).unwrap()[..2], &[0.5, 0.5]);
    assert_ne!(
        env.id(),
        sparse_reach(10).unwrap().id(),
        "the variant has its own id"
    );
    // Bad targets are configuration errors, not panics.
    for bad in [[-0.1, 5.0], [5.0, 10.5], [f64::NAN, 1.0]] {
        let err = SparseReach::new(10).unwrap().with_fixed_target(bad);
        assert!(matches!(err, Err(EnvError::Config(_))), "{bad:?}");
    }
}

/// The readings' options: arena-unit observations are the unit ones times L, the time limit is factor × L, a
/// smaller reach radius needs a closer approach; bad options are errors, and the defaults are the tables' env.
#[test]
fn options_change_only_what_they_name() {
    use tag_envs::{Observation, SparseReachFamily, SparseReachOptions};
    let fam = SparseReachFamily::RandomTarget;
    let arena = SparseReachOptions {
        observation: Observation::Arena,
        time_limit_factor: 3,
        ..SparseReachOptions::default()
    };
    let (mut unit, mut raw) = (fam.make(20).unwrap(), fam.make_with(20, &arena).unwrap());
    assert_eq!(raw.max_episode_steps(), Some(60));
    assert_eq!(unit.max_episode_steps(), Some(40));
    assert_eq!(raw.observation_space().high(), &[20.0; 4]);
    let (a, b) = (unit.reset(Some(5)).unwrap(), raw.reset(Some(5)).unwrap());
    for (x, y) in a.iter().zip(&b) {
        assert!((x * 20.0 - y).abs() < 1e-12, "{x} {y}");
    }
    let (sa, sb) = (
        unit.step(&[0.3, -0.2]).unwrap(),
        raw.step(&[0.3, -0.2]).unwrap(),
    );
    assert_eq!(sa.reward, sb.reward);
    assert_ne!(unit.id(), raw.id());
    // The default options are the tables' env, id included.
    let same = fam.make_with(20, &SparseReachOptions::default()).unwrap();
    assert_eq!(same.id(), unit.id());
    for bad in [
        SparseReachOptions {
            time_limit_factor: 0,
            ..SparseReachOptions::default()
        },
        SparseReachOptions {
            reach_radius: 0.0,
            ..SparseReachOptions::default()
        },
        SparseReachOptions {
            reach_radius: 10.5,
            ..SparseReachOptions::default()
        },
    ] {
        assert!(fam.make_with(20, &bad).is_err(), "{bad:?}");
    }
    // A radius of 0.5: the scripted expert from a point 0.8 away needs a step before it counts as reached.
    let small = SparseReachOptions {
        reach_radius: 0.5,
        ..SparseReachOptions::default()
    };
    let mut env = fam.make_with(20, &small).unwrap();
    let mut expert = tag_envs::SparseReachExpert;
    let mut obs = env.reset(Some(1)).unwrap();
    let mut reached_at = None;
    for t in 0..40 {
        let a = tag_envs::Expert::act(&mut expert, &obs).unwrap();
        let s = env.step(&a).unwrap();
        obs = s.obs.clone();
        if s.terminated {
            let d = s
                .info
                .extras
                .iter()
                .find(|(k, _)| *k == "distance")
                .unwrap()
                .1;
            assert!(d <= 0.5, "reached at distance {d}");
            reached_at = Some(t);
            break;
        }
    }
    assert!(reached_at.is_some());
}
