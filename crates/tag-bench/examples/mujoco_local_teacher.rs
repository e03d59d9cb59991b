//! The local GP teacher (`GpTeacherConfig::local`, the paper's Section VI future work) against the exact one
//! in the regime it is meant for: Table IV's teacher (Matérn 3/2, ARD, fitted noise, one GP per action
//! component) on the committed 1000-pair MuJoCo demonstrations (`data/demos/delayed-<robot>-v5.jsonl`).
//!
//! Per robot it fits the exact teacher and local ones of several leaf sizes, then asks each for advice on two
//! sets of visited states, on the dense env (the states are the delayed env's):
//!
//! - **guided, nothing learnt**: 10 episodes (seeds 10⁹ + i) in which each step takes the exact teacher's
//!   action with probability β = 0.5 and a uniform action otherwise (eq. 16's ξ < β gate with an agent that
//!   has learnt nothing: the states of a TAG run's first epochs);
//! - **expert**: 5 episodes of the committed expert (`data/experts/<robot>-v5.safetensors`, deterministic;
//!   seeds 2·10⁹ + i): the states of an agent that has learnt the task.
//!
//! It prints how often eq. 16's gate σ²(s) < T_gp = 0.0025 decides differently (and in which direction), how
//! far the advised actions are apart where both advise, the fit times and the mean time of one advice.
//!
//! `cargo run --release -p tag-bench --features mujoco --example mujoco_local_teacher -- [ROBOT|all]`

use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tag_bench::expert::{PolicyExpert, parse_env};
use tag_envs::mujoco::{Locomotion, MAX_EPISODE_STEPS, locomotion};
use tag_envs::{ActionBox, Demonstrations, Env, Expert};
use tag_gp::{Family, LocalConfig};
use tag_policy::{GpTeacher, GpTeacherConfig, KernelConfig, Teacher};

type Res<T> = Result<T, Box<dyn std::error::Error>>;
/// f(s) and σ²(s).
type Advice = (Vec<f64>, f64);

/// The paper's T_gp on delayed MuJoCo (Section V-A-2).
const T_GP: f64 = 0.0025;
/// The paper's β (Section V-A-2).
const BETA: f64 = 0.5;

/// Table IV's teacher (`data/experiments/table-4.toml`, `[tag.gp]`), exact or local.
fn config(local: Option<LocalConfig>) -> GpTeacherConfig {
    GpTeacherConfig {
        kernel: KernelConfig {
            family: Family::Matern32,
            ard: true,
            ..KernelConfig::default()
        },
        local,
        ..GpTeacherConfig::default()
    }
}

/// The states of `episodes` episodes on `kind`'s dense env, each action from `act`.
fn visit(
    kind: Locomotion,
    episodes: u64,
    first_seed: u64,
    mut act: impl FnMut(&[f64]) -> Res<Vec<f64>>,
) -> Res<Vec<Vec<f64>>> {
    let mut env = locomotion(kind)?;
    let bx = ActionBox::of(env.action_space())?;
    let mut states = Vec::new();
    for i in 0..episodes {
        let mut obs = env.reset(Some(first_seed + i))?;
        for _ in 0..MAX_EPISODE_STEPS {
            states.push(obs.clone());
            let mut a = act(&obs)?;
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

/// `teacher`'s advice on `states`, and the mean seconds of one advice.
fn advise_all(teacher: &mut GpTeacher, states: &[Vec<f64>]) -> Res<(Vec<Advice>, f64)> {
    let t = Instant::now();
    let mut out = Vec::with_capacity(states.len());
    for s in states {
        out.push(teacher.advise(s)?.ok_or("a GP teacher always advises")?);
    }
    Ok((out, t.elapsed().as_secs_f64() / states.len().max(1) as f64))
}

fn robot(kind: Locomotion, name: &str) -> Res<()> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let demos = Demonstrations::load(&root.join(format!("data/demos/delayed-{name}-v5.jsonl")))?;
    let t = Instant::now();
    let mut exact = GpTeacher::fit(&demos, &config(None))?;
    println!(
        "{name}: {} pairs, {}-D states, {} actions; exact fit {:.1} s",
        demos.len(),
        demos.state_dim,
        demos.action_dim,
        t.elapsed().as_secs_f64()
    );

    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let dim = exact.action_dim();
    let guided = visit(kind, 10, 1_000_000_000, |s| {
        Ok(if rng.random::<f64>() < BETA {
            exact.advise(s)?.ok_or("no advice")?.0
        } else {
            (0..dim).map(|_| rng.random_range(-1.0..1.0)).collect()
        })
    })?;
    let mut expert = PolicyExpert::load(&root.join(format!("data/experts/{name}-v5.safetensors")))?;
    let on_expert = visit(kind, 5, 2_000_000_000, |s| Ok(expert.act(s)?))?;

    for (leaf_size, overlap) in [(128, 32), (64, 16)] {
        let cfg = config(Some(LocalConfig {
            leaf_size,
            overlap,
            ..LocalConfig::default()
        }));
        let t = Instant::now();
        let mut local = GpTeacher::fit(&demos, &cfg)?;
        let fit_s = t.elapsed().as_secs_f64();
        let leaves = local.local().map_or(1, |l| l.n_leaves());
        println!("  local leaf {leaf_size}, overlap {overlap}: {leaves} leaves, fit {fit_s:.1} s");
        for (what, states) in [("guided, nothing learnt", &guided), ("expert", &on_expert)] {
            let (ea, et) = advise_all(&mut exact, states)?;
            let (la, lt) = advise_all(&mut local, states)?;
            let (mut exact_only, mut local_only, mut both, mut below) = (0, 0, 0, 0);
            let (mut sum_da, mut max_da) = (0.0f64, 0.0f64);
            for ((fe, ve), (fl, vl)) in ea.iter().zip(&la) {
                below += usize::from(*vl < *ve - 1e-12);
                match (*ve < T_GP, *vl < T_GP) {
                    (true, false) => exact_only += 1,
                    (false, true) => local_only += 1,
                    (true, true) => {
                        both += 1;
                        let da = fe
                            .iter()
                            .zip(fl)
                            .map(|(a, b)| (a.clamp(-1.0, 1.0) - b.clamp(-1.0, 1.0)).abs())
                            .fold(0.0, f64::max);
                        sum_da += da;
                        max_da = max_da.max(da);
                    }
                    (false, false) => {}
                }
            }
            let n = states.len() as f64;
            println!(
                "    {what:22} {:5} states: exact advises {:5.2} %, gate differs {:5.2} % (exact only {exact_only}, \
                 local only {local_only}); both {both}: |Δf| mean {:.4} max {max_da:.4}; σ²_local < σ²_exact on \
                 {below}; one advice exact {:.1} µs, local {:.1} µs",
                states.len(),
                100.0 * (exact_only + both) as f64 / n,
                100.0 * (exact_only + local_only) as f64 / n,
                sum_da / both.max(1) as f64,
                1e6 * et,
                1e6 * lt,
            );
        }
    }
    Ok(())
}

fn main() -> Res<()> {
    let which = std::env::args().nth(1).unwrap_or_else(|| "all".into());
    let names: Vec<&str> = if which == "all" {
        vec!["hopper", "walker2d", "halfcheetah"]
    } else {
        vec![which.as_str()]
    };
    for name in names {
        robot(parse_env(name)?, name)?;
    }
    Ok(())
}
