//! The env of a cell: built from its config (sparse-reach of either family at its size with a reading's options,
//! or a named delayed MuJoCo env), its episode length and dimensions, and whether this build can run it.

use tag_envs::locomotion::Locomotion;
use tag_envs::{Env, SparseReachOptions};

use crate::cell_config::{CellConfig, row_of};
use crate::error::{BenchError, Result};

/// The env of a cell: a sparse-reach family at size L (with its time limit of 2L steps), or a named env
/// (size 0): the paper's delayed MuJoCo robot, Gymnasium's v5 env with its 1000-step limit inside the paper's
/// `DelayedReward` h (Fig. 8), which needs the `mujoco` feature ([`BenchError::NotAvailable`] without it).
/// `options`: a reading's sparse-reach options (`None`: the tables' env); an error for a named env.
pub fn make_env(
    env: &str,
    size: u32,
    options: Option<&SparseReachOptions>,
) -> Result<Box<dyn Env>> {
    let env_err = |source| BenchError::Env {
        cell: row_of(env, size),
        source,
    };
    if let Some(robot) = Locomotion::parse_delayed(env) {
        if options.is_some() {
            return Err(BenchError::Invalid {
                file: row_of(env, size),
                message: "a reading's [env] options are sparse-reach's; a MuJoCo robot takes none"
                    .into(),
            });
        }
        return make_delayed(robot);
    }
    let family = tag_envs::SparseReachFamily::parse(env).map_err(env_err)?;
    let options = options.copied().unwrap_or_default();
    Ok(Box::new(family.make_with(size, &options).map_err(env_err)?))
}

#[cfg(feature = "mujoco")]
fn make_delayed(robot: Locomotion) -> Result<Box<dyn Env>> {
    let env = tag_envs::mujoco::delayed(robot).map_err(|source| BenchError::Env {
        cell: robot.delayed_id(),
        source,
    })?;
    Ok(Box::new(env))
}

#[cfg(not(feature = "mujoco"))]
fn make_delayed(robot: Locomotion) -> Result<Box<dyn Env>> {
    Err(BenchError::NotAvailable {
        what: robot.delayed_id(),
        reason: NO_MUJOCO.into(),
    })
}

/// Whether this build can run a cell's env: `Err(BenchError::NotAvailable)` for a MuJoCo cell in a build without
/// the `mujoco` feature. Cheap (builds no env): a cluster submission leaves such cells out.
pub fn runnable(cfg: &CellConfig) -> Result<()> {
    match Locomotion::parse_delayed(&cfg.env) {
        #[cfg(not(feature = "mujoco"))]
        Some(robot) => Err(BenchError::NotAvailable {
            what: robot.delayed_id(),
            reason: NO_MUJOCO.into(),
        }),
        _ => Ok(()),
    }
}

/// Why a build without the `mujoco` feature cannot run a MuJoCo cell, and what to do.
#[cfg(not(feature = "mujoco"))]
pub const NO_MUJOCO: &str = "this build has no MuJoCo; run `cargo xtask setup`, then the same command as \
                             `cargo xtask-mujoco reproduce-table ...`";

/// The max episode length of a cell's env: sparse-reach's `TimeLimit` of 2L steps (the same in both families),
/// Gymnasium's 1000 steps for a MuJoCo robot. Needs no MuJoCo.
pub fn max_episode_steps(
    env: &str,
    size: u32,
    options: Option<&SparseReachOptions>,
) -> Result<usize> {
    if Locomotion::parse_delayed(env).is_some() && options.is_none() {
        return Ok(tag_envs::locomotion::MAX_EPISODE_STEPS);
    }
    let e = make_env(env, size, options)?;
    e.max_episode_steps().ok_or_else(|| BenchError::Invalid {
        file: row_of(env, size),
        message: "the env has no time limit".into(),
    })
}

/// The observation and action dimensions of a cell's env. Needs no MuJoCo.
pub(crate) fn env_dims(env: &str, size: u32) -> Result<(usize, usize)> {
    if let Some(robot) = Locomotion::parse_delayed(env) {
        let spec = robot.spec();
        return Ok((spec.obs_dim, spec.action_dim));
    }
    let e = make_env(env, size, None)?;
    Ok((e.observation_space().dim(), e.action_space().dim()))
}
