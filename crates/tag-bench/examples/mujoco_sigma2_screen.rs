//! Does the paper's T_gp = 0.0025 let Table IV's teacher act? A screen of the readings of σ²(s) (eq. 14) and of
//! how the 1000 demonstration pairs are taken, measured where TAG-SAC starts: the states of its first two
//! epochs (10 000 steps), in which SAC's warm-up acts uniformly at random and the guided policy of eq. 16 takes
//! the teacher's action when ξ < β and σ²(s) < T_gp (κ is below T_r then).
//!
//! Per robot, per K (the pairs spread over K seeded episodes of the committed expert on the delayed env,
//! `Demonstrations::record_spread`: K = 1 is the committed file) and per reading:
//!
//! - the fit: Table IV's teacher (Matérn 3/2, ARD, fitted noise, one GP per action component) with or without
//!   a fitted amplitude σ_f² (scikit-learn's `ConstantKernel() * Matern`), on raw or standardised actions
//!   (`normalize_y`);
//! - σ² with or without the noise σ_n² (scikit-learn's `WhiteKernel` adds it to the predicted std), read off the
//!   same fit.
//!
//! It prints one Markdown row per reading: the fitted noise and amplitude (range over components), the guided
//! ratio over the 10 000 steps (the share that took the teacher's action: Table IV's TAG-SAC in its first
//! two epochs, up to the RNG streams), the share of the visited states with σ²(s) < T_gp, and that share on 5
//! episodes of the expert itself (where a teacher should be confident).
//!
//! `RAYON_NUM_THREADS=1 cargo run --release -p tag-bench --features mujoco --example mujoco_sigma2_screen --
//! [ROBOT|all] [K,K,...] [FIT,FIT,...]` (default: all robots, K = 1,5,20, and the fits paper (σ_f² = 1, raw
//! actions), normalize, amplitude, both).

use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tag_bench::expert::{PolicyExpert, demos_path, expert_path, parse_env, record_demos};
use tag_envs::mujoco::{Locomotion, MAX_EPISODE_STEPS, delayed, locomotion};
use tag_envs::{ActionBox, Demonstrations, Env, Expert};
use tag_gp::{Family, Sigma2Reading};
use tag_policy::guidelines::confident_share;
use tag_policy::{GpTeacher, GpTeacherConfig, GuidedParams, GuidedPolicy, KernelConfig, Source};

type Res<T> = Result<T, Box<dyn std::error::Error>>;

/// Table IV's guided-policy parameters (Section V-A-2; δ ours, as in `table-4.toml`).
const T_GP: f64 = 0.0025;
const BETA: f64 = 0.5;
const DELTA: f64 = 0.1;
/// Table IV's first two epochs of 5000 env steps: SAC's 10 000 warm-up steps.
const STEPS: usize = 10_000;
/// The committed demonstrations' base seed (`cargo xtask-mujoco demos`).
const DEMO_SEED: u64 = 1_000_000;

/// The fit: Table IV's teacher with or without an amplitude, on raw or standardised actions.
fn config(amplitude: bool, normalize_y: bool) -> GpTeacherConfig {
    GpTeacherConfig {
        kernel: KernelConfig {
            family: Family::Matern32,
            ard: true,
            amplitude: amplitude.then_some(1.0),
            ..KernelConfig::default()
        },
        sigma2: Sigma2Reading {
            normalize_y,
            noise_in_sigma2: false,
        },
        ..GpTeacherConfig::default()
    }
}

/// The guided policy over a uniformly random agent for [`STEPS`] steps of the delayed env: (guided ratio,
/// visited states).
fn guided_run(kind: Locomotion, teacher: GpTeacher) -> Res<(f64, Vec<Vec<f64>>)> {
    let mut env = delayed(kind)?;
    let space = env.action_space().clone();
    let (low, high) = (space.low().to_vec(), space.high().to_vec());
    let params = GuidedParams {
        beta: BETA,
        t_gp: T_GP,
        t_r: f64::INFINITY,
        delta: vec![DELTA],
    };
    let mut guide = GuidedPolicy::new(teacher, &params, low.clone(), high.clone(), 0)?;
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut states = Vec::with_capacity(STEPS);
    let mut episode = 0;
    let mut obs = env.reset(Some(1_000_000_000))?;
    let mut guided = 0usize;
    for _ in 0..STEPS {
        states.push(obs.clone());
        let d = guide.decide(&obs, f64::NEG_INFINITY, |_| {
            Ok::<_, String>(
                low.iter()
                    .zip(&high)
                    .map(|(l, h)| rng.random_range(*l..*h))
                    .collect(),
            )
        })?;
        guided += usize::from(d.source == Source::Teacher);
        let s = env.step(&d.action)?;
        obs = if s.done() {
            episode += 1;
            env.reset(Some(1_000_000_000 + episode))?
        } else {
            s.obs
        };
    }
    Ok((guided as f64 / STEPS as f64, states))
}

/// The expert's states on 5 deterministic episodes of the dense env (seeds 2·10⁹ + i).
fn expert_states(kind: Locomotion, expert: &mut PolicyExpert) -> Res<Vec<Vec<f64>>> {
    let mut env = locomotion(kind)?;
    let bx = ActionBox::of(env.action_space())?;
    let mut states = Vec::new();
    for i in 0..5u64 {
        let mut obs = env.reset(Some(2_000_000_000 + i))?;
        for _ in 0..MAX_EPISODE_STEPS {
            states.push(obs.clone());
            let mut a = expert.act(&obs)?;
            bx.clip(&mut a);
            let s = env.step(&a)?;
            if s.done() {
                break;
            }
            obs = s.obs;
        }
    }
    Ok(states)
}

fn range(v: impl Iterator<Item = f64>) -> String {
    let (lo, hi) = v.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
        (lo.min(x), hi.max(x))
    });
    if lo == hi {
        format!("{lo:.2e}")
    } else {
        format!("{lo:.1e}–{hi:.1e}")
    }
}

/// The fits by name: (fitted amplitude, normalize_y).
fn fit_of(name: &str) -> Res<(bool, bool)> {
    Ok(match name {
        "paper" => (false, false),
        "normalize" => (false, true),
        "amplitude" => (true, false),
        "both" => (true, true),
        _ => return Err(format!("fit `{name}`: give paper, normalize, amplitude or both").into()),
    })
}

fn robot(kind: Locomotion, name: &str, ks: &[usize], fits: &[(bool, bool)]) -> Res<()> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let weights = expert_path(&root, kind);
    let mut expert = PolicyExpert::load(&weights)?;
    let on_expert = expert_states(kind, &mut expert)?;
    for &k in ks {
        let demos = record_demos(
            kind,
            &weights,
            1000,
            k,
            DEMO_SEED,
            "-",
            "mujoco_sigma2_screen",
        )?;
        if k == 1 {
            let committed = Demonstrations::load(&demos_path(&root, kind))?;
            if committed.states() != demos.states() || committed.actions() != demos.actions() {
                println!("  (K = 1 differs from the committed file by round-off on this CPU)");
            }
        }
        for &(amplitude, normalize_y) in fits {
            let t = Instant::now();
            let fitted = GpTeacher::fit(&demos, &config(amplitude, normalize_y))?;
            let fit_s = t.elapsed().as_secs_f64();
            let model = fitted.model();
            let noise = range(model.gps().iter().map(|g| g.noise()));
            let amp = if amplitude {
                range(model.gps().iter().map(|g| g.kernel().amplitude()))
            } else {
                "1".into()
            };
            for noise_in_sigma2 in [false, true] {
                let reading = Sigma2Reading {
                    normalize_y,
                    noise_in_sigma2,
                };
                let read = model
                    .clone()
                    .with_reading(reading, model.scale().to_vec())?;
                let (ratio, visited) = guided_run(kind, GpTeacher::from_model(read.clone()))?;
                let mut teacher = GpTeacher::from_model(read);
                let on_visited = confident_share(&mut teacher, &visited, T_GP)?;
                let on_exp = confident_share(&mut teacher, &on_expert, T_GP)?;
                println!(
                    "| {name} | {k} ({} ep.) | {} | {} | {} | {noise} | {amp} | {:.2} % | {:.2} % | {:.1} % | {fit_s:.0} s |",
                    demos.episodes.len(),
                    if amplitude { "fitted" } else { "1" },
                    if normalize_y { "yes" } else { "no" },
                    if noise_in_sigma2 { "in" } else { "out" },
                    100.0 * ratio,
                    100.0 * on_visited,
                    100.0 * on_exp,
                );
            }
        }
    }
    Ok(())
}

fn main() -> Res<()> {
    let mut args = std::env::args().skip(1);
    let which = args.next().unwrap_or_else(|| "all".into());
    let ks: Vec<usize> = match args.next() {
        Some(list) => list.split(',').map(str::parse).collect::<Result<_, _>>()?,
        None => vec![1, 5, 20],
    };
    let fits: Vec<(bool, bool)> = match args.next() {
        Some(list) => list.split(',').map(fit_of).collect::<Res<_>>()?,
        None => ["paper", "normalize", "amplitude", "both"]
            .into_iter()
            .map(fit_of)
            .collect::<Res<_>>()?,
    };
    let names: Vec<&str> = if which == "all" {
        vec!["hopper", "walker2d", "halfcheetah"]
    } else {
        vec![which.as_str()]
    };
    println!(
        "| robot | K | σ_f² | normalize_y | σ_n² in σ² | fitted σ_n² | fitted σ_f² | guided ratio, first {STEPS} steps | σ² < T_gp there | σ² < T_gp on the expert's states | fit |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for name in names {
        robot(parse_env(name)?, name, &ks, &fits)?;
    }
    Ok(())
}
