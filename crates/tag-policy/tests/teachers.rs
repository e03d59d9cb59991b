//! The GP and Euclidean teachers on the committed sparse-reach demonstrations.

use std::path::PathBuf;

use tag_envs::{Demonstrations, Env, Expert, SparseReachExpert, sparse_reach};
use tag_gp::Sigma2Reading;
use tag_policy::{EuclideanTeacher, GpTeacher, GpTeacherConfig, Teacher, t_r_from_demos};

fn demos(size: u32) -> Demonstrations {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join(format!("../../data/demos/sparse-reach-L{size}.jsonl"));
    Demonstrations::load(&p).unwrap()
}

fn cosine(a: &[f64], b: &[f64]) -> f64 {
    let dot: f64 = a.iter().zip(b).map(|(x, y)| x * y).sum();
    let na: f64 = a.iter().map(|x| x * x).sum::<f64>().sqrt();
    let nb: f64 = b.iter().map(|x| x * x).sum::<f64>().sqrt();
    dot / (na * nb)
}

#[test]
fn gp_teacher_advises_the_expert_near_demonstrations_and_is_unsure_far_away() {
    for size in [10, 50] {
        let d = demos(size);
        assert_eq!(d.len(), 50);
        let mut teacher = GpTeacher::fit(&d, &GpTeacherConfig::default()).unwrap();
        let mut expert = SparseReachExpert;
        // Near: every demonstration state nudged by 0.005 (in normalised units).
        let mut worst: f64 = 1.0;
        for (s, _) in d.pairs() {
            let near: Vec<f64> = s
                .iter()
                .enumerate()
                .map(|(i, v)| v + if i % 2 == 0 { 0.005 } else { -0.005 })
                .collect();
            let (f, s2) = teacher.advise(&near).unwrap().unwrap();
            let want = expert.act(&near).unwrap();
            worst = worst.min(cosine(&f, &want));
            assert!(s2 < 0.04, "L{size}: σ² {s2} near a demonstration");
        }
        assert!(
            worst > 0.95,
            "L{size}: worst cosine similarity near demonstrations {worst}"
        );
        // Far: states at distance ≥ 0.5 from every demonstration state.
        let states = d.states();
        let mut far_checked = 0;
        for i in 0..2000 {
            let s: Vec<f64> = (0..4)
                .map(|k| (((i * 4 + k) as f64) * 0.618_034).fract())
                .collect();
            let dmin = states
                .iter()
                .map(|t| {
                    t.iter()
                        .zip(&s)
                        .map(|(a, b)| (a - b) * (a - b))
                        .sum::<f64>()
                        .sqrt()
                })
                .fold(f64::INFINITY, f64::min);
            if dmin >= 0.5 {
                let (_, s2) = teacher.advise(&s).unwrap().unwrap();
                assert!(
                    s2 >= 0.04,
                    "L{size}: σ² {s2} at distance {dmin} from the demonstrations"
                );
                far_checked += 1;
            }
        }
        assert!(
            far_checked > 10,
            "L{size}: only {far_checked} far states found"
        );
    }
}

#[test]
fn gp_teacher_round_trips_and_batches() {
    let d = demos(10);
    let mut t = GpTeacher::fit(&d, &GpTeacherConfig::default()).unwrap();
    let path = std::env::temp_dir().join(format!("tag-policy-teacher-{}.json", std::process::id()));
    t.save(&path).unwrap();
    let mut back = GpTeacher::load(&path).unwrap();
    std::fs::remove_file(&path).ok();
    let states: Vec<Vec<f64>> = (0..20)
        .map(|i| vec![0.1 * (i % 10) as f64, 0.5, 0.3, 0.05 * i as f64])
        .collect();
    let batch = t.advise_batch(&states).unwrap();
    for (s, b) in states.iter().zip(&batch) {
        let one = t.advise(s).unwrap().unwrap();
        assert_eq!(back.advise(s).unwrap().unwrap(), one);
        let b = b.as_ref().unwrap();
        assert!(
            (b.1 - one.1).abs() < 1e-12
                && b.0.iter().zip(&one.0).all(|(x, y)| (x - y).abs() < 1e-12)
        );
    }
}

#[test]
fn euclidean_teacher_gives_the_nearest_action_within_t_eu_only() {
    let d = demos(10);
    let mut t = EuclideanTeacher::new(&d, 0.05).unwrap();
    let (s0, a0) = d.pairs().next().unwrap();
    let (a, s2) = t.advise(s0).unwrap().unwrap();
    assert_eq!((a.as_slice(), s2), (a0, 0.0));
    assert!(t.advise(&[5.0, 5.0, 5.0, 5.0]).unwrap().is_none());
    assert!(EuclideanTeacher::new(&d, 0.0).is_err());
    assert!(t.advise(&[0.0; 3]).is_err());
}

#[test]
fn t_r_is_eight_tenths_of_the_demonstrations_mean_return() {
    let d = demos(10);
    let mean = d.episodes.iter().map(|e| e.episode_return()).sum::<f64>() / d.episodes.len() as f64;
    assert!((t_r_from_demos(&d, 0.8).unwrap() - 0.8 * mean).abs() < 1e-12);
    assert!(
        mean > 95.0,
        "expert episodes at L = 10 return about 97.9: {mean}"
    );
    // The env is a consistent source for the same observation layout.
    let mut env = sparse_reach(10).unwrap();
    assert_eq!(env.reset(Some(0)).unwrap().len(), d.state_dim);
}

#[test]
fn t_r_resolves_from_an_absolute_value_or_a_fraction_of_the_demonstrations() {
    use tag_policy::RewardThreshold;
    let d = demos(50);
    let mean = d.episodes.iter().map(|e| e.episode_return()).sum::<f64>() / d.episodes.len() as f64;
    assert_eq!(RewardThreshold::Absolute(80.0).resolve(None).unwrap(), 80.0);
    let t = RewardThreshold::FractionOfDemos(0.8)
        .resolve(Some(mean))
        .unwrap();
    assert!((t - t_r_from_demos(&d, 0.8).unwrap()).abs() < 1e-12);
    assert!(RewardThreshold::FractionOfDemos(0.8).resolve(None).is_err());
}

#[test]
fn a_sigma2_reading_rescales_the_teachers_confidence_and_names_itself_in_the_config() {
    let d = demos(20);
    let paper = GpTeacherConfig::default();
    let normalized = GpTeacherConfig {
        sigma2: Sigma2Reading {
            normalize_y: true,
            noise_in_sigma2: false,
        },
        ..GpTeacherConfig::default()
    };
    // The paper's reading serialises as before (cell ids hash this config); another reading is named.
    let json = |c: &GpTeacherConfig| serde_json::to_string(c).unwrap();
    assert!(!json(&paper).contains("sigma2"), "{}", json(&paper));
    assert!(json(&normalized).contains("\"normalize_y\":true"));
    let back: GpTeacherConfig = serde_json::from_str(&json(&normalized)).unwrap();
    assert_eq!(back, normalized);

    let mut a = GpTeacher::fit(&d, &paper).unwrap();
    let mut b = GpTeacher::fit(&d, &normalized).unwrap();
    // Far from every demonstration the latent variance tends to the prior's 1 and the standardised one to
    // max_i std_i² of the demonstrated actions: that is the scale T_gp is read on.
    let far = vec![0.99, 0.01, 0.01, 0.99];
    let (_, va) = a.advise(&far).unwrap().unwrap();
    let (_, vb) = b.advise(&far).unwrap().unwrap();
    let max_var = (0..d.action_dim)
        .map(|c| {
            let xs: Vec<f64> = d.actions().iter().map(|a| a[c]).collect();
            let m = xs.iter().sum::<f64>() / xs.len() as f64;
            xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / xs.len() as f64
        })
        .fold(0.0, f64::max);
    assert!(va > 0.5 && va <= 1.0, "latent σ² far away: {va}");
    assert!(
        vb < max_var * 1.01 && vb > 0.3 * max_var,
        "standardised σ² far away: {vb} (max var {max_var})"
    );
    // The gate decides on the same rescaled variances as the full advice.
    for t_gp in [0.01, 0.04, 0.2] {
        for s in d.states().iter().take(10) {
            let mut act = vec![0.0; 2];
            let gated = b.advise_gated(s, t_gp, &mut act).unwrap().unwrap();
            let (f, full) = b.advise(s).unwrap().unwrap();
            assert_eq!(gated < t_gp, full < t_gp);
            if full < t_gp {
                assert_eq!((act, gated), (f, full));
            }
        }
    }
    // The local teacher keeps the paper's reading only: refused before any fit, with what to change.
    let local = GpTeacherConfig {
        local: Some(tag_gp::LocalConfig::default()),
        ..normalized
    };
    let err = GpTeacher::fit(&d, &local).unwrap_err().to_string();
    assert!(err.contains("normalize_y"), "{err}");
}
