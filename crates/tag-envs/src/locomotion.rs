//! The facts of the three MuJoCo robots that need no MuJoCo: their names, dimensions, Gymnasium v5 parameters
//! and the paper's reward delays. The envs themselves are [`crate::mujoco`] (feature `mujoco`); this module is
//! always built, so that a program without MuJoCo can plan (and refuse) a MuJoCo run before any work.

/// Gymnasium's time limit for the v5 locomotion envs.
pub const MAX_EPISODE_STEPS: usize = 1000;

/// Which robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Locomotion {
    /// Hopper-v5: 11-D observation, 3-D action.
    Hopper,
    /// Walker2d-v5: 17-D observation, 6-D action.
    Walker2d,
    /// HalfCheetah-v5: 17-D observation, 6-D action; never terminates.
    HalfCheetah,
}

/// How the reset noise is drawn for qvel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum VelNoise {
    /// `U(-scale, scale)` (Hopper, Walker2d).
    Uniform,
    /// `scale · N(0, 1)` (HalfCheetah).
    Normal,
}

/// The v5 parameters of one robot (Gymnasium's constructor defaults).
#[derive(Debug, Clone, PartialEq)]
pub struct LocomotionSpec {
    /// Env id, e.g. `Hopper-v5`.
    pub id: &'static str,
    /// Observation dimension (qpos without the x coordinate, and qvel; a test checks it against the model).
    pub obs_dim: usize,
    /// Action dimension (the model's actuators).
    pub action_dim: usize,
    /// MJCF file name inside the Gymnasium assets directory.
    pub xml_file: &'static str,
    /// `mj_step` calls per env step.
    pub frame_skip: usize,
    /// Weight of the forward velocity reward.
    pub forward_reward_weight: f64,
    /// Weight of the control cost `Σ a²`.
    pub ctrl_cost_weight: f64,
    /// Reward per healthy step (`None`: no such term, HalfCheetah).
    pub healthy_reward: Option<f64>,
    /// Open interval for `qpos[1]` (torso height).
    pub healthy_z_range: Option<(f64, f64)>,
    /// Open interval for `qpos[2]` (torso angle).
    pub healthy_angle_range: Option<(f64, f64)>,
    /// Open interval for every entry of `concat(qpos, qvel)[2..]` (Hopper only).
    pub healthy_state_range: Option<(f64, f64)>,
    /// Reset noise scale.
    pub reset_noise_scale: f64,
    /// Observation clip of qvel (`None`: no clip, HalfCheetah).
    pub qvel_clip: Option<f64>,
    pub(crate) vel_noise: VelNoise,
    /// The paper's reward delay h (Fig. 8).
    pub paper_delay: usize,
}

impl Locomotion {
    /// The three robots, in the paper's order (Table IV).
    pub const ALL: [Locomotion; 3] = [
        Locomotion::Hopper,
        Locomotion::Walker2d,
        Locomotion::HalfCheetah,
    ];

    /// The lowercase name of file names and command lines: `hopper`, `walker2d`, `halfcheetah`.
    pub fn name(self) -> &'static str {
        match self {
            Locomotion::Hopper => "hopper",
            Locomotion::Walker2d => "walker2d",
            Locomotion::HalfCheetah => "halfcheetah",
        }
    }

    /// The robot of a lowercase name ([`Locomotion::name`]; `half-cheetah` is taken too).
    pub fn parse(name: &str) -> Option<Self> {
        match name {
            "hopper" => Some(Locomotion::Hopper),
            "walker2d" => Some(Locomotion::Walker2d),
            "halfcheetah" | "half-cheetah" => Some(Locomotion::HalfCheetah),
            _ => None,
        }
    }

    /// The id of the paper's delayed env of this robot: `delayed-hopper`, … (its Table IV rows).
    pub fn delayed_id(self) -> String {
        format!("delayed-{}", self.name())
    }

    /// The robot of a delayed env id ([`Locomotion::delayed_id`]).
    pub fn parse_delayed(id: &str) -> Option<Self> {
        id.strip_prefix("delayed-").and_then(Self::parse)
    }

    /// Gymnasium v5's defaults for this robot.
    pub fn spec(self) -> LocomotionSpec {
        match self {
            Locomotion::Hopper => LocomotionSpec {
                id: "Hopper-v5",
                obs_dim: 11,
                action_dim: 3,
                xml_file: "hopper.xml",
                frame_skip: 4,
                forward_reward_weight: 1.0,
                ctrl_cost_weight: 1e-3,
                healthy_reward: Some(1.0),
                healthy_z_range: Some((0.7, f64::INFINITY)),
                healthy_angle_range: Some((-0.2, 0.2)),
                healthy_state_range: Some((-100.0, 100.0)),
                reset_noise_scale: 5e-3,
                qvel_clip: Some(10.0),
                vel_noise: VelNoise::Uniform,
                paper_delay: 25,
            },
            Locomotion::Walker2d => LocomotionSpec {
                id: "Walker2d-v5",
                obs_dim: 17,
                action_dim: 6,
                xml_file: "walker2d_v5.xml",
                frame_skip: 4,
                forward_reward_weight: 1.0,
                ctrl_cost_weight: 1e-3,
                healthy_reward: Some(1.0),
                healthy_z_range: Some((0.8, 2.0)),
                healthy_angle_range: Some((-1.0, 1.0)),
                healthy_state_range: None,
                reset_noise_scale: 5e-3,
                qvel_clip: Some(10.0),
                vel_noise: VelNoise::Uniform,
                paper_delay: 20,
            },
            Locomotion::HalfCheetah => LocomotionSpec {
                id: "HalfCheetah-v5",
                obs_dim: 17,
                action_dim: 6,
                xml_file: "half_cheetah.xml",
                frame_skip: 5,
                forward_reward_weight: 1.0,
                ctrl_cost_weight: 0.1,
                healthy_reward: None,
                healthy_z_range: None,
                healthy_angle_range: None,
                healthy_state_range: None,
                reset_noise_scale: 0.1,
                qvel_clip: None,
                vel_noise: VelNoise::Normal,
                paper_delay: 10,
            },
        }
    }
}
