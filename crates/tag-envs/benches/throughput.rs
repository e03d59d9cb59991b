//! Env steps per second of the MuJoCo envs against the bare `mj_step × frame_skip` rate.
//!
//! `cargo bench -p tag-envs --features mujoco --bench throughput` (optional argument: seconds per robot,
//! default 6). For each robot, rounds alternate between:
//! - `env`: `Env::step` of the env with its time limit (ctrl, `frame_skip` × `mj_step`,
//!   `mj_rnePostConstraint`, observation, reward, health check) from `reset(Some(seed))` until the episode
//!   ends or 1000 steps;
//! - `bare`: the same start state (`mj_resetData`, qpos/qvel, `mj_forward`) and the same actions for the same
//!   number of steps, each step only `ctrl` + `frame_skip` × `mj_step`.
//!
//! Both visit the same states, so the ratio is the env's overhead. Actions: a fixed sine pattern in [-1, 1].

use std::time::{Duration, Instant};

use mujoco_rs::prelude::{MjData, MjModel};
use tag_envs::Env;
use tag_envs::mujoco::{Locomotion, default_assets_dir, locomotion};

type Locomotion1000 = tag_envs::TimeLimit<tag_envs::mujoco::LocomotionEnv>;

/// Resets `env` with `seed` and steps until the episode ends or the actions run out; times reset + steps.
fn run_env(env: &mut Locomotion1000, seed: u64, actions: &[Vec<f64>]) -> (usize, Duration) {
    let start = Instant::now();
    env.reset(Some(seed)).unwrap();
    let mut n = 0;
    for a in actions {
        let r = env.step(a).unwrap();
        n += 1;
        if r.done() {
            break;
        }
    }
    (n, start.elapsed())
}

/// Sets the start state as a reset does, then `ctrl` + `frame_skip` × `mj_step` per action.
fn run_bare(
    data: &mut MjData<Box<MjModel>>,
    qpos: &[f64],
    qvel: &[f64],
    actions: &[Vec<f64>],
    frame_skip: usize,
) -> Duration {
    let start = Instant::now();
    data.reset();
    data.qpos_mut().copy_from_slice(qpos);
    data.qvel_mut().copy_from_slice(qvel);
    data.forward();
    for a in actions {
        data.ctrl_mut().copy_from_slice(a);
        for _ in 0..frame_skip {
            data.step();
        }
    }
    start.elapsed()
}

fn main() {
    let secs: f64 = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(6.0);
    println!("robot            env steps/s   bare steps/s   env/bare");
    for kind in [
        Locomotion::Hopper,
        Locomotion::Walker2d,
        Locomotion::HalfCheetah,
    ] {
        let spec = kind.spec();
        let model = MjModel::from_xml(default_assets_dir().unwrap().join(spec.xml_file)).unwrap();
        let nu = model.ffi().nu as usize;
        let actions: Vec<Vec<f64>> = (0..1000)
            .map(|t| {
                (0..nu)
                    .map(|i| (t as f64 * 0.05 + i as f64).sin())
                    .collect()
            })
            .collect();
        let mut data = MjData::new(Box::new(model));
        let mut env = locomotion(kind).unwrap();
        // Warm-up.
        run_env(&mut env, u64::MAX, &actions);
        let (mut t_env, mut t_bare, mut steps) = (Duration::ZERO, Duration::ZERO, 0u64);
        let mut seed = 0;
        while (t_env + t_bare).as_secs_f64() < secs {
            // env, bare, bare, env on the same episode: both orders, so cache effects cancel.
            let (n, te) = run_env(&mut env, seed, &actions);
            let (qpos, qvel) = env.inner().episode_start();
            let (qpos, qvel) = (qpos.to_vec(), qvel.to_vec());
            t_env += te;
            for _ in 0..2 {
                t_bare += run_bare(&mut data, &qpos, &qvel, &actions[..n], spec.frame_skip);
            }
            let (n2, te) = run_env(&mut env, seed, &actions);
            assert_eq!(n, n2, "the same seed must replay the same episode");
            t_env += te;
            steps += 2 * n as u64;
            seed += 1;
        }
        let env_rate = steps as f64 / t_env.as_secs_f64();
        let bare_rate = steps as f64 / t_bare.as_secs_f64();
        println!(
            "{:<16} {:>11.0} {:>14.0} {:>9.1}%   ({steps} steps, {seed} episodes)",
            spec.id,
            env_rate,
            bare_rate,
            100.0 * env_rate / bare_rate
        );
    }
}
