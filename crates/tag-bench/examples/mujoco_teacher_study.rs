//! How should the GP teacher see raw MuJoCo observations (joint angles near 1, velocities up to ±10)? Fits the
//! teacher on an expert's demonstrations in several ways and runs each alone, as a deterministic policy, on the
//! dense env:
//!
//! - the kernel: Matérn ν = 3/2 (the paper names "the Matern kernel" for MuJoCo without ν; 3/2 is
//!   scikit-learn's default) or ν = 5/2, or the squared exponential;
//! - one length-scale or one per state dimension (ARD);
//! - the states as they are, or standardised per dimension by the demonstrations' mean and std (the same map
//!   applied to every state the teacher is asked about).
//!
//! `cargo run --release -p tag-bench --features mujoco --example mujoco_teacher_study -- WEIGHTS [ENV] [PAIRS]`
//! (WEIGHTS: a `SacPolicy` file such as `data/experts/hopper-v5.safetensors`; ENV: hopper, walker2d or
//! halfcheetah, default hopper; PAIRS: default 1000). Records PAIRS pairs on the delayed env (seed 10⁶), then
//! prints per variant: fit time, the teacher's return alone on the dense env (10 episodes, seeds 10⁹ + i), the
//! share of the states those episodes visit with σ² < T_gp = 0.0025 (the paper's MuJoCo threshold), the same
//! share on the expert's own test episodes, and how far the teacher's action is from the expert's there.

use std::time::Instant;

use tag_bench::expert::{PolicyExpert, parse_env, record_demos};
use tag_envs::mujoco::{MAX_EPISODE_STEPS, locomotion};
use tag_envs::{Demonstrations, Env, Expert};
use tag_gp::Family;
use tag_policy::{GpTeacher, GpTeacherConfig, KernelConfig, Teacher, teacher_episode};

type Res<T> = Result<T, Box<dyn std::error::Error>>;

/// The paper's T_gp on delayed MuJoCo (Section V-A-2).
const T_GP: f64 = 0.0025;

fn main() -> Res<()> {
    let mut args = std::env::args().skip(1);
    let weights = std::path::PathBuf::from(args.next().ok_or("give the expert's weights file")?);
    let kind = parse_env(&args.next().unwrap_or_else(|| "hopper".into()))?;
    let pairs: usize = args.next().map(|p| p.parse()).transpose()?.unwrap_or(1000);
    let cmd = "mujoco_teacher_study";
    let demos = record_demos(kind, &weights, pairs, 1, 1_000_000, "-", cmd)?;
    println!(
        "{}: {} pairs in {} episodes, r_max {:.1}",
        demos.provenance.env,
        demos.len(),
        demos.episodes.len(),
        demos.max_return().unwrap_or(f64::NAN)
    );

    // The expert itself on the test episodes, and the states it visits there.
    let mut expert = PolicyExpert::load(&weights)?;
    let mut env = locomotion(kind)?;
    let mut expert_states = Vec::new();
    let mut expert_actions = Vec::new();
    let mut expert_returns = Vec::new();
    for i in 0..10u64 {
        let mut obs = env.reset(Some(1_000_000_000 + i))?;
        let mut ret = 0.0;
        for _ in 0..MAX_EPISODE_STEPS {
            let a = expert.act(&obs)?;
            expert_states.push(obs.clone());
            expert_actions.push(a.clone());
            let s = env.step(&a)?;
            ret += s.reward;
            if s.done() {
                break;
            }
            obs = s.obs;
        }
        expert_returns.push(ret);
    }
    let mean = |xs: &[f64]| xs.iter().sum::<f64>() / xs.len().max(1) as f64;
    println!(
        "expert alone: return {:.1} (10 episodes)",
        mean(&expert_returns)
    );

    // Per-dimension mean and std of the demonstration states.
    let states = demos.states();
    let d = demos.state_dim;
    let mu: Vec<f64> = (0..d)
        .map(|j| states.iter().map(|s| s[j]).sum::<f64>() / states.len() as f64)
        .collect();
    let sd: Vec<f64> = (0..d)
        .map(|j| {
            let v =
                states.iter().map(|s| (s[j] - mu[j]).powi(2)).sum::<f64>() / states.len() as f64;
            v.sqrt().max(1e-6)
        })
        .collect();
    let standardise = |s: &[f64]| -> Vec<f64> {
        s.iter()
            .zip(&mu)
            .zip(&sd)
            .map(|((x, m), s)| (x - m) / s)
            .collect()
    };
    let mut scaled = demos.clone();
    for ep in &mut scaled.episodes {
        for s in &mut ep.states {
            *s = standardise(s);
        }
    }

    for (family, fname) in [
        (Family::Matern32, "Matern 3/2"),
        (Family::Matern52, "Matern 5/2"),
        (Family::SquaredExponential, "SE"),
    ] {
        for ard in [false, true] {
            for std_in in [false, true] {
                let cfg = GpTeacherConfig {
                    kernel: KernelConfig {
                        family,
                        ard,
                        ..KernelConfig::default()
                    },
                    ..GpTeacherConfig::default()
                };
                let fit_on: &Demonstrations = if std_in { &scaled } else { &demos };
                let t = Instant::now();
                let mut teacher = GpTeacher::fit(fit_on, &cfg)?;
                let fit_s = t.elapsed().as_secs_f64();
                let view =
                    |s: &[f64]| -> Vec<f64> { if std_in { standardise(s) } else { s.to_vec() } };
                let mut returns = Vec::new();
                let mut confident = (0usize, 0usize);
                for i in 0..10u64 {
                    let ep = teacher_episode(
                        &mut teacher,
                        &mut env,
                        Some(1_000_000_000 + i),
                        MAX_EPISODE_STEPS,
                        view,
                    )?;
                    returns.push(ep.ret);
                    confident.0 += ep.sigma2.iter().filter(|&&v| v < T_GP).count();
                    confident.1 += ep.sigma2.len();
                }
                // On the expert's own states: σ² and the distance to the expert's action.
                let (mut on_expert, mut dist) = (0usize, 0.0);
                for (s, a) in expert_states.iter().zip(&expert_actions) {
                    if let Some((f, v)) = teacher.advise(&view(s))? {
                        on_expert += usize::from(v < T_GP);
                        dist += f
                            .iter()
                            .zip(a)
                            .map(|(x, y)| (x.clamp(-1.0, 1.0) - y).abs())
                            .sum::<f64>()
                            / a.len() as f64;
                    }
                }
                let ls = teacher
                    .model()
                    .gps()
                    .iter()
                    .map(|g| {
                        let l = g.kernel().length_scales();
                        let (lo, hi) = l
                            .iter()
                            .fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
                        if l.len() == 1 {
                            format!("{lo:.2}")
                        } else {
                            format!("{lo:.2}..{hi:.2}")
                        }
                    })
                    .collect::<Vec<_>>()
                    .join(", ");
                println!(
                    "{fname:10} {:5} {:12}  fit {fit_s:6.1} s  alone {:8.1}  sigma2<T_gp: own {:5.1}% expert's {:5.1}%  |f-a| {:.3}  l [{ls}]",
                    if ard { "ARD" } else { "iso" },
                    if std_in { "standardised" } else { "raw" },
                    mean(&returns),
                    100.0 * confident.0 as f64 / confident.1.max(1) as f64,
                    100.0 * on_expert as f64 / expert_states.len() as f64,
                    dist / expert_states.len() as f64,
                );
            }
        }
    }
    Ok(())
}
