//! GAE by hand, configuration and space validation, and the non-finite-loss error of VPG and PPO.

use tag_agents::{Agent, AgentError, Ppo, PpoConfig, Transition, Vpg, VpgConfig, gae};

fn close(a: &[f64], b: &[f64]) {
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        assert!((x - y).abs() < 1e-12, "{a:?} vs {b:?}");
    }
}

/// γ = 0.9, λ = 0.5, V = (0.5, 1.0, 1.5).
/// Rollout 1: t0 ordinary, t1 terminated (its V(s′) = 9 is ignored), t2 truncated and the rollout's last:
///   δ2 = 3 + 0.9·2 − 1.5 = 3.3, A2 = 3.3; δ1 = 2 − 1 = 1, A1 = 1; δ0 = 1 + 0.9·1 − 0.5 = 1.4,
///   A0 = 1.4 + 0.45·1 = 1.85; R = A + V = (2.35, 2, 4.8).
/// Rollout 2: t1 truncated (not terminated): it bootstraps from V(s′) = 9 and ends its episode, t0 chains
///   into it, t2 (the cut) bootstraps from V(s′) = 2:
///   A2 = 3.3; δ1 = 2 + 0.9·9 − 1 = 9.1, A1 = 9.1; A0 = 1.4 + 0.45·9.1 = 5.495.
#[test]
fn gae_hand_computed() {
    let r = [1.0, 2.0, 3.0];
    let v = [0.5, 1.0, 1.5];
    let nv = [1.0, 9.0, 2.0];
    let (a, ret) = gae(
        &r,
        &v,
        &nv,
        &[false, true, false],
        &[false, false, true],
        0.9,
        0.5,
    )
    .unwrap();
    close(&a, &[1.85, 1.0, 3.3]);
    close(&ret, &[2.35, 2.0, 4.8]);
    let (a, ret) = gae(
        &r,
        &v,
        &nv,
        &[false, false, false],
        &[false, true, false],
        0.9,
        0.5,
    )
    .unwrap();
    close(&a, &[1.4 + 0.45 * 9.1, 9.1, 3.3]);
    close(&ret, &[1.4 + 0.45 * 9.1 + 0.5, 10.1, 4.8]);
    // λ = 1, no ends but the cut: discounted sums of rewards plus γ^k V(s′_last) minus V.
    let (a, _) = gae(
        &r,
        &[0.0; 3],
        &[0.0, 0.0, 10.0],
        &[false; 3],
        &[false; 3],
        0.5,
        1.0,
    )
    .unwrap();
    close(&a, &[1.0 + 1.0 + 0.75 + 1.25, 2.0 + 1.5 + 2.5, 3.0 + 5.0]);
    // Lengths and values are checked.
    assert!(matches!(
        gae(&r, &v[..2], &nv, &[false; 3], &[false; 3], 0.9, 0.5),
        Err(AgentError::Dimension { .. })
    ));
    assert!(matches!(
        gae(&r, &v, &nv, &[false; 2], &[false; 3], 0.9, 0.5),
        Err(AgentError::Dimension { .. })
    ));
    assert!(matches!(
        gae(
            &[f64::NAN, 0.0, 0.0],
            &v,
            &nv,
            &[false; 3],
            &[false; 3],
            0.9,
            0.5
        ),
        Err(AgentError::NonFinite { .. })
    ));
}

fn invalid_name<T>(r: tag_agents::Result<T>) -> &'static str {
    match r {
        Err(AgentError::InvalidConfig { name, .. }) => name,
        Err(e) => panic!("expected InvalidConfig, got {e}"),
        Ok(_) => panic!("expected InvalidConfig, got Ok"),
    }
}

#[test]
fn vpg_config_and_space_validation() {
    let new = |c: VpgConfig| Vpg::new(4, &[-1.0; 2], &[1.0; 2], c);
    assert!(new(VpgConfig::default()).is_ok());
    let d = VpgConfig::default;
    assert_eq!(invalid_name(new(VpgConfig { lr: 0.0, ..d() })), "lr");
    assert_eq!(
        invalid_name(new(VpgConfig {
            lr: f64::NAN,
            ..d()
        })),
        "lr"
    );
    assert_eq!(invalid_name(new(VpgConfig { gamma: 1.5, ..d() })), "gamma");
    assert_eq!(
        invalid_name(new(VpgConfig {
            gae_lambda: -0.1,
            ..d()
        })),
        "gae_lambda"
    );
    assert_eq!(
        invalid_name(new(VpgConfig {
            rollout_steps: 0,
            ..d()
        })),
        "rollout_steps"
    );
    assert_eq!(
        invalid_name(new(VpgConfig {
            critic_steps: 0,
            ..d()
        })),
        "critic_steps"
    );
    assert_eq!(
        invalid_name(new(VpgConfig {
            hidden: vec![],
            ..d()
        })),
        "hidden"
    );
    assert_eq!(
        invalid_name(new(VpgConfig {
            hidden: vec![64, 0],
            ..d()
        })),
        "hidden"
    );
    assert_eq!(
        invalid_name(new(VpgConfig {
            max_grad_norm: Some(0.0),
            ..d()
        })),
        "max_grad_norm"
    );
    assert_eq!(
        invalid_name(new(VpgConfig {
            log_std_init: 5.0,
            ..d()
        })),
        "log_std_init"
    );
    // Spaces.
    assert_eq!(invalid_name(Vpg::new(0, &[-1.0], &[1.0], d())), "spaces");
    assert_eq!(invalid_name(Vpg::new(4, &[], &[], d())), "spaces");
    assert_eq!(invalid_name(Vpg::new(4, &[1.0], &[1.0], d())), "spaces");
    assert!(matches!(
        Vpg::new(4, &[-1.0, -1.0], &[1.0], d()),
        Err(AgentError::Dimension { .. })
    ));
    assert!(matches!(
        Vpg::new(4, &[f64::NEG_INFINITY], &[1.0], d()),
        Err(AgentError::NonFinite { .. })
    ));
}

#[test]
fn ppo_config_and_space_validation() {
    let new = |c: PpoConfig| Ppo::new(4, &[-1.0; 2], &[1.0; 2], c);
    let p = new(PpoConfig::default()).unwrap();
    assert_eq!(p.config().clip_ratio, 0.2);
    assert_eq!(p.config().gae_lambda, 0.95);
    assert_eq!(p.config().lr, 1e-3);
    assert_eq!(p.config().gamma, 0.99);
    let d = PpoConfig::default;
    assert_eq!(
        invalid_name(new(PpoConfig {
            clip_ratio: 0.0,
            ..d()
        })),
        "clip_ratio"
    );
    assert_eq!(
        invalid_name(new(PpoConfig {
            clip_ratio: 1.0,
            ..d()
        })),
        "clip_ratio"
    );
    assert_eq!(
        invalid_name(new(PpoConfig {
            update_epochs: 0,
            ..d()
        })),
        "update_epochs"
    );
    assert_eq!(
        invalid_name(new(PpoConfig {
            minibatch_size: 0,
            ..d()
        })),
        "minibatch_size"
    );
    assert_eq!(
        invalid_name(new(PpoConfig {
            entropy_coef: -1.0,
            ..d()
        })),
        "entropy_coef"
    );
    assert_eq!(invalid_name(new(PpoConfig { lr: -1.0, ..d() })), "lr");
    assert_eq!(invalid_name(new(PpoConfig { gamma: -0.1, ..d() })), "gamma");
    assert_eq!(
        invalid_name(new(PpoConfig {
            gae_lambda: 2.0,
            ..d()
        })),
        "gae_lambda"
    );
    assert_eq!(
        invalid_name(new(PpoConfig {
            rollout_steps: 0,
            ..d()
        })),
        "rollout_steps"
    );
    assert_eq!(
        invalid_name(new(PpoConfig {
            max_grad_norm: Some(f64::INFINITY),
            ..d()
        })),
        "max_grad_norm"
    );
    assert_eq!(invalid_name(Ppo::new(4, &[2.0], &[1.0], d())), "spaces");
}

/// Learning starts only when the rollout is full, then the rollout is cleared; bad inputs are errors; a reward
/// that overflows f32 is a `NonFiniteLoss` naming the learner.
fn rollout_cycle_and_errors(mut agent: Box<dyn Agent>, name: &str) {
    let t = |reward: f64, terminated: bool| Transition {
        obs: vec![0.1, 0.2, 0.3, 0.4],
        action: vec![0.5, -0.5],
        reward,
        next_obs: vec![0.2, 0.2, 0.3, 0.4],
        terminated,
        truncated: false,
        guided: true,
    };
    assert!(agent.select_action(&[0.0; 3]).is_err());
    assert!(agent.select_action(&[f64::NAN; 4]).is_err());
    let mut bad = t(0.0, false);
    bad.action = vec![0.0];
    assert!(agent.observe(&bad).is_err());
    for i in 0..4 {
        let a = agent.select_action(&[0.1, 0.2, 0.3, 0.4]).unwrap();
        assert!(a.iter().all(|x| (-1.0..=1.0).contains(x)));
        agent.observe(&t(-0.5, i == 1)).unwrap();
        let u = agent.update().unwrap();
        assert_eq!(u.is_some(), i == 3, "step {i}");
    }
    for _ in 0..4 {
        agent.observe(&t(1e300, false)).unwrap();
    }
    match agent.update() {
        Err(AgentError::NonFiniteLoss { learner, .. }) => assert_eq!(learner, name),
        other => panic!("expected NonFiniteLoss, got {other:?}"),
    }
}

#[test]
fn vpg_rollout_cycle_and_errors() {
    let cfg = VpgConfig {
        rollout_steps: 4,
        hidden: vec![8],
        critic_steps: 3,
        ..VpgConfig::default()
    };
    rollout_cycle_and_errors(
        Box::new(Vpg::new(4, &[-1.0; 2], &[1.0; 2], cfg).unwrap()),
        "VPG",
    );
}

#[test]
fn ppo_rollout_cycle_and_errors() {
    let cfg = PpoConfig {
        rollout_steps: 4,
        hidden: vec![8],
        minibatch_size: 3,
        update_epochs: 2,
        entropy_coef: 0.01,
        ..PpoConfig::default()
    };
    rollout_cycle_and_errors(
        Box::new(Ppo::new(4, &[-1.0; 2], &[1.0; 2], cfg).unwrap()),
        "PPO",
    );
}

/// Spinning Up's PPO update: full-batch policy steps stopped once the approximate KL passes 1.5 × target_kl, V
/// trained apart for `value_steps` steps; a tiny target stops after the first policy step.
#[test]
fn ppo_target_kl_stops_the_policy_passes_and_value_steps_run_apart() {
    let run = |target_kl: Option<f64>| {
        let cfg = PpoConfig {
            rollout_steps: 32,
            hidden: vec![8],
            minibatch_size: 1_000_000,
            update_epochs: 80,
            target_kl,
            value_steps: Some(5),
            lr: 1e-2,
            ..PpoConfig::default()
        };
        let mut ppo = Ppo::new(4, &[-1.0; 2], &[1.0; 2], cfg).unwrap();
        let mut losses = None;
        for i in 0..32 {
            let obs = vec![0.01 * i as f64, 0.2, 0.3, 0.4];
            let action = ppo.select_action(&obs).unwrap();
            ppo.observe(&Transition {
                obs: obs.clone(),
                action: action.clone(),
                reward: action[0],
                next_obs: obs,
                terminated: i % 8 == 7,
                truncated: false,
                guided: false,
            })
            .unwrap();
            losses = ppo.update().unwrap().or(losses);
        }
        losses.unwrap()
    };
    let get = |l: &[(&str, f64)], k: &str| l.iter().find(|(n, _)| *n == k).map(|x| x.1);
    let tight = run(Some(1e-9));
    assert_eq!(get(&tight, "kl_stopped"), Some(1.0));
    // The first step moves the policy off the rollout's; the second sees the KL and stops.
    assert_eq!(get(&tight, "policy_steps"), Some(1.0));
    let loose = run(Some(1e9));
    assert_eq!(get(&loose, "kl_stopped"), Some(0.0));
    assert_eq!(get(&loose, "policy_steps"), Some(80.0));
    assert!(get(&run(None), "policy_steps").is_none());
    let new = |c: PpoConfig| Ppo::new(4, &[-1.0; 2], &[1.0; 2], c);
    assert_eq!(
        invalid_name(new(PpoConfig {
            target_kl: Some(0.0),
            ..PpoConfig::default()
        })),
        "target_kl"
    );
    assert_eq!(
        invalid_name(new(PpoConfig {
            value_steps: Some(0),
            ..PpoConfig::default()
        })),
        "value_steps"
    );
}
