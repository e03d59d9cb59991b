//! Sparse-reach (Section V-A of the paper; our specification is in `docs/environments.md`).
//!
//! An agent in the square arena `[0, L]²` must reach a target. Each step moves it by the action (scaled
//! down to length 1 when longer) and costs `0.5 × step length`; coming within [`REACH_RADIUS`] of the target
//! pays [`GOAL_REWARD`] and terminates. [`sparse_reach`] adds the time limit of `2L` steps.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::demos::Expert;
use crate::env::{Env, Info, Phase, StepResult};
use crate::error::{EnvError, Result};
use crate::space::BoxSpace;
use crate::wrappers::TimeLimit;

/// The arena sizes L the paper evaluates (SR-S10 … SR-S50).
pub const PAPER_SIZES: [u32; 5] = [10, 20, 30, 40, 50];
/// The target counts as reached when the agent is within this distance after a step.
pub const REACH_RADIUS: f64 = 1.0;
/// Reward for reaching the target.
pub const GOAL_REWARD: f64 = 100.0;
/// Cost per unit of step length (the paper's `−0.5 × step length`).
pub const STEP_COST: f64 = 0.5;
/// The longest step.
pub const MAX_STEP_LENGTH: f64 = 1.0;

/// What the agent observes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Observation {
    /// (target, agent) / L, in [0, 1]⁴ (ours).
    #[default]
    Unit,
    /// (target, agent) in arena units, in [0, L]⁴: the paper's "location" taken literally.
    Arena,
}

/// Where the paper's description of sparse-reach is silent, as options: what is observed, the time limit, the
/// reach radius. The defaults are the tables' env (`docs/environments.md`); a reading may change them
/// (`docs/reproduction.md`, "Readings").
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SparseReachOptions {
    /// What the agent observes (default: [`Observation::Unit`]).
    pub observation: Observation,
    /// The time limit, in multiples of L (default 2: 2L steps).
    pub time_limit_factor: u32,
    /// The target counts as reached within this distance (default [`REACH_RADIUS`] = 1).
    pub reach_radius: f64,
}

impl Default for SparseReachOptions {
    fn default() -> Self {
        Self {
            observation: Observation::Unit,
            time_limit_factor: 2,
            reach_radius: REACH_RADIUS,
        }
    }
}

impl SparseReachOptions {
    /// Checks the options for an arena of size `size`.
    pub fn check(&self, size: u32) -> Result<()> {
        if self.time_limit_factor == 0 || self.time_limit_factor > 1000 {
            return Err(EnvError::Config(format!(
                "sparse-reach time_limit_factor = {}; give 1 <= factor <= 1000 (the limit is factor × L steps)",
                self.time_limit_factor
            )));
        }
        let l = f64::from(size);
        if !(self.reach_radius.is_finite()
            && self.reach_radius > 0.0
            && self.reach_radius <= l / 2.0)
        {
            return Err(EnvError::Config(format!(
                "sparse-reach reach_radius = {} at L = {size}; give 0 < radius <= L/2",
                self.reach_radius
            )));
        }
        Ok(())
    }

    /// The scale from a unit observation (the demonstrations') to this env's: 1, or L in arena units.
    pub fn observation_scale(&self, size: u32) -> f64 {
        match self.observation {
            Observation::Unit => 1.0,
            Observation::Arena => f64::from(size),
        }
    }
}

/// The sparse-reach environment of size L, without its time limit (see [`sparse_reach`]).
#[derive(Debug, Clone)]
pub struct SparseReach {
    size: u32,
    id: String,
    agent: [f64; 2],
    target: [f64; 2],
    fixed_target: Option<[f64; 2]>,
    options: SparseReachOptions,
    rng: ChaCha8Rng,
    observation_space: BoxSpace,
    action_space: BoxSpace,
    phase: Phase,
}

/// Sparse-reach of size `size` with its time limit of `2 × size` steps: what the paper's SR-S`size` is.
pub fn sparse_reach(size: u32) -> Result<TimeLimit<SparseReach>> {
    let env = SparseReach::new(size)?;
    TimeLimit::new(env, 2 * size as usize)
}

/// The two readings of the paper's sparse-reach (Section V-A-1 gives the state as "the location of the target
/// point and the location of the agent" and does not say whether the target moves between episodes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SparseReachFamily {
    /// `sparse-reach`: agent and target both drawn at every reset (ours; the tables' default).
    RandomTarget,
    /// `sparse-reach-fixed`: the target is the arena's centre `(L/2, L/2)` in every episode; only the start is
    /// drawn. Under this reading the GP teacher alone matches the paper's Table III column (`docs/reproduction.md`).
    FixedCentre,
}

impl SparseReachFamily {
    /// Both families.
    pub const ALL: [Self; 2] = [Self::RandomTarget, Self::FixedCentre];

    /// The family's name in experiment specs and demonstration file names.
    pub fn name(self) -> &'static str {
        match self {
            Self::RandomTarget => "sparse-reach",
            Self::FixedCentre => "sparse-reach-fixed",
        }
    }

    /// Parses [`SparseReachFamily::name`].
    pub fn parse(name: &str) -> Result<Self> {
        Self::ALL.into_iter().find(|f| f.name() == name).ok_or_else(|| {
            EnvError::Config(format!(
                "sparse-reach family `{name}`; give `sparse-reach` (random target) or `sparse-reach-fixed` (target at the centre)"
            ))
        })
    }

    /// The family's env of size L with its time limit of 2L steps (see [`sparse_reach`]).
    pub fn make(self, size: u32) -> Result<TimeLimit<SparseReach>> {
        self.make_with(size, &SparseReachOptions::default())
    }

    /// The family's env of size L with `options` (its time limit `options.time_limit_factor × L` steps).
    pub fn make_with(
        self,
        size: u32,
        options: &SparseReachOptions,
    ) -> Result<TimeLimit<SparseReach>> {
        let mut env = SparseReach::new(size)?.with_options(*options)?;
        if self == Self::FixedCentre {
            let c = f64::from(size) / 2.0;
            env = env.with_fixed_target([c, c])?;
        }
        TimeLimit::new(env, options.time_limit_factor as usize * size as usize)
    }
}

impl SparseReach {
    /// A sparse-reach arena `[0, size]²`; `size` must be at least 2 (the reach radius is 1) and at most 10⁶.
    pub fn new(size: u32) -> Result<Self> {
        if !(2..=1_000_000).contains(&size) {
            return Err(EnvError::Config(format!(
                "sparse-reach size L = {size}; give 2 <= L <= 1000000 (the paper uses 10, 20, 30, 40, 50)"
            )));
        }
        Ok(Self {
            size,
            id: format!("SparseReach-L{size}"),
            agent: [0.0; 2],
            target: [0.0; 2],
            fixed_target: None,
            options: SparseReachOptions::default(),
            rng: ChaCha8Rng::seed_from_u64(0),
            observation_space: BoxSpace::uniform(4, 0.0, 1.0)?,
            action_space: BoxSpace::uniform(2, -1.0, 1.0)?,
            phase: Phase::NeverReset,
        })
    }

    /// A variant whose target is the same point, `target` (arena units), in every episode; only the agent's
    /// start is drawn (and redrawn while within the reach radius of the target). Not the variant the tables use
    /// (theirs draws the target too, `docs/environments.md`): the paper's text leaves open whether its target
    /// moves, and this variant tests that reading (`docs/reproduction.md`, "The target: fixed or random?").
    pub fn with_fixed_target(mut self, target: [f64; 2]) -> Result<Self> {
        let l = f64::from(self.size);
        if !target
            .iter()
            .all(|c| c.is_finite() && (0.0..=l).contains(c))
        {
            return Err(EnvError::Config(format!(
                "fixed target {target:?} outside the arena [0, {l}]²; give both coordinates in [0, L]"
            )));
        }
        self.fixed_target = Some(target);
        self.id
            .push_str(&format!("-target({},{})", target[0], target[1]));
        Ok(self)
    }

    /// A variant with other [`SparseReachOptions`] (observation, reach radius; the time limit is the
    /// wrapper's, [`SparseReachFamily::make_with`]). Its id names every option that is not the default.
    pub fn with_options(mut self, options: SparseReachOptions) -> Result<Self> {
        options.check(self.size)?;
        let l = f64::from(self.size);
        if options.observation == Observation::Arena {
            self.observation_space = BoxSpace::uniform(4, 0.0, l)?;
            self.id.push_str("-obs(arena)");
        }
        if options.reach_radius != REACH_RADIUS {
            self.id
                .push_str(&format!("-radius({})", options.reach_radius));
        }
        self.options = options;
        Ok(self)
    }

    /// The options.
    pub fn options(&self) -> &SparseReachOptions {
        &self.options
    }

    /// The fixed target, when [`SparseReach::with_fixed_target`] set one.
    pub fn fixed_target(&self) -> Option<[f64; 2]> {
        self.fixed_target
    }

    /// The arena size L.
    pub fn size(&self) -> u32 {
        self.size
    }

    /// The agent's position in arena units.
    pub fn agent(&self) -> [f64; 2] {
        self.agent
    }

    /// The target's position in arena units.
    pub fn target(&self) -> [f64; 2] {
        self.target
    }

    /// Distance from the agent to the target, in arena units.
    pub fn distance(&self) -> f64 {
        (self.target[0] - self.agent[0]).hypot(self.target[1] - self.agent[1])
    }

    fn obs(&self) -> Vec<f64> {
        let l = match self.options.observation {
            Observation::Unit => f64::from(self.size),
            Observation::Arena => 1.0,
        };
        vec![
            self.target[0] / l,
            self.target[1] / l,
            self.agent[0] / l,
            self.agent[1] / l,
        ]
    }

    fn draw_point(&mut self) -> [f64; 2] {
        let l = f64::from(self.size);
        [self.rng.random::<f64>() * l, self.rng.random::<f64>() * l]
    }

    /// The step an action produces: clipped into `[-1, 1]²`, then scaled down to length 1 when longer.
    pub fn step_vector(action: [f64; 2]) -> [f64; 2] {
        let a = [action[0].clamp(-1.0, 1.0), action[1].clamp(-1.0, 1.0)];
        let len = a[0].hypot(a[1]);
        if len > MAX_STEP_LENGTH {
            [a[0] / len * MAX_STEP_LENGTH, a[1] / len * MAX_STEP_LENGTH]
        } else {
            a
        }
    }
}

impl Env for SparseReach {
    fn id(&self) -> &str {
        &self.id
    }
    fn observation_space(&self) -> &BoxSpace {
        &self.observation_space
    }
    fn action_space(&self) -> &BoxSpace {
        &self.action_space
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>> {
        crate::env::reseed(&mut self.rng, seed);
        self.agent = self.draw_point();
        if let Some(target) = self.fixed_target {
            self.target = target;
            while self.distance() <= self.options.reach_radius {
                self.agent = self.draw_point();
            }
        } else {
            self.target = self.draw_point();
            while self.distance() <= self.options.reach_radius {
                self.target = self.draw_point();
            }
        }
        self.phase = Phase::Running;
        Ok(self.obs())
    }

    fn snapshot(&self) -> Result<serde_json::Value> {
        crate::env::to_snapshot(&self.id, &(self.agent, self.target, &self.rng, self.phase))
    }

    fn restore(&mut self, state: &serde_json::Value) -> Result<()> {
        let (agent, target, rng, phase): ([f64; 2], [f64; 2], ChaCha8Rng, Phase) =
            crate::env::from_snapshot(&self.id, state)?;
        (self.agent, self.target, self.rng, self.phase) = (agent, target, rng, phase);
        Ok(())
    }

    fn step(&mut self, action: &[f64]) -> Result<StepResult> {
        self.phase.check(&self.id)?;
        self.action_space.check(&self.id, action)?;
        let step = Self::step_vector([action[0], action[1]]);
        let length = step[0].hypot(step[1]);
        let l = f64::from(self.size);
        self.agent = [
            (self.agent[0] + step[0]).clamp(0.0, l),
            (self.agent[1] + step[1]).clamp(0.0, l),
        ];
        let distance = self.distance();
        let reached = distance <= self.options.reach_radius;
        let step_cost = -STEP_COST * length;
        let goal = if reached { GOAL_REWARD } else { 0.0 };
        if reached {
            self.phase = Phase::Over;
        }
        Ok(StepResult {
            obs: self.obs(),
            reward: step_cost + goal,
            terminated: reached,
            truncated: false,
            info: Info {
                reward_components: vec![("step_cost", step_cost), ("goal", goal)],
                extras: vec![("distance", distance), ("step_length", length)],
                success: reached,
                ..Info::default()
            },
        })
    }
}

/// The scripted sparse-reach expert: a straight line toward the target at full step length (1).
///
/// Works on the normalised observation `(target, agent) / L`; the direction does not depend on L.
#[derive(Debug, Clone, Copy, Default)]
pub struct SparseReachExpert;

impl Expert for SparseReachExpert {
    fn name(&self) -> &str {
        "sparse-reach scripted expert (straight line at full step length toward the target)"
    }

    fn act(&mut self, obs: &[f64]) -> Result<Vec<f64>> {
        crate::error::check_vector(&|| "sparse-reach observation".to_string(), obs, 4)?;
        let dx = obs[0] - obs[2];
        let dy = obs[1] - obs[3];
        let norm = dx.hypot(dy);
        if norm == 0.0 {
            return Ok(vec![0.0, 0.0]);
        }
        Ok(vec![dx / norm, dy / norm])
    }
}

/// The approximate optimal mean return by the formula `100 − 0.5 (0.52 L − 1)`
/// (0.52 L ≈ the mean distance between two uniform points in `[0, L]²`).
pub fn approx_optimal_return(size: u32) -> f64 {
    GOAL_REWARD - STEP_COST * (0.52 * f64::from(size) - REACH_RADIUS)
}
