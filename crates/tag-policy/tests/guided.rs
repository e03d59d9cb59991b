//! The guided policy of eq. 16: gate shares, the δ-box, the mixture density of eq. 17, determinism, errors.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use tag_policy::{
    GuidedParams, GuidedPolicy, PolicyError, Result, RewardShaping, Rule, Source, Teacher,
    lemma1_delta_bound, lemma1_holds_diag,
};

/// A teacher with a fixed advice and confidence.
#[derive(Clone)]
struct Fixed {
    advice: Vec<f64>,
    sigma2: f64,
}

impl Teacher for Fixed {
    fn state_dim(&self) -> usize {
        2
    }
    fn action_dim(&self) -> usize {
        self.advice.len()
    }
    fn advise_into(&mut self, _s: &[f64], action: &mut [f64]) -> Result<Option<f64>> {
        action.copy_from_slice(&self.advice);
        Ok(Some(self.sigma2))
    }
}

fn params(beta: f64) -> GuidedParams {
    GuidedParams {
        beta,
        t_gp: 0.04,
        t_r: 80.0,
        delta: vec![0.1],
    }
}

fn agent(_s: &[f64]) -> std::result::Result<Vec<f64>, PolicyError> {
    Ok(vec![0.0, 0.0])
}

#[test]
fn confident_teacher_is_followed_with_probability_beta_inside_the_delta_box() {
    let teacher = Fixed {
        advice: vec![0.3, 0.95],
        sigma2: 0.01,
    };
    let (low, high) = (vec![-1.0, -1.0], vec![1.0, 1.0]);
    for beta in [0.2, 0.5, 0.9] {
        let mut g = GuidedPolicy::new(teacher.clone(), &params(beta), low.clone(), high.clone(), 7)
            .unwrap();
        let mut teacher_n = 0;
        for _ in 0..100_000 {
            let d = g.decide(&[0.0, 0.0], 10.0, agent).unwrap();
            if d.source == Source::Teacher {
                teacher_n += 1;
                assert!(
                    (d.action[0] - 0.3).abs() <= 0.1 && (d.action[1] - 0.95).abs() <= 0.1,
                    "{:?}",
                    d.action
                );
                assert!(
                    d.action.iter().all(|a| (-1.0..=1.0).contains(a)),
                    "clipped to the action space"
                );
                assert_eq!(d.sigma2, Some(0.01));
            } else {
                assert_eq!(d.action, vec![0.0, 0.0]);
            }
        }
        let share = teacher_n as f64 / 100_000.0;
        assert!(
            (share - beta).abs() < 0.005,
            "beta {beta}: teacher share {share}"
        );
        assert!((g.stats().ratio() - share).abs() < 1e-12);
        assert_eq!(g.take_stats().steps, 100_000);
        assert_eq!(g.stats().steps, 0);
    }
}

#[test]
fn no_teacher_action_when_unconfident_or_when_the_agent_is_good_enough() {
    let (low, high) = (vec![-1.0, -1.0], vec![1.0, 1.0]);
    let unsure = Fixed {
        advice: vec![0.3, 0.3],
        sigma2: 0.04,
    }; // σ² = T_gp is not < T_gp
    let mut g = GuidedPolicy::new(unsure, &params(1.0), low.clone(), high.clone(), 1).unwrap();
    let sure = Fixed {
        advice: vec![0.3, 0.3],
        sigma2: 0.0,
    };
    let mut h = GuidedPolicy::new(sure, &params(1.0), low, high, 1).unwrap();
    for _ in 0..10_000 {
        assert_eq!(
            g.decide(&[0.0, 0.0], 0.0, agent).unwrap().source,
            Source::Agent
        );
        assert_eq!(
            h.decide(&[0.0, 0.0], 80.0, agent).unwrap().source,
            Source::Agent,
            "κ = T_r is not < T_r"
        );
    }
    assert_eq!(g.stats().guided + h.stats().guided, 0);
}

#[test]
fn the_agent_is_asked_only_when_needed() {
    let teacher = Fixed {
        advice: vec![0.0, 0.0],
        sigma2: 0.0,
    };
    let mut g = GuidedPolicy::new(teacher, &params(1.0), vec![-1.0; 2], vec![1.0; 2], 3).unwrap();
    for _ in 0..100 {
        let d = g.decide(
            &[0.0, 0.0],
            0.0,
            |_| -> std::result::Result<Vec<f64>, String> { Err("must not be called".into()) },
        );
        assert!(d.unwrap().guided());
    }
    let err = g.decide(
        &[0.0, 0.0],
        1e9,
        |_| -> std::result::Result<Vec<f64>, String> { Err("boom".into()) },
    );
    assert!(matches!(err, Err(PolicyError::Agent(m)) if m.contains("boom")));
}

/// Eq. 17 in 1-D: (1 − β) N(a; μ, s²) + β/(2δ) 1{|a − f| < δ}, checked bin by bin.
#[test]
fn action_distribution_matches_the_mixture_density_of_eq_17() {
    struct One;
    impl Teacher for One {
        fn state_dim(&self) -> usize {
            1
        }
        fn action_dim(&self) -> usize {
            1
        }
        fn advise_into(&mut self, _s: &[f64], a: &mut [f64]) -> Result<Option<f64>> {
            a[0] = 0.5;
            Ok(Some(0.0))
        }
    }
    let (beta, delta, mu, sd) = (0.4, 0.2, -0.3, 0.5);
    let p = GuidedParams {
        beta,
        t_gp: 0.04,
        t_r: f64::INFINITY,
        delta: vec![delta],
    };
    let mut g = GuidedPolicy::new(One, &p, vec![-10.0], vec![10.0], 11).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let normal = Normal::new(mu, sd).unwrap();
    let n = 400_000;
    let (lo, hi, bins) = (-2.0, 2.0, 40);
    let width = (hi - lo) / bins as f64;
    let mut hist = vec![0usize; bins];
    for _ in 0..n {
        let a = g
            .decide(&[0.0], 0.0, |_| {
                Ok::<_, String>(vec![normal.sample(&mut rng)])
            })
            .unwrap()
            .action[0];
        if (lo..hi).contains(&a) {
            hist[((a - lo) / width) as usize] += 1;
        }
    }
    let pdf = |a: f64| {
        let z = (a - mu) / sd;
        (1.0 - beta) * (-0.5 * z * z).exp() / (sd * (2.0 * std::f64::consts::PI).sqrt())
            + if (a - 0.5).abs() < delta {
                beta / (2.0 * delta)
            } else {
                0.0
            }
    };
    for (b, &count) in hist.iter().enumerate() {
        // Expected mass of the bin by the midpoint rule on 20 sub-intervals.
        let a0 = lo + b as f64 * width;
        let mass: f64 = (0..20)
            .map(|k| pdf(a0 + (k as f64 + 0.5) * width / 20.0) * width / 20.0)
            .sum();
        let expected = mass * n as f64;
        let tol = 5.0 * expected.sqrt() + 0.002 * n as f64 * width;
        assert!(
            (count as f64 - expected).abs() < tol,
            "bin {b} [{a0:.2}): {count} vs expected {expected:.0}"
        );
    }
}

#[test]
fn same_seed_same_decisions() {
    let teacher = Fixed {
        advice: vec![0.3, -0.2],
        sigma2: 0.01,
    };
    let run = |seed| {
        let mut g = GuidedPolicy::new(
            teacher.clone(),
            &params(0.5),
            vec![-1.0; 2],
            vec![1.0; 2],
            seed,
        )
        .unwrap();
        (0..1000)
            .map(|i| g.decide(&[i as f64, 0.0], 0.0, agent).unwrap())
            .collect::<Vec<_>>()
    };
    assert_eq!(run(42), run(42));
    assert_ne!(run(42), run(43));
}

#[test]
fn bad_parameters_are_errors_that_name_them() {
    let t = Fixed {
        advice: vec![0.0, 0.0],
        sigma2: 0.0,
    };
    let mk = |p: GuidedParams| {
        GuidedPolicy::new(t.clone(), &p, vec![-1.0; 2], vec![1.0; 2], 0)
            .err()
            .unwrap()
            .to_string()
    };
    assert!(
        mk(GuidedParams {
            beta: 1.5,
            ..params(0.5)
        })
        .contains("beta")
    );
    assert!(
        mk(GuidedParams {
            beta: f64::NAN,
            ..params(0.5)
        })
        .contains("beta")
    );
    assert!(
        mk(GuidedParams {
            t_gp: 0.0,
            ..params(0.5)
        })
        .contains("t_gp")
    );
    assert!(
        mk(GuidedParams {
            t_r: f64::NAN,
            ..params(0.5)
        })
        .contains("t_r")
    );
    assert!(
        mk(GuidedParams {
            delta: vec![1.0],
            ..params(0.5)
        })
        .contains("delta")
    );
    assert!(
        mk(GuidedParams {
            delta: vec![0.1, 0.0],
            ..params(0.5)
        })
        .contains("delta")
    );
    assert!(
        mk(GuidedParams {
            delta: vec![0.1, 0.1, 0.1],
            ..params(0.5)
        })
        .contains("delta")
    );
    assert!(GuidedPolicy::new(t.clone(), &params(0.5), vec![-1.0], vec![1.0; 2], 0).is_err());
    let mut g = GuidedPolicy::new(t, &params(0.5), vec![-1.0; 2], vec![1.0; 2], 0).unwrap();
    assert!(matches!(
        g.decide(&[f64::NAN, 0.0], 0.0, agent),
        Err(PolicyError::NonFinite { .. })
    ));
    let e = g
        .decide(&[0.0, 0.0], f64::NAN, agent)
        .unwrap_err()
        .to_string();
    assert!(e.contains("kappa") && e.contains("must be a number"), "{e}");
}

#[test]
fn delta_may_be_a_vector_one_entry_per_component() {
    let t = Fixed {
        advice: vec![0.0, 0.0],
        sigma2: 0.0,
    };
    let p = GuidedParams {
        beta: 1.0,
        t_gp: 0.04,
        t_r: 80.0,
        delta: vec![0.01, 0.5],
    };
    let mut g = GuidedPolicy::new(t, &p, vec![-1.0; 2], vec![1.0; 2], 0).unwrap();
    let (mut max0, mut max1) = (0.0f64, 0.0f64);
    for _ in 0..10_000 {
        let a = g.decide(&[0.0, 0.0], 0.0, agent).unwrap().action;
        max0 = max0.max(a[0].abs());
        max1 = max1.max(a[1].abs());
    }
    assert!(max0 <= 0.01 && max0 > 0.009, "{max0}");
    assert!(max1 <= 0.5 && max1 > 0.49, "{max1}");
}

/// δ below the spacing of f64 at the action bound is refused up front with the smallest δ that works; the
/// smallest accepted δ, and an advice so far outside the box that f ± δ round to f, draw without a panic.
#[test]
fn delta_below_the_resolution_of_the_action_bound_is_refused_and_huge_advice_draws_f() {
    let t = Fixed {
        advice: vec![0.5, -1e300],
        sigma2: 0.0,
    };
    let with = |delta: f64| GuidedParams {
        beta: 1.0,
        delta: vec![delta],
        ..params(1.0)
    };
    let err = GuidedPolicy::new(t.clone(), &with(1e-17), vec![-1.0; 2], vec![1.0; 2], 0)
        .err()
        .expect("1e-17 is below the f64 spacing at 1");
    match &err {
        PolicyError::DeltaBelowResolution { component, min, .. } => {
            assert_eq!(*component, 0);
            assert_eq!(*min, f64::EPSILON);
        }
        e => panic!("expected DeltaBelowResolution, got {e}"),
    }
    assert!(err.to_string().contains("use delta >="), "{err}");
    // Against a box of ±1000 the spacing is 1.1e-13: 1e-14 passes at ±1 and fails there.
    assert!(GuidedPolicy::new(t.clone(), &with(1e-14), vec![-1.0; 2], vec![1.0; 2], 0).is_ok());
    assert!(matches!(
        GuidedPolicy::new(t.clone(), &with(1e-14), vec![-1e3; 2], vec![1e3; 2], 0),
        Err(PolicyError::DeltaBelowResolution { .. })
    ));
    let mut g = GuidedPolicy::new(t, &with(f64::EPSILON), vec![-1.0; 2], vec![1.0; 2], 0).unwrap();
    for _ in 0..100 {
        let a = g.decide(&[0.0, 0.0], 0.0, agent).unwrap().action;
        assert!((a[0] - 0.5).abs() <= f64::EPSILON, "{a:?}");
        assert_eq!(
            a[1], -1.0,
            "the advice -1e300 is drawn as itself and clipped"
        );
    }
}

#[test]
fn literal_eq25_follows_whenever_the_teacher_advises() {
    let t = Fixed {
        advice: vec![0.25, -0.5],
        sigma2: 123.0,
    };
    let mut g = GuidedPolicy::literal_eq25(t, vec![-1.0; 2], vec![1.0; 2], 0).unwrap();
    assert_eq!(g.rule(), Rule::Eq25Literal);
    for _ in 0..100 {
        let d = g.decide(&[0.0, 0.0], 1e9, agent).unwrap();
        assert!(d.guided());
        assert_eq!(
            d.action,
            vec![0.25, -0.5],
            "eq. 25 takes the demonstration action exactly"
        );
    }
}

#[test]
fn reward_shaping_and_lemma_1() {
    let s = RewardShaping { c: 0.5 };
    assert_eq!(s.shape(-0.5, true), 0.0);
    assert_eq!(s.shape(-0.5, false), -0.5);
    // 1-D, σ = 1: bound = ½√(2π) ≈ 1.2533.
    assert!((lemma1_delta_bound(0.0, 1) - 1.253_314_137_315_500_3).abs() < 1e-12);
    assert!(lemma1_holds_diag(&[0.1, 0.1], &[0.1, 0.1]));
    // std 0.05 in 2-D: |Σ| = 0.05⁴, bound = ½√(2π)·0.05 ≈ 0.0627.
    assert!(!lemma1_holds_diag(&[0.1, 0.1], &[0.05, 0.05]));
    assert!(lemma1_holds_diag(&[0.06, 0.06], &[0.05, 0.05]));
}

/// A GP teacher seen through `advise_into` only (the trait's default `advise_gated`): the reference for the
/// GP teacher's early-stopping gate.
struct FullAdvice(tag_policy::GpTeacher);

impl Teacher for FullAdvice {
    fn state_dim(&self) -> usize {
        self.0.state_dim()
    }
    fn action_dim(&self) -> usize {
        self.0.action_dim()
    }
    fn advise_into(&mut self, s: &[f64], action: &mut [f64]) -> Result<Option<f64>> {
        self.0.advise_into(s, action)
    }
}

/// The GP teacher stops computing σ²(s) once one action component's variance reaches T_gp; the guided policy's
/// decisions (actions, sources, the random stream) are those of the full advice, bit for bit, on states on
/// both sides of the gate.
#[test]
fn the_gp_teachers_early_gate_decides_as_the_full_advice() {
    use rand::Rng;
    let p = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../data/demos/sparse-reach-L10.jsonl");
    let demos = tag_envs::Demonstrations::load(&p).unwrap();
    let teacher =
        tag_policy::GpTeacher::fit(&demos, &tag_policy::GpTeacherConfig::default()).unwrap();
    let p = params(0.5);
    let (lo, hi) = (vec![-1.0; 2], vec![1.0; 2]);
    let mut gated = GuidedPolicy::new(teacher.clone(), &p, lo.clone(), hi.clone(), 7).unwrap();
    let mut full = GuidedPolicy::new(FullAdvice(teacher), &p, lo, hi, 7).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let states = demos.states();
    let (mut teacher_steps, mut unsure) = (0, 0);
    for i in 0..2000 {
        // Half on a demonstration state (confident), half anywhere in the arena.
        let s: Vec<f64> = if i % 2 == 0 {
            states[i % states.len()].clone()
        } else {
            (0..4).map(|_| rng.random_range(0.0..1.0)).collect()
        };
        let a = gated.decide(&s, 0.0, agent).unwrap();
        let b = full.decide(&s, 0.0, agent).unwrap();
        assert_eq!((&a.action, &a.source), (&b.action, &b.source), "state {i}");
        match (a.sigma2, b.sigma2) {
            (Some(x), Some(y)) if b.source == Source::Teacher => {
                assert_eq!(x.to_bits(), y.to_bits());
                teacher_steps += 1;
            }
            (Some(x), Some(y)) => {
                assert!(x >= p.t_gp && x <= y, "{x} vs {y}");
                unsure += 1;
            }
            (x, y) => assert_eq!(x, y),
        }
    }
    assert!(
        teacher_steps > 100 && unsure > 100,
        "{teacher_steps} {unsure}"
    );
}
