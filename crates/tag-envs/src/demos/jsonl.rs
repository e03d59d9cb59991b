//! The demonstrations file: JSON Lines, written by [`Demonstrations::to_jsonl`] and read by
//! [`Demonstrations::parse`].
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

use super::{
    DEMO_MAX_ABS, DEMO_RANGE_WHY, DemoEpisode, Demonstrations, FORMAT, Provenance, VERSION,
    in_range,
};
use crate::error::{EnvError, Result};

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
                    let ep = open.get_or_insert_with(|| DemoEpisode::new(None));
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
