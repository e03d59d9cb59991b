//! TAG-SAC on the paper's delayed Hopper (Table IV's setting): the GP teacher fitted on the committed 1000
//! demonstration pairs of our SAC expert, the guided policy of eq. 16 with the table's β = 0.5, T_gp = 0.0025 and
//! T_r = 0.8 × the demonstrations' best return, eq. 24's shaping, and SAC as Table IV runs it (256-256, batch 256,
//! 10 000 uniform warm-up steps), on Hopper-v5 whose reward is paid every 25 steps. Each epoch prints the
//! (undelayed) test return and the share of steps on which the teacher acted.
//!
//! ```sh
//! cargo xtask setup   # MuJoCo's library and the model files
//! LD_LIBRARY_PATH=target/mujoco-3.17.0/lib \
//!     cargo run --release -p tag-agents --features mujoco --example tag_sac_delayed_hopper -- 4
//! ```
//!
//! The argument is the number of epochs of 5000 env steps (default 2; Table IV runs 100 in its `paper` preset,
//! hours on one core).

use tag_agents::{Sac, SacConfig, TrainConfig, TrainOptions, train};
use tag_envs::locomotion::Locomotion;
use tag_envs::{Demonstrations, Env};
use tag_policy::{GpTeacher, GpTeacherConfig, GuidedParams, GuidedPolicy, RewardShaping};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let epochs = match std::env::args().nth(1) {
        None => 2,
        Some(a) => a
            .parse::<usize>()
            .map_err(|_| format!("epochs: `{a}` is not a count"))?,
    };
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../data/demos/delayed-hopper-v5.jsonl");
    let demos = Demonstrations::load(&path)?;
    // Table IV's teacher: Matérn ν = 3/2 with one length-scale per observation dimension (`[tag.gp]` of
    // data/experiments/table-4.toml), written as that table's keys.
    let config: GpTeacherConfig =
        serde_json::from_str(r#"{"kernel": {"family": "matern32", "ard": true}}"#)?;
    let teacher = GpTeacher::fit(&demos, &config)?;
    let r_max = demos
        .max_return()
        .ok_or("the demonstrations have no episode")?;

    let mut env = tag_envs::mujoco::delayed(Locomotion::Hopper)?;
    let mut test_env = tag_envs::mujoco::delayed(Locomotion::Hopper)?;
    let space = env.action_space().clone();
    let params = GuidedParams {
        beta: 0.5,
        t_gp: 0.0025,
        t_r: 0.8 * r_max,
        delta: vec![0.1],
    };
    let mut guided = GuidedPolicy::new(
        teacher,
        &params,
        space.low().to_vec(),
        space.high().to_vec(),
        0,
    )?;

    let sac_config = SacConfig {
        hidden: vec![256, 256],
        batch_size: 256,
        warmup_steps: 10_000,
        ..SacConfig::default()
    };
    let obs_dim = env.observation_space().dim();
    let mut sac = Sac::new(obs_dim, space.low(), space.high(), sac_config)?;
    let train_config = TrainConfig {
        epochs,
        steps_per_epoch: 5000,
        shaping: Some(RewardShaping { c: 1.0 }),
        ..TrainConfig::default()
    };
    let mut records = Vec::new();
    let options =
        TrainOptions::new(&mut test_env, &train_config, &mut records).guide(Some(&mut guided));
    train(&mut sac, &mut env, options)?;
    for r in &records {
        println!(
            "epoch {}: {} env steps, test return {:.1}, teacher acted on {:.2} % of steps",
            r.epoch,
            r.env_steps,
            r.eval_mean,
            100.0 * r.guided_ratio
        );
    }
    Ok(())
}
