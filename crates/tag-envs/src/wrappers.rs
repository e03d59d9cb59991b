//! Wrappers: [`TimeLimit`], [`DelayedReward`] and [`EpisodeStatistics`], each a type of its own.
//!
//! Stack them as `EpisodeStatistics<DelayedReward<TimeLimit<E>>>`: the delay must sit outside the time limit
//! so that it sees truncation and pays out what it holds at the end of the episode.

use crate::env::{Env, EpisodeStats, Phase, StepResult};
use crate::error::{EnvError, Result};
use crate::space::BoxSpace;

/// A wrapper's accessors of its wrapped environment `inner`, the same for every wrapper.
macro_rules! accessors {
    () => {
        /// The wrapped environment.
        pub fn inner(&self) -> &E {
            &self.inner
        }

        /// The wrapped environment, mutably.
        pub fn inner_mut(&mut self) -> &mut E {
            &mut self.inner
        }

        /// Unwraps.
        pub fn into_inner(self) -> E {
            self.inner
        }
    };
}

/// The parts of [`Env`] a wrapper passes through unchanged: the id and the spaces of `inner`.
macro_rules! passed_through {
    () => {
        fn id(&self) -> &str {
            self.inner.id()
        }
        fn observation_space(&self) -> &BoxSpace {
            self.inner.observation_space()
        }
        fn action_space(&self) -> &BoxSpace {
            self.inner.action_space()
        }
    };
}

/// Truncates an episode after `max_steps` steps (Gymnasium's `TimeLimit`): the step that reaches the limit
/// has `truncated = true`, whether or not it also terminated.
#[derive(Debug, Clone)]
pub struct TimeLimit<E> {
    inner: E,
    max_steps: usize,
    elapsed: usize,
    phase: Phase,
}

impl<E: Env> TimeLimit<E> {
    /// Wraps `inner` with a limit of `max_steps` (at least 1) steps per episode.
    pub fn new(inner: E, max_steps: usize) -> Result<Self> {
        if max_steps == 0 {
            return Err(EnvError::Config(
                "TimeLimit max_steps is 0; give at least 1 step per episode".into(),
            ));
        }
        Ok(Self {
            inner,
            max_steps,
            elapsed: 0,
            phase: Phase::NeverReset,
        })
    }

    /// Steps taken in the current episode.
    pub fn elapsed_steps(&self) -> usize {
        self.elapsed
    }

    accessors!();
}

impl<E: Env> Env for TimeLimit<E> {
    passed_through!();
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>> {
        let obs = self.inner.reset(seed)?;
        self.elapsed = 0;
        self.phase = Phase::Running;
        Ok(obs)
    }
    fn step(&mut self, action: &[f64]) -> Result<StepResult> {
        self.phase.check(self.inner.id())?;
        let mut r = self.inner.step(action)?;
        self.elapsed += 1;
        if self.elapsed >= self.max_steps {
            r.truncated = true;
        }
        if r.done() {
            self.phase = Phase::Over;
        }
        Ok(r)
    }
    fn max_episode_steps(&self) -> Option<usize> {
        Some(self.max_steps)
    }
    fn snapshot(&self) -> Result<serde_json::Value> {
        let inner = self.inner.snapshot()?;
        crate::env::to_snapshot(self.inner.id(), &(self.elapsed, self.phase, inner))
    }
    fn restore(&mut self, state: &serde_json::Value) -> Result<()> {
        let (elapsed, phase, inner): (usize, Phase, serde_json::Value) =
            crate::env::from_snapshot(self.inner.id(), state)?;
        self.inner.restore(&inner)?;
        (self.elapsed, self.phase) = (elapsed, phase);
        Ok(())
    }
}

/// Delays the reward (the delayed-MuJoCo rule of Zheng et al., LIRPG): the reward of every step is
/// accumulated and paid out on every `h`-th step of the episode and on its last step (terminated or
/// truncated); every other step pays 0. The undelayed reward stays in `info.dense_reward`.
#[derive(Debug, Clone)]
pub struct DelayedReward<E> {
    inner: E,
    interval: usize,
    steps: usize,
    held: f64,
}

impl<E: Env> DelayedReward<E> {
    /// Wraps `inner`, paying every `interval` (h ≥ 1) steps. The paper: Hopper 25, Walker2d 20, HalfCheetah 10.
    pub fn new(inner: E, interval: usize) -> Result<Self> {
        if interval == 0 {
            return Err(EnvError::Config(
                "DelayedReward interval h is 0; give h >= 1 (h = 1 pays every step)".into(),
            ));
        }
        Ok(Self {
            inner,
            interval,
            steps: 0,
            held: 0.0,
        })
    }

    /// The payout interval h.
    pub fn interval(&self) -> usize {
        self.interval
    }

    /// The reward accumulated since the last payout.
    pub fn held(&self) -> f64 {
        self.held
    }

    accessors!();
}

impl<E: Env> Env for DelayedReward<E> {
    passed_through!();
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>> {
        let obs = self.inner.reset(seed)?;
        self.steps = 0;
        self.held = 0.0;
        Ok(obs)
    }
    fn step(&mut self, action: &[f64]) -> Result<StepResult> {
        let mut r = self.inner.step(action)?;
        let dense = r.dense_reward();
        self.steps += 1;
        self.held += dense;
        if self.steps.is_multiple_of(self.interval) || r.done() {
            r.reward = self.held;
            self.held = 0.0;
        } else {
            r.reward = 0.0;
        }
        r.info.dense_reward = Some(dense);
        Ok(r)
    }
    fn max_episode_steps(&self) -> Option<usize> {
        self.inner.max_episode_steps()
    }
    fn snapshot(&self) -> Result<serde_json::Value> {
        let inner = self.inner.snapshot()?;
        crate::env::to_snapshot(self.inner.id(), &(self.steps, self.held, inner))
    }
    fn restore(&mut self, state: &serde_json::Value) -> Result<()> {
        let (steps, held, inner): (usize, f64, serde_json::Value) =
            crate::env::from_snapshot(self.inner.id(), state)?;
        self.inner.restore(&inner)?;
        (self.steps, self.held) = (steps, held);
        Ok(())
    }
}

/// Records episode returns and lengths (Gymnasium's `RecordEpisodeStatistics`): on the last step of an
/// episode it sets `info.episode` and appends the record to [`EpisodeStatistics::episodes`].
#[derive(Debug, Clone)]
pub struct EpisodeStatistics<E> {
    inner: E,
    ret: f64,
    dense_return: f64,
    length: usize,
    success: bool,
    episodes: Vec<EpisodeStats>,
}

impl<E: Env> EpisodeStatistics<E> {
    /// Wraps `inner`.
    pub fn new(inner: E) -> Self {
        Self {
            inner,
            ret: 0.0,
            dense_return: 0.0,
            length: 0,
            success: false,
            episodes: Vec::new(),
        }
    }

    /// Every finished episode so far, oldest first.
    pub fn episodes(&self) -> &[EpisodeStats] {
        &self.episodes
    }

    /// Removes and returns the finished episodes recorded so far.
    pub fn take_episodes(&mut self) -> Vec<EpisodeStats> {
        std::mem::take(&mut self.episodes)
    }

    accessors!();
}

impl<E: Env> Env for EpisodeStatistics<E> {
    passed_through!();
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>> {
        let obs = self.inner.reset(seed)?;
        self.ret = 0.0;
        self.dense_return = 0.0;
        self.length = 0;
        self.success = false;
        Ok(obs)
    }
    fn step(&mut self, action: &[f64]) -> Result<StepResult> {
        let mut r = self.inner.step(action)?;
        self.ret += r.reward;
        self.dense_return += r.dense_reward();
        self.length += 1;
        self.success |= r.info.success;
        if r.done() {
            let stats = EpisodeStats {
                ret: self.ret,
                dense_return: self.dense_return,
                length: self.length,
                terminated: r.terminated,
                truncated: r.truncated,
                success: self.success,
            };
            self.episodes.push(stats.clone());
            r.info.episode = Some(stats);
        }
        Ok(r)
    }
    fn max_episode_steps(&self) -> Option<usize> {
        self.inner.max_episode_steps()
    }
    /// The running episode's counters and the inner env; the history of finished episodes is not part of
    /// the snapshot (a restored wrapper starts with an empty history).
    fn snapshot(&self) -> Result<serde_json::Value> {
        let inner = self.inner.snapshot()?;
        crate::env::to_snapshot(
            self.inner.id(),
            &(
                self.ret,
                self.dense_return,
                self.length,
                self.success,
                inner,
            ),
        )
    }
    fn restore(&mut self, state: &serde_json::Value) -> Result<()> {
        let (ret, dense_return, length, success, inner): (
            f64,
            f64,
            usize,
            bool,
            serde_json::Value,
        ) = crate::env::from_snapshot(self.inner.id(), state)?;
        self.inner.restore(&inner)?;
        (self.ret, self.dense_return, self.length, self.success) =
            (ret, dense_return, length, success);
        Ok(())
    }
}
