//! Wrappers: the delayed reward pays exactly the dense sum, at the right steps only; statistics; time limit.

use tag_envs::{
    DelayedReward, Env, EnvError, EpisodeStatistics, TimeLimit, pendulum, sparse_reach,
};

fn actions(i: usize) -> Vec<f64> {
    vec![
        ((i as f64) * 0.37).sin() * 0.8,
        ((i as f64) * 0.91).cos() * 0.8,
    ]
}

#[test]
fn delayed_reward_pays_the_dense_sum_at_boundaries_only() {
    for h in [1usize, 3, 7, 25] {
        for seed in 0..20u64 {
            let mut env = DelayedReward::new(sparse_reach(30).unwrap(), h).unwrap();
            env.reset(Some(seed)).unwrap();
            let (mut paid, mut dense, mut since) = (0.0, 0.0, 0.0);
            let mut t = 0;
            loop {
                let r = env.step(&actions(t)).unwrap();
                t += 1;
                let d = r.info.dense_reward.expect("dense reward recorded");
                dense += d;
                since += d;
                if t % h == 0 || r.done() {
                    assert!(
                        (r.reward - since).abs() < 1e-9,
                        "h {h} t {t}: paid {} owed {since}",
                        r.reward
                    );
                    since = 0.0;
                } else {
                    assert_eq!(r.reward, 0.0, "h {h} t {t}: paid between boundaries");
                }
                paid += r.reward;
                if r.done() {
                    break;
                }
            }
            assert!(
                (paid - dense).abs() < 1e-9,
                "h {h} seed {seed}: paid {paid}, dense {dense}"
            );
            assert_eq!(env.held(), 0.0);
        }
    }
}

#[test]
fn delayed_reward_on_truncation_and_statistics() {
    // Pendulum never terminates: the 200-step limit ends it; h = 30 does not divide 200.
    let mut env = EpisodeStatistics::new(DelayedReward::new(pendulum().unwrap(), 30).unwrap());
    let mut undelayed = EpisodeStatistics::new(pendulum().unwrap());
    env.reset(Some(4)).unwrap();
    undelayed.reset(Some(4)).unwrap();
    let mut nonzero = 0;
    for t in 0..200 {
        let a = [((t as f64) * 0.1).sin() * 2.0];
        let r = env.step(&a).unwrap();
        let u = undelayed.step(&a).unwrap();
        assert_eq!(r.info.dense_reward, Some(u.reward));
        if r.reward != 0.0 {
            nonzero += 1;
        }
        assert_eq!(r.truncated, t == 199);
    }
    assert_eq!(nonzero, 200 / 30 + 1);
    let e = &env.episodes()[0];
    let u = &undelayed.episodes()[0];
    assert_eq!(e.length, 200);
    assert!(e.truncated && !e.terminated);
    assert!((e.ret - u.ret).abs() < 1e-9);
    assert_eq!(e.dense_return, u.ret);
    assert_eq!(u.dense_return, u.ret);
}

#[test]
fn statistics_record_each_episode() {
    let mut env = EpisodeStatistics::new(sparse_reach(10).unwrap());
    for seed in 0..5 {
        env.reset(Some(seed)).unwrap();
        let mut ret = 0.0;
        let mut n = 0;
        loop {
            let r = env.step(&[0.0, 0.0]).unwrap();
            ret += r.reward;
            n += 1;
            if r.done() {
                let ep = r
                    .info
                    .episode
                    .expect("last step carries the episode record");
                assert_eq!(ep.length, n);
                assert_eq!(ep.ret, ret);
                break;
            }
            assert!(r.info.episode.is_none());
        }
    }
    assert_eq!(env.episodes().len(), 5);
    assert_eq!(env.take_episodes().len(), 5);
    assert!(env.episodes().is_empty());
}

#[test]
fn wrapper_configuration_errors() {
    assert!(matches!(
        DelayedReward::new(sparse_reach(10).unwrap(), 0),
        Err(EnvError::Config(_))
    ));
    assert!(matches!(
        TimeLimit::new(sparse_reach(10).unwrap(), 0),
        Err(EnvError::Config(_))
    ));
}

#[test]
fn envs_are_send_and_boxable() {
    fn send<T: Send>(_: &T) {}
    let env = EpisodeStatistics::new(DelayedReward::new(sparse_reach(10).unwrap(), 5).unwrap());
    send(&env);
    send(&pendulum().unwrap());
    // Env is object safe: a heterogeneous list of boxed envs.
    let mut envs: Vec<Box<dyn Env + Send>> = vec![Box::new(env), Box::new(pendulum().unwrap())];
    let dims: Vec<usize> = envs.iter().map(|e| e.observation_space().dim()).collect();
    assert_eq!(dims, vec![4, 3]);
    for e in &mut envs {
        let obs = e.reset(Some(1)).unwrap();
        let a = vec![0.0; e.action_space().dim()];
        assert_eq!(e.step(&a).unwrap().obs.len(), obs.len());
    }
}

#[test]
fn the_action_box_maps_to_and_from_the_unit_box_and_rejects_bad_bounds() {
    use tag_envs::ActionBox;
    let b = ActionBox::new(&[-2.0, 0.0], &[2.0, 1.0]).unwrap();
    assert_eq!(b.scale(), &[2.0, 0.5]);
    assert_eq!(b.to_env(&[0.5, -1.0]), vec![1.0, 0.0]);
    assert_eq!(
        b.to_env(&[3.0, 2.0]),
        vec![2.0, 1.0],
        "unit actions are clamped first"
    );
    assert_eq!(b.to_unit(&[1.0, 0.75]), vec![0.5, 0.5]);
    assert_eq!(b.to_unit(&[9.0, -9.0]), vec![1.0, -1.0]);
    let mut a = [5.0, -0.5];
    b.clip(&mut a);
    assert_eq!(a, [2.0, 0.0]);
    for (low, high) in [
        (vec![0.0], vec![0.0]),
        (vec![f64::NEG_INFINITY], vec![1.0]),
        (vec![f64::NAN], vec![1.0]),
        (vec![0.0, 0.0], vec![1.0]),
        (vec![], vec![]),
    ] {
        let e = ActionBox::new(&low, &high).unwrap_err().to_string();
        assert!(e.contains("action box"), "{low:?} {high:?}: {e}");
    }
}
