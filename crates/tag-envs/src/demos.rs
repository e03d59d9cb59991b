//! Expert demonstrations: state–action pairs with episode boundaries, returns and provenance, and their
//! recording. Their file format is in `demos/jsonl.rs`.

use serde::{Deserialize, Serialize};

use crate::env::Env;
use crate::error::{EnvError, Result};

mod jsonl;

/// The `format` tag of the header line.
pub const FORMAT: &str = "tag-demos";
/// The format version this crate writes and reads.
pub const VERSION: u32 = 1;

/// A policy that produced demonstrations.
pub trait Expert {
    /// A human-readable name, recorded in the provenance.
    fn name(&self) -> &str;
    /// The expert's action for observation `obs`.
    fn act(&mut self, obs: &[f64]) -> Result<Vec<f64>>;
}

/// Where demonstrations came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    /// Environment id, e.g. `SparseReach-L10`.
    pub env: String,
    /// The expert's name.
    pub expert: String,
    /// Base seed: episode `i` was reset with seed `seed + i`.
    pub seed: u64,
    /// UTC date of recording, `YYYY-MM-DD`.
    pub date: String,
    /// The command that produced the file.
    pub command: String,
}

/// One episode of demonstrations.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoEpisode {
    /// The seed the episode was reset with, if known.
    pub seed: Option<u64>,
    /// States (observations before acting), one per pair.
    pub states: Vec<Vec<f64>>,
    /// Actions, one per pair.
    pub actions: Vec<Vec<f64>>,
    /// Undelayed rewards, one per pair.
    pub rewards: Vec<f64>,
    /// The last recorded step terminated the episode.
    pub terminated: bool,
    /// The last recorded step was truncated by a time limit.
    pub truncated: bool,
    /// Recording stopped before the episode ended.
    pub cut: bool,
    /// Return of the whole episode when it was cut (the expert ran on unrecorded); `None` when not cut.
    pub full_return: Option<f64>,
}

impl DemoEpisode {
    /// An episode with no pairs yet, reset with `seed` if known.
    pub fn new(seed: Option<u64>) -> Self {
        Self {
            seed,
            states: Vec::new(),
            actions: Vec::new(),
            rewards: Vec::new(),
            terminated: false,
            truncated: false,
            cut: false,
            full_return: None,
        }
    }

    /// Number of pairs.
    pub fn len(&self) -> usize {
        self.states.len()
    }

    /// Whether the episode has no pairs.
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// Sum of the recorded rewards.
    pub fn recorded_return(&self) -> f64 {
        self.rewards.iter().sum()
    }

    /// The episode's return: `full_return` when it was cut, else the sum of the recorded rewards.
    pub fn episode_return(&self) -> f64 {
        self.full_return.unwrap_or_else(|| self.recorded_return())
    }
}

/// The largest magnitude a demonstration's state, action or reward may have ([`DEMO_RANGE_WHY`]). Every env
/// here stays orders of magnitude inside it.
pub const DEMO_MAX_ABS: f64 = 1e6;
/// Why [`DEMO_MAX_ABS`]: the teacher's GP fits length scales within scikit-learn's bounds (1e-5, 1e5), so a
/// spread of states far beyond them makes the fit end at a bound or on a non-finite likelihood, long after
/// the file was read.
pub const DEMO_RANGE_WHY: &str =
    "the GP teacher's length scales are fitted within (1e-5, 1e5) and cannot span more";

/// Whether a demonstration value is finite and within ±[`DEMO_MAX_ABS`].
fn in_range(v: f64) -> bool {
    v.is_finite() && v.abs() <= DEMO_MAX_ABS
}

/// A set of demonstrations (the paper's `D_d = {s_i, a_i}`), grouped into episodes.
#[derive(Debug, Clone, PartialEq)]
pub struct Demonstrations {
    /// Where they came from.
    pub provenance: Provenance,
    /// State dimension.
    pub state_dim: usize,
    /// Action dimension.
    pub action_dim: usize,
    /// The episodes, in recording order.
    pub episodes: Vec<DemoEpisode>,
}

impl Demonstrations {
    /// Total number of state–action pairs.
    pub fn len(&self) -> usize {
        self.episodes.iter().map(DemoEpisode::len).sum()
    }

    /// Whether there are no pairs.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// All states, in order.
    pub fn states(&self) -> Vec<Vec<f64>> {
        self.episodes
            .iter()
            .flat_map(|e| e.states.iter().cloned())
            .collect()
    }

    /// All actions, in order.
    pub fn actions(&self) -> Vec<Vec<f64>> {
        self.episodes
            .iter()
            .flat_map(|e| e.actions.iter().cloned())
            .collect()
    }

    /// Every `(state, action)` pair, in order.
    pub fn pairs(&self) -> impl Iterator<Item = (&[f64], &[f64])> {
        self.episodes.iter().flat_map(|e| {
            e.states
                .iter()
                .zip(&e.actions)
                .map(|(s, a)| (s.as_slice(), a.as_slice()))
        })
    }

    /// The largest episode return (the paper's `r_max`, used for `T_r = 0.8 r_max`).
    pub fn max_return(&self) -> Option<f64> {
        self.episodes
            .iter()
            .map(DemoEpisode::episode_return)
            .reduce(f64::max)
    }

    /// Records `n_pairs` pairs of `expert` acting in `env`: episode `i` is reset with seed `base_seed + i`;
    /// the last episode is cut at `n_pairs` and then run to its end unrecorded to get its full return.
    /// `date` and `command` go into the provenance.
    pub fn record<E: Env + ?Sized, X: Expert + ?Sized>(
        env: &mut E,
        expert: &mut X,
        n_pairs: usize,
        base_seed: u64,
        date: &str,
        command: &str,
    ) -> Result<Self> {
        Self::record_spread(env, expert, n_pairs, 1, base_seed, date, command)
    }

    /// Records `n_pairs` pairs spread evenly over `episodes` seeded episodes: episode `i` (seed `base_seed + i`)
    /// gives its first ⌈`n_pairs` / `episodes`⌉ pairs and is then run to its end unrecorded (its full return
    /// kept, as for a cut episode). An episode that ends sooner gives what it has, and further episodes make
    /// up the rest, so there are always `n_pairs` pairs. Each episode's pairs stay consecutive, so its
    /// transitions (s, a, r, s′) are real ones. `episodes` = 1 is [`Demonstrations::record`].
    pub fn record_spread<E: Env + ?Sized, X: Expert + ?Sized>(
        env: &mut E,
        expert: &mut X,
        n_pairs: usize,
        episodes: usize,
        base_seed: u64,
        date: &str,
        command: &str,
    ) -> Result<Self> {
        if n_pairs == 0 {
            return Err(EnvError::Config(
                "recording 0 demonstration pairs; ask for at least 1".into(),
            ));
        }
        if episodes == 0 || episodes > n_pairs {
            return Err(EnvError::Config(format!(
                "spreading {n_pairs} demonstration pairs over {episodes} episodes; give 1 <= episodes <= pairs"
            )));
        }
        let cap = n_pairs.div_ceil(episodes);
        let state_dim = env.observation_space().dim();
        let action_dim = env.action_space().dim();
        let mut episodes = Vec::new();
        let mut total = 0;
        let mut i = 0u64;
        // An expert that never ends an episode without a time limit would loop forever; cap the steps.
        let step_cap = env.max_episode_steps().unwrap_or(1_000_000);
        while total < n_pairs {
            let seed = base_seed.checked_add(i).ok_or_else(|| {
                EnvError::Config(
                    "base seed + episode index overflows u64; use a smaller seed".into(),
                )
            })?;
            let mut obs = env.reset(Some(seed))?;
            let mut ep = DemoEpisode::new(Some(seed));
            let mut full = 0.0;
            let mut steps = 0;
            loop {
                let action = expert.act(&obs)?;
                let r = env.step(&action)?;
                steps += 1;
                full += r.dense_reward();
                if total < n_pairs && ep.states.len() < cap {
                    ep.states.push(std::mem::replace(&mut obs, r.obs.clone()));
                    ep.actions.push(action);
                    ep.rewards.push(r.dense_reward());
                    ep.terminated = r.terminated;
                    ep.truncated = r.truncated;
                    total += 1;
                    if (total == n_pairs || ep.states.len() == cap) && !r.done() {
                        ep.cut = true;
                    }
                } else {
                    obs = r.obs.clone();
                }
                if r.done() {
                    break;
                }
                if steps >= step_cap {
                    return Err(EnvError::Config(format!(
                        "{}: the expert ran {steps} steps without the episode ending; wrap the env in a TimeLimit",
                        env.id()
                    )));
                }
            }
            if ep.cut {
                ep.full_return = Some(full);
            }
            episodes.push(ep);
            i += 1;
        }
        Ok(Self {
            provenance: Provenance {
                env: env.id().to_string(),
                expert: expert.name().to_string(),
                seed: base_seed,
                date: date.to_string(),
                command: command.to_string(),
            },
            state_dim,
            action_dim,
            episodes,
        })
    }
}
