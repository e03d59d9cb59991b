//! Pendulum with Gymnasium's `Pendulum-v1` dynamics and dense reward (used by the SAC tests).
//!
//! Differences from Gymnasium: observations are `f64` (Gymnasium returns `float32`), and a fresh env's RNG
//! is seeded with 0 rather than from the OS.

use std::f64::consts::PI;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::env::{Env, Info, Phase, StepResult};
use crate::error::Result;
use crate::space::BoxSpace;
use crate::wrappers::TimeLimit;

/// Largest angular speed (rad/s); faster speeds are clipped.
pub const MAX_SPEED: f64 = 8.0;
/// Largest torque; actions are clipped to `[-MAX_TORQUE, MAX_TORQUE]`.
pub const MAX_TORQUE: f64 = 2.0;
/// Integration step (s).
pub const DT: f64 = 0.05;
/// Gymnasium's time limit for Pendulum-v1.
pub const MAX_EPISODE_STEPS: usize = 200;

/// Pendulum-v1 (without its time limit; see [`pendulum`]).
#[derive(Debug, Clone)]
pub struct Pendulum {
    g: f64,
    theta: f64,
    theta_dot: f64,
    rng: ChaCha8Rng,
    observation_space: BoxSpace,
    action_space: BoxSpace,
    phase: Phase,
}

/// Pendulum-v1 with its time limit of 200 steps.
pub fn pendulum() -> Result<TimeLimit<Pendulum>> {
    TimeLimit::new(Pendulum::new()?, MAX_EPISODE_STEPS)
}

/// Wraps an angle into `[-π, π)` as Gymnasium's `angle_normalize` does (floored modulo).
pub fn angle_normalize(x: f64) -> f64 {
    (x + PI).rem_euclid(2.0 * PI) - PI
}

impl Pendulum {
    /// Pendulum-v1 with gravity 10.
    pub fn new() -> Result<Self> {
        Ok(Self {
            g: 10.0,
            theta: 0.0,
            theta_dot: 0.0,
            rng: ChaCha8Rng::seed_from_u64(0),
            observation_space: BoxSpace::new(
                vec![-1.0, -1.0, -MAX_SPEED],
                vec![1.0, 1.0, MAX_SPEED],
            )?,
            action_space: BoxSpace::uniform(1, -MAX_TORQUE, MAX_TORQUE)?,
            phase: Phase::NeverReset,
        })
    }

    /// The state `(θ, θ̇)`.
    pub fn state(&self) -> [f64; 2] {
        [self.theta, self.theta_dot]
    }

    /// Sets the state `(θ, θ̇)` and starts an episode from it (for tests against reference numbers).
    pub fn set_state(&mut self, theta: f64, theta_dot: f64) -> Result<()> {
        crate::error::check_vector(&|| "Pendulum state".to_string(), &[theta, theta_dot], 2)?;
        self.theta = theta;
        self.theta_dot = theta_dot;
        self.phase = Phase::Running;
        Ok(())
    }

    fn obs(&self) -> Vec<f64> {
        vec![self.theta.cos(), self.theta.sin(), self.theta_dot]
    }
}

impl Env for Pendulum {
    fn id(&self) -> &str {
        "Pendulum-v1"
    }
    fn observation_space(&self) -> &BoxSpace {
        &self.observation_space
    }
    fn action_space(&self) -> &BoxSpace {
        &self.action_space
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>> {
        crate::env::reseed(&mut self.rng, seed);
        self.theta = self.rng.random_range(-PI..PI);
        self.theta_dot = self.rng.random_range(-1.0..1.0);
        self.phase = Phase::Running;
        Ok(self.obs())
    }

    fn snapshot(&self) -> Result<serde_json::Value> {
        crate::env::to_snapshot(
            "Pendulum-v1",
            &(self.theta, self.theta_dot, &self.rng, self.phase),
        )
    }

    fn restore(&mut self, state: &serde_json::Value) -> Result<()> {
        let (theta, theta_dot, rng, phase): (f64, f64, ChaCha8Rng, Phase) =
            crate::env::from_snapshot("Pendulum-v1", state)?;
        (self.theta, self.theta_dot, self.rng, self.phase) = (theta, theta_dot, rng, phase);
        Ok(())
    }

    fn step(&mut self, action: &[f64]) -> Result<StepResult> {
        self.phase.check("Pendulum-v1")?;
        self.action_space.check("Pendulum-v1 action", action)?;
        let u = action[0].clamp(-MAX_TORQUE, MAX_TORQUE);
        let (th, thdot) = (self.theta, self.theta_dot);
        let (m, l) = (1.0_f64, 1.0_f64);
        let costs = angle_normalize(th).powi(2) + 0.1 * thdot.powi(2) + 0.001 * u.powi(2);
        let new_thdot = (thdot
            + (3.0 * self.g / (2.0 * l) * th.sin() + 3.0 / (m * l * l) * u) * DT)
            .clamp(-MAX_SPEED, MAX_SPEED);
        self.theta = th + new_thdot * DT;
        self.theta_dot = new_thdot;
        Ok(StepResult {
            obs: self.obs(),
            reward: -costs,
            terminated: false,
            truncated: false,
            info: Info {
                reward_components: vec![("cost", -costs)],
                ..Info::default()
            },
        })
    }
}
