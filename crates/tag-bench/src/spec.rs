//! Experiment specs (`data/experiments/table-N.toml`): algorithms, envs, seeds, budgets, TAG parameters,
//! network sizes, per preset.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};
use tag_policy::GpTeacherConfig;

use crate::error::{BenchError, Result, read_toml};
use crate::learner::NetworkSpec;
use crate::method::Method;

/// TAG parameters (Section V-A-2 and our choices, `docs/agents.md`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TagSpec {
    /// β (paper: 0.5).
    pub beta: f64,
    /// T_gp (paper: 0.04 on sparse-reach).
    pub t_gp: f64,
    /// T_r of eq. 16 as a return (paper: 80 on sparse-reach). Exactly one of `t_r` and `t_r_of_r_max`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t_r: Option<f64>,
    /// T_r of eq. 16 as a share of the demonstrations' r_max, the best episode return they hold (paper: 0.8 on
    /// delayed MuJoCo, Section V-A-2); resolved per env from its demonstrations file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t_r_of_r_max: Option<f64>,
    /// δ of eq. 15 (ours: 0.1).
    pub delta: f64,
    /// c of eq. 24 for value-based learners (ours: 1).
    pub shaping_c: f64,
    /// T_eu of eq. 25 for TAE, in normalised state units.
    pub t_eu: f64,
    /// Demonstrations per row, relative to the workspace root: `{size}` is replaced by L and `{env}` by the
    /// env (the family of a sized spec, the env id of a spec of `envs`).
    pub demos: String,
    /// How the GP teacher is built and fitted (`[tag.gp]`, fields of `tag_policy::GpTeacherConfig`; omitted
    /// fields take its defaults).
    #[serde(default)]
    pub gp: GpTeacherConfig,
}

/// One preset: seeds and budgets.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PresetSpec {
    /// What it is for.
    #[serde(default)]
    pub description: String,
    /// Number of seeds (seeds `first_seed`, `first_seed + 1`, …).
    pub seeds: u32,
    /// The first seed.
    #[serde(default)]
    pub first_seed: u64,
    /// Epochs per cell.
    pub epochs: usize,
    /// Env steps per epoch = this × the env's max episode length (paper: 10).
    #[serde(default = "default_factor")]
    pub steps_per_epoch_factor: usize,
    /// Evaluation episodes after each epoch (paper: 10).
    #[serde(default = "default_eval")]
    pub eval_episodes: usize,
    /// A subset of the spec's sizes (default: all).
    #[serde(default)]
    pub sizes: Option<Vec<u32>>,
    /// A subset of the spec's envs (default: all).
    #[serde(default)]
    pub envs: Option<Vec<String>>,
    /// A subset of the spec's methods (default: all).
    #[serde(default)]
    pub algorithms: Option<Vec<Method>>,
    /// Replaces the spec's network sizes.
    #[serde(default)]
    pub network: Option<NetworkSpec>,
    /// Per-learner fields merged over the spec's `learners` tables.
    #[serde(default)]
    pub learners: BTreeMap<String, toml::Table>,
}

fn default_factor() -> usize {
    10
}
fn default_eval() -> usize {
    10
}

/// An experiment spec: one per table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentSpec {
    /// The paper table it reproduces (1 … 4).
    pub table: u32,
    /// What it is.
    #[serde(default)]
    pub description: String,
    /// The methods, by algorithm id (see [`Method::parse`]; an unknown id is an error when the file is read).
    pub algorithms: Vec<Method>,
    /// Environment family of a table whose rows are sizes: `sparse-reach` (random target) or
    /// `sparse-reach-fixed` (target at the centre). Empty for a table of `envs`.
    #[serde(default)]
    pub env: String,
    /// Sparse-reach sizes L, the rows of a sparse-reach table.
    #[serde(default)]
    pub sizes: Vec<u32>,
    /// The rows of a table of named envs (`delayed-hopper`, `delayed-walker2d`, `delayed-halfcheetah`): given
    /// instead of `env` and `sizes`.
    #[serde(default)]
    pub envs: Vec<String>,
    /// TAG parameters.
    pub tag: TagSpec,
    /// Network sizes.
    pub network: NetworkSpec,
    /// Extra fields per learner (`[learners.sac]` → `tag_agents::SacConfig` fields; a SAC-based baseline takes
    /// `[learners.sac]`, then its own table).
    #[serde(default)]
    pub learners: BTreeMap<String, toml::Table>,
    /// Presets by name.
    pub presets: BTreeMap<String, PresetSpec>,
}

/// The presets every spec must define.
pub const PRESETS: [&str; 5] = ["smoke", "ci", "quick", "standard", "paper"];

/// The most seeds a preset or `--seeds` may ask for: the paper runs 5, and 1000 seeds of the `paper` preset
/// would already take months on one machine. A larger number is almost surely a typo.
pub const MAX_SEEDS: u32 = 1000;
/// The largest eq. 24 bonus c: with γ = 0.99 the critic's targets reach 1e8 and their squared errors 1e16,
/// far inside f32 (3.4e38); the paper's c is 0.1–1. Beyond it a critic loss overflows mid-run.
pub const MAX_SHAPING_C: f64 = 1e6;
/// The most epochs a preset or `--epochs` may ask for: the paper preset runs a few hundred, and a count the
/// records' JSON and the TOML of the bands cannot hold would otherwise fail only when the first cell ends.
pub const MAX_EPOCHS: usize = 100_000;
/// The largest `steps_per_epoch_factor` (an epoch is this many max-length episodes): the tables use 5–20; at
/// 10 000 one epoch of a 1000-step MuJoCo episode is 10⁷ env steps, a core-day.
pub const MAX_STEPS_PER_EPOCH_FACTOR: usize = 10_000;
/// The most test episodes per evaluation: the paper uses 10, and each costs as many env steps and forwards as
/// an episode of training; 10 000 already makes an evaluation longer than a table's epoch.
pub const MAX_EVAL_EPISODES: usize = 10_000;

impl ExperimentSpec {
    /// Loads and validates `path`.
    pub fn load(path: &Path) -> Result<Self> {
        let s: Self = read_toml(path)?;
        s.validate(&path.display().to_string())?;
        Ok(s)
    }

    /// Loads `data/experiments/table-{n}.toml` under `root`.
    pub fn load_table(root: &Path, n: u32) -> Result<Self> {
        Self::load(&root.join(format!("data/experiments/table-{n}.toml")))
    }

    /// Checks the spec; errors say which field is wrong.
    pub fn validate(&self, file: &str) -> Result<()> {
        let bad = |message: String| BenchError::Invalid {
            file: file.to_string(),
            message,
        };
        match (
            self.envs.is_empty(),
            self.env.is_empty(),
            self.sizes.is_empty(),
        ) {
            (true, false, false) => {
                if tag_envs::SparseReachFamily::parse(&self.env).is_err() {
                    return Err(bad(format!(
                        "env `{}`: a table of sizes runs `sparse-reach` or `sparse-reach-fixed`",
                        self.env
                    )));
                }
                if self.sizes.iter().any(|&l| l < 2) {
                    return Err(bad(format!("`sizes` {:?}: each must be >= 2", self.sizes)));
                }
            }
            (false, true, true) => {
                if let Some(e) = self.envs.iter().find(|e| !is_named_env(e)) {
                    return Err(bad(format!(
                        "envs: `{e}` is not a named env; use {}",
                        named_envs().join(", ")
                    )));
                }
            }
            _ => {
                return Err(bad(
                    "give either `env` (a sparse-reach family) and `sizes`, or `envs` (named envs such as \
                     `delayed-hopper`), not both or neither"
                        .into(),
                ));
            }
        }
        if self.algorithms.is_empty() {
            return Err(bad("`algorithms` is empty; list at least one".into()));
        }
        let t = &self.tag;
        if !(0.0..=1.0).contains(&t.beta) {
            return Err(bad(format!("tag.beta = {:?}: must lie in [0, 1]", t.beta)));
        }
        if !(t.t_gp > 0.0 && t.t_gp.is_finite()) {
            return Err(bad(format!("tag.t_gp = {:?}: must be > 0", t.t_gp)));
        }
        // Every env of the tables has actions in [-1, 1]; tag-policy checks δ again against the env's own box.
        tag_policy::check_delta(0, t.delta, 1.0)
            .map_err(|e| bad(format!("tag.delta = {:?}: {e}", t.delta)))?;
        if !(t.t_eu > 0.0 && t.t_eu.is_finite()) {
            return Err(bad(format!("tag.t_eu = {:?}: must be > 0", t.t_eu)));
        }
        // T_r is a test return below which the teacher is asked (eq. 16); on every env of the paper the
        // returns the teacher should help reach are positive (sparse-reach ≤ 100, T_r = 0.8 · r_max on MuJoCo),
        // so a T_r ≤ 0 would silently switch the teacher off for good.
        match (t.t_r, t.t_r_of_r_max) {
            (Some(t_r), None) if !(t_r > 0.0 && t_r.is_finite()) => {
                return Err(bad(format!(
                    "tag.t_r = {t_r:?}: must be a finite return > 0 (the paper: 80 on sparse-reach)"
                )));
            }
            (None, Some(f)) if !(f > 0.0 && f.is_finite()) => {
                return Err(bad(format!(
                    "tag.t_r_of_r_max = {f:?}: must be a finite share > 0 of r_max (the paper: 0.8 on \
                     delayed MuJoCo)"
                )));
            }
            (Some(_), None) | (None, Some(_)) => {}
            _ => {
                return Err(bad(
                    "give exactly one of tag.t_r (a return) and tag.t_r_of_r_max (a share of the \
                     demonstrations' r_max)"
                        .into(),
                ));
            }
        }
        if !(t.shaping_c >= 0.0 && t.shaping_c <= MAX_SHAPING_C) {
            return Err(bad(format!(
                "tag.shaping_c = {:?}: the eq. 24 bonus c must lie in [0, {MAX_SHAPING_C:e}] (0: no shaping); a \
                 critic's targets grow to c / (1 − γ) and their squared errors must stay inside f32",
                t.shaping_c
            )));
        }
        crate::error::check_finite("tag.gp", &t.gp).map_err(|e| bad(e.to_string()))?;
        t.gp.fit
            .validate()
            .map_err(|e| bad(format!("tag.gp.fit: {e}")))?;
        let (needs, rows) = if self.envs.is_empty() {
            ("{size}", "sizes")
        } else {
            ("{env}", "envs")
        };
        if !t.demos.contains(needs) {
            return Err(bad(format!(
                "tag.demos = `{}`: must contain `{needs}`, one file per entry of `{rows}`",
                t.demos
            )));
        }
        check_network(&self.network).map_err(|m| bad(format!("network: {m}")))?;
        check_learner_keys(&self.learners).map_err(|m| bad(format!("learners: {m}")))?;
        for name in PRESETS {
            if !self.presets.contains_key(name) {
                return Err(bad(format!(
                    "preset `{name}` is missing; define [presets.{name}]"
                )));
            }
        }
        for (name, p) in &self.presets {
            let bad = |m: String| bad(format!("presets.{name}: {m}"));
            if p.seeds > MAX_SEEDS {
                return Err(bad(format!("seeds = {}: at most {MAX_SEEDS}", p.seeds)));
            }
            if p.epochs > MAX_EPOCHS {
                return Err(bad(format!("epochs = {}: at most {MAX_EPOCHS}", p.epochs)));
            }
            if p.steps_per_epoch_factor > MAX_STEPS_PER_EPOCH_FACTOR {
                return Err(bad(format!(
                    "steps_per_epoch_factor = {}: at most {MAX_STEPS_PER_EPOCH_FACTOR} (an epoch of that many \
                     max-length episodes; the tables use 5-20)",
                    p.steps_per_epoch_factor
                )));
            }
            if p.eval_episodes > MAX_EVAL_EPISODES {
                return Err(bad(format!(
                    "eval_episodes = {}: at most {MAX_EVAL_EPISODES} (the paper tests on 10)",
                    p.eval_episodes
                )));
            }
            if p.seeds == 0
                || p.epochs == 0
                || p.steps_per_epoch_factor == 0
                || p.eval_episodes == 0
            {
                return Err(bad(
                    "seeds, epochs, steps_per_epoch_factor and eval_episodes must be >= 1".into(),
                ));
            }
            if let Some(sizes) = &p.sizes
                && let Some(l) = sizes.iter().find(|l| !self.sizes.contains(l))
            {
                return Err(bad(format!(
                    "size {l} is not among the spec's sizes {:?}",
                    self.sizes
                )));
            }
            if let Some(envs) = &p.envs
                && let Some(e) = envs.iter().find(|e| !self.envs.contains(e))
            {
                return Err(bad(format!(
                    "env `{e}` is not among the spec's envs {:?}",
                    self.envs
                )));
            }
            if let Some(algs) = &p.algorithms
                && let Some(a) = algs.iter().find(|a| !self.algorithms.contains(a))
            {
                let ids: Vec<String> = self.algorithms.iter().map(|m| m.id()).collect();
                return Err(bad(format!(
                    "algorithm `{a}` is not among the spec's algorithms {ids:?}"
                )));
            }
            if let Some(n) = &p.network {
                check_network(n).map_err(|m| bad(format!("network: {m}")))?;
            }
            check_learner_keys(&p.learners).map_err(|m| bad(format!("learners: {m}")))?;
        }
        Ok(())
    }

    /// The preset `name`.
    pub fn preset(&self, name: &str) -> Result<&PresetSpec> {
        self.presets
            .get(name)
            .ok_or_else(|| BenchError::UnknownPreset {
                name: name.to_string(),
                known: self.presets.keys().cloned().collect::<Vec<_>>().join(", "),
            })
    }
}

/// Whether `id` is a named env a spec's `envs` may hold (the paper's delayed MuJoCo robots).
pub fn is_named_env(id: &str) -> bool {
    tag_envs::locomotion::Locomotion::parse_delayed(id).is_some()
}

/// The named envs, for messages.
pub fn named_envs() -> Vec<String> {
    tag_envs::locomotion::Locomotion::ALL
        .iter()
        .map(|l| l.delayed_id())
        .collect()
}

fn check_network(n: &NetworkSpec) -> std::result::Result<(), String> {
    if n.hidden.is_empty() || n.hidden.contains(&0) {
        return Err(format!(
            "hidden {:?}: give at least one width, each >= 1",
            n.hidden
        ));
    }
    use tag_agents::{MAX_HIDDEN_LAYERS, MAX_HIDDEN_WIDTH};
    if let Some(w) = n.hidden.iter().find(|w| **w > MAX_HIDDEN_WIDTH) {
        return Err(format!(
            "hidden width {w}: at most {MAX_HIDDEN_WIDTH} (its weights alone would need {:.0} GiB; the tables \
             use 64 and 256)",
            (*w as f64).powi(2) * 4.0 * 3.0 / (1u64 << 30) as f64
        ));
    }
    if n.hidden.len() > MAX_HIDDEN_LAYERS {
        return Err(format!(
            "{} hidden layers: at most {MAX_HIDDEN_LAYERS} (the tables use 2)",
            n.hidden.len()
        ));
    }
    if !(n.lr > 0.0 && n.lr <= tag_agents::MAX_LR) {
        return Err(format!(
            "lr = {:?}: must lie in (0, {}]; above it Adam's steps make the losses overflow (the paper uses 1e-3)",
            n.lr,
            tag_agents::MAX_LR
        ));
    }
    if !(0.0..=1.0).contains(&n.gamma) {
        return Err(format!("gamma = {:?}: must lie in [0, 1]", n.gamma));
    }
    Ok(())
}

/// Every key of a `learners` table names a learner of the registry.
pub(crate) fn check_learner_keys(
    l: &BTreeMap<String, toml::Table>,
) -> std::result::Result<(), String> {
    for k in l.keys() {
        if crate::learner::entry(k).is_none() {
            return Err(format!(
                "`{k}` is not a learner ({})",
                crate::learner::ids()
            ));
        }
    }
    Ok(())
}
