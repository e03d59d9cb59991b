//! Expert demonstrations: state–action pairs with episode boundaries, returns and provenance.
//!
//! # File format (JSON Lines, `tag-demos` version 1)
//!
//! One JSON object per line, each with a `kind`:
//!
//! 1. `{"kind":"header","format":"tag-demos","version":1,"state_dim":4,"action_dim":2,"provenance":{...}}`,
//!    exactly once, first. `provenance` has `env`, `expert`, `seed`, `date`, `command`.
//! 2. `{"kind":"pair","episode":0,"t":0,"state":[...],"action":[...],"reward":-0.5}` — one per pair, episodes
//!    numbered from 0 and steps from 0, in order; `reward` is the undelayed reward of that step.
//! 3. `{"kind":"episode_end","episode":0,"seed":7,"return":97.5,"terminated":true,"truncated":false,
//!    "cut":false,"full_return":97.5}` after the pairs of each episode. `return` is the sum of the episode's
//!    recorded rewards; `cut` marks an episode whose recording stopped early (the pair budget ran out), in
//!    which case `full_return` is the return the expert went on to get when the episode ran to its end.
//!
//! [`Demonstrations::load`] validates everything (dimensions, finiteness, order, returns) and names the line
//! of the first bad record.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::env::Env;
use crate::error::{EnvError, Result};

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

#[derive(Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
enum Record {
    Header {
        format: String,
        version: u32,
        state_dim: usize,
        action_dim: usize,
        provenance: Provenance,
    },
    Pair {
        episode: usize,
        t: usize,
        state: Vec<f64>,
        action: Vec<f64>,
        reward: f64,
    },
    EpisodeEnd {
        episode: usize,
        seed: Option<u64>,
        #[serde(rename = "return")]
        ret: f64,
        terminated: bool,
        truncated: bool,
        cut: bool,
        full_return: Option<f64>,
    },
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
            let mut ep = DemoEpisode {
                seed: Some(seed),
                states: Vec::new(),
                actions: Vec::new(),
                rewards: Vec::new(),
                terminated: false,
                truncated: false,
                cut: false,
                full_return: None,
            };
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

    /// Serialises to the JSON Lines format described in the module docs.
    pub fn to_jsonl(&self) -> Result<String> {
        let mut out = String::new();
        let mut push = |r: &Record| -> Result<()> {
            let line = serde_json::to_string(r).map_err(|e| {
                EnvError::Config(format!("could not serialise demonstrations: {e}"))
            })?;
            out.push_str(&line);
            out.push('\n');
            Ok(())
        };
        push(&Record::Header {
            format: FORMAT.to_string(),
            version: VERSION,
            state_dim: self.state_dim,
            action_dim: self.action_dim,
            provenance: self.provenance.clone(),
        })?;
        for (e, ep) in self.episodes.iter().enumerate() {
            if ep.is_empty() || ep.actions.len() != ep.len() || ep.rewards.len() != ep.len() {
                return Err(EnvError::Config(format!(
                    "episode {e} has {} states, {} actions and {} rewards; give each episode at least one pair \
                     and one action and reward per state",
                    ep.len(),
                    ep.actions.len(),
                    ep.rewards.len()
                )));
            }
            for t in 0..ep.len() {
                if ep.states[t].len() != self.state_dim || ep.actions[t].len() != self.action_dim {
                    return Err(EnvError::Config(format!(
                        "episode {e} pair {t} has a {}-D state and a {}-D action, but state_dim = {} and \
                         action_dim = {}; make every pair match the declared dimensions",
                        ep.states[t].len(),
                        ep.actions[t].len(),
                        self.state_dim,
                        self.action_dim
                    )));
                }
                for v in ep.states[t]
                    .iter()
                    .chain(&ep.actions[t])
                    .chain([&ep.rewards[t]])
                {
                    if !v.is_finite() {
                        return Err(EnvError::Config(format!(
                            "episode {e} pair {t} holds {v}, which JSON cannot store; record finite values only"
                        )));
                    }
                }
                push(&Record::Pair {
                    episode: e,
                    t,
                    state: ep.states[t].clone(),
                    action: ep.actions[t].clone(),
                    reward: ep.rewards[t],
                })?;
            }
            push(&Record::EpisodeEnd {
                episode: e,
                seed: ep.seed,
                ret: ep.recorded_return(),
                terminated: ep.terminated,
                truncated: ep.truncated,
                cut: ep.cut,
                full_return: ep.full_return,
            })?;
        }
        Ok(out)
    }

    /// Writes the JSON Lines file atomically ([`tag_io::write_atomic`]), creating parent directories.
    pub fn save(&self, path: &Path) -> Result<()> {
        let text = self.to_jsonl()?;
        tag_io::write_atomic(path, text.as_bytes()).map_err(|source| EnvError::Io {
            path: path.to_path_buf(),
            source,
        })
    }

    /// Reads and validates a JSON Lines file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| EnvError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Parses and validates JSON Lines text; `origin` names the source in error messages.
    pub fn parse(text: &str, origin: &str) -> Result<Self> {
        let err = |line: usize, message: String| EnvError::Demo {
            path: origin.to_string(),
            line,
            message,
        };
        let mut header: Option<(usize, usize, Provenance)> = None;
        let mut episodes: Vec<DemoEpisode> = Vec::new();
        let mut open: Option<DemoEpisode> = None;
        let mut last_line = 0;
        for (idx, raw) in text.lines().enumerate() {
            let line = idx + 1;
            last_line = line;
            if raw.trim().is_empty() {
                return Err(err(
                    line,
                    "empty line; remove blank lines (one JSON record per line)".into(),
                ));
            }
            let record: Record = serde_json::from_str(raw).map_err(|e| {
                err(
                    line,
                    format!(
                        "not a valid record ({e}); every line must be a header, pair or episode_end object \
                         (NaN/inf cannot be stored: JSON has no such numbers)"
                    ),
                )
            })?;
            match record {
                Record::Header {
                    format,
                    version,
                    state_dim,
                    action_dim,
                    provenance,
                } => {
                    if line != 1 {
                        return Err(err(
                            line,
                            "a second header; the header must be the first line only".into(),
                        ));
                    }
                    if format != FORMAT || version != VERSION {
                        return Err(err(
                            line,
                            format!(
                                "format {format:?} version {version}; this reader reads {FORMAT:?} version {VERSION}"
                            ),
                        ));
                    }
                    if state_dim == 0 || action_dim == 0 {
                        return Err(err(
                            line,
                            "state_dim and action_dim must be at least 1".into(),
                        ));
                    }
                    header = Some((state_dim, action_dim, provenance));
                }
                Record::Pair {
                    episode,
                    t,
                    state,
                    action,
                    reward,
                } => {
                    let (sd, ad, _) = header.as_ref().ok_or_else(|| {
                        err(
                            line,
                            "a pair before the header; put the header first".into(),
                        )
                    })?;
                    if episode != episodes.len() {
                        return Err(err(
                            line,
                            format!(
                                "pair of episode {episode} where episode {} was expected; number episodes 0, 1, … in order and close each with an episode_end",
                                episodes.len()
                            ),
                        ));
                    }
                    let ep = open.get_or_insert_with(|| DemoEpisode {
                        seed: None,
                        states: Vec::new(),
                        actions: Vec::new(),
                        rewards: Vec::new(),
                        terminated: false,
                        truncated: false,
                        cut: false,
                        full_return: None,
                    });
                    if t != ep.len() {
                        return Err(err(
                            line,
                            format!(
                                "pair t = {t} where t = {} was expected; steps must count 0, 1, … within an episode",
                                ep.len()
                            ),
                        ));
                    }
                    if state.len() != *sd {
                        return Err(err(
                            line,
                            format!(
                                "state has {} components but the header says state_dim = {sd}",
                                state.len()
                            ),
                        ));
                    }
                    if action.len() != *ad {
                        return Err(err(
                            line,
                            format!(
                                "action has {} components but the header says action_dim = {ad}",
                                action.len()
                            ),
                        ));
                    }
                    for (what, xs) in [("state", &state), ("action", &action)] {
                        if let Some((i, v)) = xs.iter().enumerate().find(|(_, v)| !in_range(**v)) {
                            return Err(err(
                                line,
                                format!(
                                    "{what} component {i} is {v:e}; values must be finite and within \
                                     ±{DEMO_MAX_ABS:e} ({DEMO_RANGE_WHY})"
                                ),
                            ));
                        }
                    }
                    if !in_range(reward) {
                        return Err(err(
                            line,
                            format!(
                                "reward is {reward:e}; values must be finite and within ±{DEMO_MAX_ABS:e} \
                                 ({DEMO_RANGE_WHY})"
                            ),
                        ));
                    }
                    ep.states.push(state);
                    ep.actions.push(action);
                    ep.rewards.push(reward);
                }
                Record::EpisodeEnd {
                    episode,
                    seed,
                    ret,
                    terminated,
                    truncated,
                    cut,
                    full_return,
                } => {
                    if header.is_none() {
                        return Err(err(
                            line,
                            "an episode_end before the header; put the header first".into(),
                        ));
                    }
                    let mut ep = open.take().ok_or_else(|| {
                        err(line, format!("episode_end of episode {episode} with no pairs; every episode needs at least one pair"))
                    })?;
                    if episode != episodes.len() {
                        return Err(err(
                            line,
                            format!(
                                "episode_end of episode {episode} closes episode {}; the numbers must match",
                                episodes.len()
                            ),
                        ));
                    }
                    let sum = ep.recorded_return();
                    if !ret.is_finite() || (ret - sum).abs() > 1e-9 * sum.abs().max(1.0) {
                        return Err(err(
                            line,
                            format!(
                                "return {ret} differs from the sum of the episode's rewards, {sum}; fix the return or the rewards"
                            ),
                        ));
                    }
                    if cut && (terminated || truncated) {
                        return Err(err(
                            line,
                            "an episode cannot be both cut and ended (terminated/truncated)".into(),
                        ));
                    }
                    if cut != full_return.is_some() {
                        return Err(err(
                            line,
                            "full_return must be given exactly when cut is true".into(),
                        ));
                    }
                    if let Some(f) = full_return.filter(|f| !f.is_finite()) {
                        return Err(err(
                            line,
                            format!("full_return is {f}; values must be finite"),
                        ));
                    }
                    ep.seed = seed;
                    ep.terminated = terminated;
                    ep.truncated = truncated;
                    ep.cut = cut;
                    ep.full_return = full_return;
                    episodes.push(ep);
                }
            }
        }
        let (state_dim, action_dim, provenance) = header.ok_or_else(|| {
            err(
                0,
                "no header line; the file is empty or not a tag-demos file".into(),
            )
        })?;
        if let Some(ep) = open {
            return Err(err(
                last_line,
                format!(
                    "the file ends inside episode {} ({} pairs) with no episode_end; the file is truncated",
                    episodes.len(),
                    ep.len()
                ),
            ));
        }
        if episodes.is_empty() {
            return Err(err(
                last_line,
                "no episodes; a demonstrations file needs at least one pair".into(),
            ));
        }
        Ok(Self {
            provenance,
            state_dim,
            action_dim,
            episodes,
        })
    }
}
