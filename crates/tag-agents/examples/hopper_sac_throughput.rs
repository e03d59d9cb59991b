//! SAC training on dense Hopper-v5, end to end on one thread: env steps per second once learning runs (one
//! gradient step per env step), the figure set beside Stable-Baselines3's SAC in `docs/performance.md`.
//!
//! ```sh
//! cargo xtask setup   # MuJoCo's library and the model files
//! # tag-envs embeds libmujoco's rpath only in its own binaries, so an example of this crate is told where it is:
//! LD_LIBRARY_PATH=target/mujoco-3.17.0/lib RAYON_NUM_THREADS=1 \
//!     cargo run --release -p tag-agents --features mujoco --example hopper_sac_throughput -- 1000 4000
//! /tmp/torchvenv/bin/python crates/tag-agents/benches/sb3_sac_hopper.py 1000 4000
//! ```
//!
//! Arguments: warm-up steps (uniform actions, no learning, not timed) and total steps. Both sides use the
//! same learner settings: 256-256 networks, batch 256, Adam lr 1e-3 (SB3: 3e-4, which does not change the
//! time), γ = 0.99, τ = 0.005, learned α, one gradient step per env step.

use std::time::Instant;

use tag_agents::{Agent, Sac, SacConfig, Transition};
use tag_envs::Env;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| a.parse())
        .collect::<Result<_, _>>()?;
    let (warmup, total) = match args[..] {
        [] => (1000, 4000),
        [w, t] if w < t => (w, t),
        _ => return Err("usage: hopper_sac_throughput [WARMUP TOTAL] with WARMUP < TOTAL".into()),
    };
    let mut env = tag_envs::mujoco::hopper()?;
    let (low, high) = (
        env.action_space().low().to_vec(),
        env.action_space().high().to_vec(),
    );
    let obs_dim = env.observation_space().low().len();
    let cfg = SacConfig {
        warmup_steps: warmup,
        ..SacConfig::default()
    };
    let mut agent = Sac::new(obs_dim, &low, &high, cfg)?;
    let mut obs = env.reset(Some(0))?;
    let mut started = None;
    let mut episodes = 0;
    for t in 0..total {
        if t == warmup {
            started = Some(Instant::now());
        }
        let action = agent.select_action(&obs)?;
        let step = env.step(&action)?;
        agent.observe(&Transition {
            obs: std::mem::take(&mut obs),
            action,
            reward: step.reward,
            next_obs: step.obs.clone(),
            terminated: step.terminated,
            truncated: step.truncated,
            guided: false,
        })?;
        agent.update()?;
        obs = if step.terminated || step.truncated {
            episodes += 1;
            env.reset(None)?
        } else {
            step.obs
        };
    }
    let secs = started.map_or(0.0, |s| s.elapsed().as_secs_f64());
    let timed = total - warmup;
    println!(
        "tag-rs SAC on Hopper-v5: {timed} learning steps in {secs:.2} s = {:.1} env steps/s ({episodes} episodes)",
        timed as f64 / secs
    );
    Ok(())
}
