//! MuJoCo locomotion with Gymnasium v5 semantics: Hopper-v5, Walker2d-v5, HalfCheetah-v5 (feature `mujoco`).
//!
//! Each env mirrors Gymnasium 1.4's `*_v5.py` with default arguments: the same MJCF file (from the Gymnasium
//! wheel, unpacked by `cargo xtask setup`), frame skip, reward terms and weights, healthy checks and
//! termination, observation (qpos without the x coordinate, qvel clipped to ±10 for Hopper and Walker2d),
//! and `mj_rnePostConstraint` after the `frame_skip` calls of `mj_step`. Reset noise has Gymnasium's
//! distributions but is drawn from the env's own `ChaCha8Rng`, so the initial *states* for a seed differ from
//! Gymnasium's; [`LocomotionEnv::set_state`] starts an episode from a given state (the parity tests use it).
//! [`hopper`], [`walker2d`], [`half_cheetah`] add the time limit of 1000 steps; the `delayed_*` constructors
//! add the paper's `DelayedReward` intervals on top.

use std::path::{Path, PathBuf};

use mujoco_rs::prelude::{MjData, MjModel};
use mujoco_rs::wrappers::mj_data::MjtState;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::env::{Env, Info, Phase, StepResult};
use crate::error::{EnvError, Result, check_vector};
use crate::space::BoxSpace;
use crate::wrappers::{DelayedReward, TimeLimit};

use crate::locomotion::VelNoise;
pub use crate::locomotion::{Locomotion, LocomotionSpec, MAX_EPISODE_STEPS};

/// The directory holding Gymnasium's MJCF files: `$TAG_ENVS_MUJOCO_ASSETS` at run time, else the value
/// `.cargo/config.toml` gave it at build time (`target/gymnasium-1.4.0/assets` of the workspace).
pub fn default_assets_dir() -> Result<PathBuf> {
    if let Some(dir) = std::env::var_os("TAG_ENVS_MUJOCO_ASSETS") {
        return Ok(PathBuf::from(dir));
    }
    match option_env!("TAG_ENVS_MUJOCO_ASSETS") {
        Some(dir) => Ok(PathBuf::from(dir)),
        None => Err(EnvError::Mujoco(
            "no MJCF directory known: build from the tag-rs workspace (its .cargo/config.toml sets \
             TAG_ENVS_MUJOCO_ASSETS) after `cargo xtask setup`, or set TAG_ENVS_MUJOCO_ASSETS to a directory \
             holding hopper.xml, walker2d_v5.xml and half_cheetah.xml"
                .into(),
        )),
    }
}

/// Stops MuJoCo from appending its warnings to `MUJOCO_LOG.TXT` in the working directory (they still go to
/// the console). HalfCheetah's MJCF triggers a deprecation warning on every load.
fn quiet_log_file() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let config = mujoco_rs::wrappers::mj_logging::log_config().with_logto_file(false);
        // SAFETY: every MuJoCo object of this crate is created after this `Once` has completed (it runs
        // before the first model load, and other threads wait on it), so no thread uses MuJoCo meanwhile.
        unsafe { mujoco_rs::wrappers::mj_logging::set_log_config(config) };
    });
}

/// A v5 locomotion env (without its time limit).
pub struct LocomotionEnv {
    kind: Locomotion,
    spec: LocomotionSpec,
    data: MjData<Box<MjModel>>,
    init_qpos: Vec<f64>,
    init_qvel: Vec<f64>,
    start_qpos: Vec<f64>,
    start_qvel: Vec<f64>,
    dt: f64,
    rng: ChaCha8Rng,
    observation_space: BoxSpace,
    action_space: BoxSpace,
    phase: Phase,
}

impl std::fmt::Debug for LocomotionEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LocomotionEnv")
            .field("id", &self.spec.id)
            .field("qpos", &self.data.qpos())
            .field("qvel", &self.data.qvel())
            .finish()
    }
}

impl LocomotionEnv {
    /// Loads `kind`'s model from [`default_assets_dir`].
    pub fn new(kind: Locomotion) -> Result<Self> {
        Self::from_dir(kind, &default_assets_dir()?)
    }

    /// Loads `kind`'s model from `dir/<xml_file>`.
    pub fn from_dir(kind: Locomotion, dir: &Path) -> Result<Self> {
        let spec = kind.spec();
        let path = dir.join(spec.xml_file);
        if !path.is_file() {
            return Err(EnvError::Mujoco(format!(
                "{} not found; run `cargo xtask setup` (it unpacks Gymnasium's model files there) or point \
                 TAG_ENVS_MUJOCO_ASSETS at a directory holding {}",
                path.display(),
                spec.xml_file
            )));
        }
        quiet_log_file();
        let model = MjModel::from_xml(&path)
            .map_err(|e| EnvError::Mujoco(format!("loading {}: {e:?}", path.display())))?;
        let ranges: Vec<[f64; 2]> = model.actuator_ctrlrange().to_vec();
        let nq = model.ffi().nq as usize;
        let nv = model.ffi().nv as usize;
        let dt = model.ffi().opt.timestep * spec.frame_skip as f64;
        let data = MjData::new(Box::new(model));
        let init_qpos = data.qpos().to_vec();
        let init_qvel = data.qvel().to_vec();
        debug_assert_eq!((init_qpos.len(), init_qvel.len()), (nq, nv));
        let obs_dim = nq - 1 + nv;
        // The dims a run is planned with ([`LocomotionSpec`]) must be the model's.
        if (obs_dim, ranges.len()) != (spec.obs_dim, spec.action_dim) {
            return Err(EnvError::Mujoco(format!(
                "{} has a {obs_dim}-D observation and {} actuators, not the {} and {} of {}; use Gymnasium \
                 1.4's model files (`cargo xtask setup`)",
                path.display(),
                ranges.len(),
                spec.obs_dim,
                spec.action_dim,
                spec.id
            )));
        }
        Ok(Self {
            kind,
            observation_space: BoxSpace::uniform(obs_dim, f64::NEG_INFINITY, f64::INFINITY)?,
            action_space: BoxSpace::new(
                ranges.iter().map(|r| r[0]).collect(),
                ranges.iter().map(|r| r[1]).collect(),
            )?,
            spec,
            data,
            start_qpos: init_qpos.clone(),
            start_qvel: init_qvel.clone(),
            init_qpos,
            init_qvel,
            dt,
            rng: ChaCha8Rng::seed_from_u64(0),
            phase: Phase::NeverReset,
        })
    }

    /// Which robot.
    pub fn kind(&self) -> Locomotion {
        self.kind
    }

    /// The v5 parameters in use.
    pub fn spec(&self) -> &LocomotionSpec {
        &self.spec
    }

    /// Seconds per env step (`timestep × frame_skip`).
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Generalised positions.
    pub fn qpos(&self) -> &[f64] {
        self.data.qpos()
    }

    /// Generalised velocities.
    pub fn qvel(&self) -> &[f64] {
        self.data.qvel()
    }

    /// The model's initial `qpos` (its `qpos0`), around which resets draw noise.
    pub fn init_qpos(&self) -> &[f64] {
        &self.init_qpos
    }

    /// The state `(qpos, qvel)` the current episode started from (after the reset noise).
    pub fn episode_start(&self) -> (&[f64], &[f64]) {
        (&self.start_qpos, &self.start_qvel)
    }

    /// Starts an episode from the given state (Gymnasium's `mj_resetData` + `set_state`, which ends with
    /// `mj_forward`) and returns its observation.
    pub fn set_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<Vec<f64>> {
        check_vector(
            &|| format!("{} qpos", self.spec.id),
            qpos,
            self.init_qpos.len(),
        )?;
        check_vector(
            &|| format!("{} qvel", self.spec.id),
            qvel,
            self.init_qvel.len(),
        )?;
        self.data.reset();
        self.data.qpos_mut().copy_from_slice(qpos);
        self.data.qvel_mut().copy_from_slice(qvel);
        self.data.forward();
        self.start_qpos.copy_from_slice(qpos);
        self.start_qvel.copy_from_slice(qvel);
        self.phase = Phase::Running;
        Ok(self.obs())
    }

    /// `x` (dropped), then `qpos[1..]`, then qvel (clipped to ±10 for Hopper and Walker2d).
    fn obs(&self) -> Vec<f64> {
        let qpos = self.data.qpos();
        let qvel = self.data.qvel();
        let mut obs = Vec::with_capacity(qpos.len() - 1 + qvel.len());
        obs.extend_from_slice(&qpos[1..]);
        match self.spec.qvel_clip {
            Some(c) => obs.extend(qvel.iter().map(|v| v.clamp(-c, c))),
            None => obs.extend_from_slice(qvel),
        }
        obs
    }

    /// Gymnasium's `is_healthy` (always true for HalfCheetah).
    pub fn is_healthy(&self) -> bool {
        let qpos = self.data.qpos();
        let inside = |(lo, hi): (f64, f64), v: f64| lo < v && v < hi;
        if let Some(r) = self.spec.healthy_state_range {
            let qvel = self.data.qvel();
            if !qpos[2..].iter().chain(qvel).all(|&v| inside(r, v)) {
                return false;
            }
        }
        if let Some(r) = self.spec.healthy_z_range
            && !inside(r, qpos[1])
        {
            return false;
        }
        if let Some(r) = self.spec.healthy_angle_range
            && !inside(r, qpos[2])
        {
            return false;
        }
        true
    }
}

/// What [`LocomotionEnv`]'s snapshot holds: MuJoCo's integration state (`mj_getState` with
/// `mjSTATE_INTEGRATION`: time, qpos, qvel, act, the solver's warm start qacc_warmstart, ctrl, applied forces,
/// mocap, equality flags, user data, plugin state: everything the next `mj_step` reads) as the bits of its
/// `f64`s, so that a restore is exact, with the episode's start state, the reset RNG and the phase.
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct LocomotionSnapshot {
    id: String,
    mj_integration_state: Vec<u64>,
    start_qpos: Vec<u64>,
    start_qvel: Vec<u64>,
    rng: ChaCha8Rng,
    phase: Phase,
}

/// The `mjSTATE_INTEGRATION` bit mask.
const INTEGRATION: u32 = MjtState::mjSTATE_INTEGRATION as u32;

fn bits(xs: &[f64]) -> Vec<u64> {
    xs.iter().map(|x| x.to_bits()).collect()
}

fn from_bits(xs: &[u64]) -> Vec<f64> {
    xs.iter().map(|&b| f64::from_bits(b)).collect()
}

impl Env for LocomotionEnv {
    fn id(&self) -> &str {
        self.spec.id
    }

    fn snapshot(&self) -> Result<serde_json::Value> {
        crate::env::to_snapshot(
            self.spec.id,
            &LocomotionSnapshot {
                id: self.spec.id.to_string(),
                mj_integration_state: bits(&self.data.state(INTEGRATION)),
                start_qpos: bits(&self.start_qpos),
                start_qvel: bits(&self.start_qvel),
                rng: self.rng.clone(),
                phase: self.phase,
            },
        )
    }

    fn restore(&mut self, state: &serde_json::Value) -> Result<()> {
        let snap: LocomotionSnapshot = crate::env::from_snapshot(self.spec.id, state)?;
        let id = self.spec.id;
        let refuse = |message: String| EnvError::Snapshot {
            env: id.to_string(),
            message,
        };
        if snap.id != id {
            return Err(refuse(format!(
                "the snapshot is of {}, not {id}; restore it into an env of its own kind",
                snap.id
            )));
        }
        let want = self.data.state(INTEGRATION).len();
        if snap.mj_integration_state.len() != want
            || snap.start_qpos.len() != self.start_qpos.len()
            || snap.start_qvel.len() != self.start_qvel.len()
        {
            return Err(refuse(format!(
                "the snapshot's MuJoCo state has {} values where this model has {want}: it was taken from \
                 another model file; restore it into an env built from the same MJCF",
                snap.mj_integration_state.len()
            )));
        }
        self.data
            .set_state(&from_bits(&snap.mj_integration_state), INTEGRATION)
            .map_err(|e| refuse(format!("MuJoCo refused the state: {e:?}")))?;
        self.start_qpos = from_bits(&snap.start_qpos);
        self.start_qvel = from_bits(&snap.start_qvel);
        self.rng = snap.rng;
        self.phase = snap.phase;
        Ok(())
    }
    fn observation_space(&self) -> &BoxSpace {
        &self.observation_space
    }
    fn action_space(&self) -> &BoxSpace {
        &self.action_space
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>> {
        crate::env::reseed(&mut self.rng, seed);
        let s = self.spec.reset_noise_scale;
        let qpos: Vec<f64> = self
            .init_qpos
            .iter()
            .map(|q| q + self.rng.random_range(-s..s))
            .collect();
        let qvel: Vec<f64> = match self.spec.vel_noise {
            VelNoise::Uniform => self
                .init_qvel
                .iter()
                .map(|v| v + self.rng.random_range(-s..s))
                .collect(),
            VelNoise::Normal => self
                .init_qvel
                .iter()
                .map(|v| v + s * self.rng.sample::<f64, _>(StandardNormal))
                .collect(),
        };
        self.set_state(&qpos, &qvel)
    }

    fn step(&mut self, action: &[f64]) -> Result<StepResult> {
        self.phase.check(self.spec.id)?;
        self.action_space.check(self.spec.id, action)?;
        let x_before = self.data.qpos()[0];
        self.data.ctrl_mut().copy_from_slice(action);
        for _ in 0..self.spec.frame_skip {
            self.data.step();
        }
        self.data.rne_post_constraint();
        let x_after = self.data.qpos()[0];
        let x_velocity = (x_after - x_before) / self.dt;
        let obs = self.obs();

        let forward = self.spec.forward_reward_weight * x_velocity;
        let ctrl_cost = self.spec.ctrl_cost_weight * action.iter().map(|a| a * a).sum::<f64>();
        let healthy = self.is_healthy();
        let (reward, terminated, components) = match self.spec.healthy_reward {
            Some(h) => {
                let survive = if healthy { h } else { 0.0 };
                (
                    (forward + survive) - ctrl_cost,
                    !healthy,
                    vec![
                        ("reward_forward", forward),
                        ("reward_ctrl", -ctrl_cost),
                        ("reward_survive", survive),
                    ],
                )
            }
            None => (
                forward - ctrl_cost,
                false,
                vec![("reward_forward", forward), ("reward_ctrl", -ctrl_cost)],
            ),
        };
        let mut extras = vec![("x_position", x_after), ("x_velocity", x_velocity)];
        if self.spec.healthy_reward.is_some() {
            extras.push((
                "z_distance_from_origin",
                self.data.qpos()[1] - self.init_qpos[1],
            ));
        }
        if terminated {
            self.phase = Phase::Over;
        }
        Ok(StepResult {
            obs,
            reward,
            terminated,
            truncated: false,
            info: Info {
                reward_components: components,
                extras,
                ..Info::default()
            },
        })
    }
}

/// `kind` with Gymnasium's time limit of 1000 steps.
pub fn locomotion(kind: Locomotion) -> Result<TimeLimit<LocomotionEnv>> {
    TimeLimit::new(LocomotionEnv::new(kind)?, MAX_EPISODE_STEPS)
}

/// `kind` with its time limit and the paper's reward delay h (Hopper 25, Walker2d 20, HalfCheetah 10).
pub fn delayed(kind: Locomotion) -> Result<DelayedReward<TimeLimit<LocomotionEnv>>> {
    let h = kind.spec().paper_delay;
    DelayedReward::new(locomotion(kind)?, h)
}

/// Hopper-v5 with its 1000-step time limit.
pub fn hopper() -> Result<TimeLimit<LocomotionEnv>> {
    locomotion(Locomotion::Hopper)
}

/// Walker2d-v5 with its 1000-step time limit.
pub fn walker2d() -> Result<TimeLimit<LocomotionEnv>> {
    locomotion(Locomotion::Walker2d)
}

/// HalfCheetah-v5 with its 1000-step time limit.
pub fn half_cheetah() -> Result<TimeLimit<LocomotionEnv>> {
    locomotion(Locomotion::HalfCheetah)
}
