//! Unit-level checks: seeded init, replay buffer, gradient clipping, SAC errors.

use candle_core::{Device, Tensor};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tag_agents::nn::{Mlp, clip_grad_norm, uniform_fan_in};
use tag_agents::{Agent, AgentError, ReplayBuffer, Sac, SacConfig, Transition};

#[test]
fn init_is_seeded_and_within_pytorch_bounds() {
    let a = uniform_fan_in(&mut ChaCha8Rng::seed_from_u64(3), 16, 4096);
    let b = uniform_fan_in(&mut ChaCha8Rng::seed_from_u64(3), 16, 4096);
    let c = uniform_fan_in(&mut ChaCha8Rng::seed_from_u64(4), 16, 4096);
    assert_eq!(a, b);
    assert_ne!(a, c);
    assert!(a.iter().all(|x| x.abs() < 0.25));
    // U(−¼, ¼): mean 0, variance 1/48 ≈ 0.0208.
    let mean = a.iter().map(|&x| x as f64).sum::<f64>() / a.len() as f64;
    let var = a.iter().map(|&x| (x as f64 - mean).powi(2)).sum::<f64>() / a.len() as f64;
    assert!(mean.abs() < 0.01, "mean {mean}");
    assert!((var - 1.0 / 48.0).abs() < 0.002, "var {var}");
}

#[test]
fn mlp_same_seed_same_output() {
    let dev = Device::Cpu;
    let x = Tensor::from_vec(vec![0.1f32, -0.2, 0.3, 0.5, 0.0, -1.0], (2, 3), &dev).unwrap();
    let f = |s| {
        let m = Mlp::new(&[3, 8, 2], &mut ChaCha8Rng::seed_from_u64(s), &dev).unwrap();
        m.forward(&x).unwrap().to_vec2::<f32>().unwrap()
    };
    assert_eq!(f(1), f(1));
    assert_ne!(f(1), f(2));
    assert!(Mlp::new(&[3], &mut ChaCha8Rng::seed_from_u64(0), &dev).is_err());
}

#[test]
fn clip_grad_norm_scales_to_max_norm() {
    let (mut w, mut b) = (vec![3.0f32, -4.0], vec![12.0f32]);
    let norm = clip_grad_norm(&mut [&mut w, &mut b], 0.5);
    assert!((norm - 13.0).abs() < 1e-9, "norm before clipping {norm}");
    let scale = (0.5 / (13.0 + 1e-6)) as f32;
    assert_eq!(
        (w.clone(), b.clone()),
        (vec![3.0 * scale, -4.0 * scale], vec![12.0 * scale])
    );
    let sq: f32 = w.iter().chain(&b).map(|x| x * x).sum();
    assert!((sq.sqrt() - 0.5).abs() < 1e-6, "clipped norm {}", sq.sqrt());
    // Under the limit: unchanged.
    let before = (w.clone(), b.clone());
    let again = clip_grad_norm(&mut [&mut w, &mut b], 10.0);
    assert!((again - 0.5).abs() < 1e-6);
    assert_eq!((w, b), before);
}

#[test]
fn replay_buffer_ring_and_seeded_sampling() {
    let mut b = ReplayBuffer::new(1, 1, 3).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    assert!(matches!(
        b.sample(1, &mut rng),
        Err(AgentError::BufferTooSmall { len: 0, batch: 1 })
    ));
    for i in 0..5 {
        let x = i as f64;
        b.push(&[x], &[-x], x, &[x + 1.0], i == 4).unwrap();
    }
    assert_eq!(b.len(), 3);
    assert!(b.sample(4, &mut rng).is_err());
    let draw = |seed| {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..60)
            .map(|_| b.sample(3, &mut rng).unwrap())
            .collect::<Vec<_>>()
    };
    assert_eq!(draw(9), draw(9));
    assert_ne!(draw(9), draw(10));
    let mut s1 = b.sample(3, &mut rng).unwrap();
    for s in draw(9) {
        s1.obs.extend(s.obs);
        s1.action.extend(s.action);
        s1.reward.extend(s.reward);
        s1.next_obs.extend(s.next_obs);
        s1.terminated.extend(s.terminated);
    }
    // Only transitions 2, 3, 4 remain; each row is consistent; all three are drawn.
    for v in [2.0, 3.0, 4.0] {
        assert!(s1.obs.contains(&v));
    }
    for r in 0..s1.obs.len() {
        let o = s1.obs[r];
        assert!([2.0, 3.0, 4.0].contains(&o));
        assert_eq!(s1.action[r], -o);
        assert_eq!(s1.reward[r], o);
        assert_eq!(s1.next_obs[r], o + 1.0);
        assert_eq!(s1.terminated[r], if o == 4.0 { 1.0 } else { 0.0 });
    }
    assert!(b.push(&[f64::NAN], &[0.0], 0.0, &[0.0], false).is_err());
    assert!(b.push(&[0.0, 1.0], &[0.0], 0.0, &[0.0], false).is_err());
    assert!(ReplayBuffer::new(1, 1, 0).is_err());
}

#[test]
fn sac_rejects_bad_input_and_config() {
    let cfg = SacConfig::default();
    assert!(Sac::new(3, &[-1.0], &[1.0, 2.0], cfg.clone()).is_err());
    assert!(Sac::new(3, &[1.0], &[-1.0], cfg.clone()).is_err());
    let bad_lr = SacConfig {
        lr: -1.0,
        ..cfg.clone()
    };
    let msg = Sac::new(3, &[-1.0], &[1.0], bad_lr)
        .err()
        .unwrap()
        .to_string();
    assert!(msg.contains("lr"), "{msg}");
    let mut sac = Sac::new(3, &[-2.0], &[2.0], cfg).unwrap();
    assert!(sac.select_action(&[0.0, 1.0]).is_err());
    assert!(sac.act_deterministic(&[0.0, f64::NAN, 1.0]).is_err());
    let a = sac.act_deterministic(&[0.0, 1.0, 0.5]).unwrap();
    assert!(a.len() == 1 && a[0].abs() <= 2.0);
}

#[test]
fn sac_non_finite_loss_is_an_error_naming_learner_and_loss() {
    let cfg = SacConfig {
        hidden: vec![8],
        batch_size: 4,
        warmup_steps: 4,
        ..SacConfig::default()
    };
    let mut sac = Sac::new(1, &[-1.0], &[1.0], cfg).unwrap();
    for i in 0..4 {
        sac.observe(&Transition {
            obs: vec![i as f64],
            action: vec![0.0],
            reward: 1e38, // finite in f64 and f32; its square overflows f32
            next_obs: vec![0.0],
            terminated: false,
            truncated: false,
            guided: false,
        })
        .unwrap();
    }
    let err = sac
        .update()
        .expect_err("an infinite critic loss must be an error");
    assert!(
        matches!(
            err,
            AgentError::NonFiniteLoss {
                learner: "SAC",
                loss: "critic",
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("SAC: the critic loss"));
}

/// Only termination stops bootstrapping: from a self-loop s → s with r = 1 and γ = 0.5, Q → 1 when every
/// transition terminates and Q → 1 / (1 − γ) = 2 when every transition is only truncated (α kept ≈ 0).
#[test]
fn sac_bootstraps_through_truncation_not_termination() {
    let q_after = |terminated: bool| {
        let cfg = SacConfig {
            hidden: vec![16],
            batch_size: 16,
            warmup_steps: 16,
            gamma: 0.5,
            init_alpha: 1e-6,
            ..SacConfig::default()
        };
        let mut sac = Sac::new(1, &[-1.0], &[1.0], cfg).unwrap();
        for _ in 0..16 {
            sac.observe(&Transition {
                obs: vec![0.0],
                action: vec![0.0],
                reward: 1.0,
                next_obs: vec![0.0],
                terminated,
                truncated: !terminated,
                guided: false,
            })
            .unwrap();
        }
        for _ in 0..1500 {
            sac.update().unwrap().unwrap();
        }
        sac.q_value(&[0.0], &[0.0]).unwrap()
    };
    let (q_term, q_trunc) = (q_after(true), q_after(false));
    println!("Q terminated {q_term}, truncated {q_trunc}");
    assert!((q_term - 1.0).abs() < 0.05, "terminated: Q = {q_term}");
    assert!((q_trunc - 2.0).abs() < 0.15, "truncated: Q = {q_trunc}");
}

#[test]
fn learners_and_records_can_move_across_threads() {
    fn send<T: Send>() {}
    send::<Sac>();
    send::<ReplayBuffer>();
    send::<tag_agents::EpochRecord>();
    send::<tag_policy::GuidedPolicy<tag_policy::GpTeacher>>();
}

/// Spinning Up's schedule: learning from `update_after` transitions on while actions stay uniform until
/// `warmup_steps`; updates every `update_every` transitions, that many gradient steps at once; a fixed α.
#[test]
fn sac_update_cadence_and_fixed_alpha_follow_the_config() {
    let cfg = SacConfig {
        hidden: vec![8],
        batch_size: 4,
        warmup_steps: 100,
        update_after: Some(10),
        update_every: Some(5),
        fixed_alpha: Some(0.2),
        ..SacConfig::default()
    };
    let mut sac = Sac::new(1, &[-1.0], &[1.0], cfg).unwrap();
    let mut updated_at = Vec::new();
    for t in 1..=30 {
        sac.observe(&Transition {
            obs: vec![0.1 * t as f64 % 1.0],
            action: vec![0.0],
            reward: 1.0,
            next_obs: vec![0.0],
            terminated: false,
            truncated: false,
            guided: false,
        })
        .unwrap();
        if let Some(losses) = sac.update().unwrap() {
            updated_at.push(t);
            let alpha = losses.iter().find(|(k, _)| *k == "alpha").unwrap().1;
            assert!((alpha - 0.2).abs() < 1e-6, "alpha {alpha}");
        }
    }
    assert_eq!(updated_at, vec![10, 15, 20, 25, 30]);
    assert!((sac.alpha().unwrap() - 0.2).abs() < 1e-6);
    let bad = SacConfig {
        update_every: Some(0),
        ..SacConfig::default()
    };
    assert!(Sac::new(1, &[-1.0], &[1.0], bad).is_err());
    let bad = SacConfig {
        fixed_alpha: Some(-1.0),
        ..SacConfig::default()
    };
    assert!(Sac::new(1, &[-1.0], &[1.0], bad).is_err());
}
