//! Experiment specs (`data/experiments/table-N.toml`): algorithms, envs, seeds, budgets, TAG parameters,
//! network sizes, per preset.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};
use tag_policy::GpTeacherConfig;

use crate::error::{BenchError, Result, read_toml};
use crate::learner::LearnerEntry;
pub use crate::learner::NetworkSpec;

/// A learner of the registry ([`crate::learner::LEARNERS`]), by its entry: a spec names it by id (`sac`,
/// `sacfd`, …). Compared and ordered by id.
#[derive(Clone, Copy)]
pub struct Learner(&'static LearnerEntry);

impl Learner {
    /// The learner of registry id `id`, if the registry has one.
    pub fn parse(id: &str) -> Option<Self> {
        crate::learner::entry(id).map(Learner)
    }

    /// The id used in specs: `vpg`, `ppo`, `ddpg`, `sac`, `sacfd`, ….
    pub fn id(self) -> &'static str {
        self.0.id
    }

    /// As the paper prints it.
    pub fn name(self) -> &'static str {
        self.0.name
    }

    /// Its registry entry.
    pub fn entry(self) -> &'static LearnerEntry {
        self.0
    }
}

impl PartialEq for Learner {
    fn eq(&self, other: &Self) -> bool {
        self.id() == other.id()
    }
}

impl Eq for Learner {}

impl PartialOrd for Learner {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Learner {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.id().cmp(other.id())
    }
}

impl std::hash::Hash for Learner {
    fn hash<H: std::hash::Hasher>(&self, h: &mut H) {
        self.id().hash(h);
    }
}

impl std::fmt::Debug for Learner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.id())
    }
}

/// What a cell runs: a learner of the registry alone (`sac`, `sacfd`), with TAG (`tag-sac`), with the
/// Euclidean teacher (TAE, `tae-sac`), or the GP teacher alone (`gp`). A learner added to the registry is at
/// once a method of each kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Method {
    /// The learner alone (`sac`; the learning-from-demonstration baselines `sacfd`, `gail-sac`, `vail-sac`).
    Plain(Learner),
    /// The learner inside TAG with the GP teacher (`tag-sac`).
    Tag(Learner),
    /// The learner inside the gated Euclidean-teacher mechanism of eq. 25 (`tae-sac`).
    Tae(Learner),
    /// The GP teacher alone, its mean action as the policy (`gp`, Table III).
    TeacherOnly,
}

impl Method {
    /// Parses an algorithm id: `gp`, a learner id, or `tag-` / `tae-` and a learner id.
    pub fn parse(s: &str) -> Result<Self> {
        if s == "gp" {
            return Ok(Method::TeacherOnly);
        }
        let unknown = || BenchError::UnknownAlgorithm {
            given: s.to_string(),
            learners: crate::learner::ids(),
        };
        let learner = |id: &str| Learner::parse(id).ok_or_else(unknown);
        // A learner id itself may hold a dash (`gail-sac`): try it whole first.
        if let Some(l) = Learner::parse(s) {
            return Ok(Method::Plain(l));
        }
        if let Some(l) = s.strip_prefix("tag-") {
            Ok(Method::Tag(learner(l)?))
        } else if let Some(l) = s.strip_prefix("tae-") {
            Ok(Method::Tae(learner(l)?))
        } else {
            Err(unknown())
        }
    }

    /// The algorithm id (the inverse of [`Method::parse`]).
    pub fn id(self) -> String {
        match self {
            Method::Plain(l) => l.id().to_string(),
            Method::Tag(l) => format!("tag-{}", l.id()),
            Method::Tae(l) => format!("tae-{}", l.id()),
            Method::TeacherOnly => "gp".into(),
        }
    }

    /// As the paper prints it.
    pub fn name(self) -> String {
        match self {
            Method::Plain(l) => l.name().to_string(),
            Method::Tag(l) => format!("TAG-{}", l.name()),
            Method::Tae(l) => format!("TAE-{}", l.name()),
            Method::TeacherOnly => "GP".into(),
        }
    }

    /// The learner trained, if any: its registry entry.
    pub fn trained(self) -> Option<&'static LearnerEntry> {
        match self {
            Method::Plain(l) | Method::Tag(l) | Method::Tae(l) => Some(l.entry()),
            Method::TeacherOnly => None,
        }
    }

    /// The teacher it uses, if any.
    pub fn teacher(self) -> Option<TeacherKind> {
        match self {
            Method::Tag(_) | Method::TeacherOnly => Some(TeacherKind::Gp),
            Method::Tae(_) => Some(TeacherKind::Euclidean),
            Method::Plain(_) => None,
        }
    }
}

/// A method is stored and serialised as its algorithm id (`tag-sac`), so that a cell's canonical JSON, and
/// with it every cell id, is what it was when the field was a string; reading an unknown id is an error
/// that lists the learners.
impl Serialize for Method {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_str(&self.id())
    }
}

impl<'de> Deserialize<'de> for Method {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let id = String::deserialize(d)?;
        Method::parse(&id).map_err(serde::de::Error::custom)
    }
}

impl std::fmt::Display for Method {
    /// The algorithm id.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.id())
    }
}

/// Which teacher a method uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TeacherKind {
    /// The GP teacher (eqs. 13–14).
    Gp,
    /// The Euclidean teacher (eq. 25).
    Euclidean,
}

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
    /// A subset of the spec's algorithms (default: all).
    #[serde(default)]
    pub algorithms: Option<Vec<String>>,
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
    /// Algorithm ids (see [`Method::parse`]).
    pub algorithms: Vec<String>,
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
        for a in &self.algorithms {
            Method::parse(a).map_err(|e| bad(e.to_string()))?;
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
                return Err(bad(format!(
                    "algorithm `{a}` is not among the spec's algorithms {:?}",
                    self.algorithms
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

/// A reading of the paper's setup where the paper is silent (`data/readings/<name>.toml`): learner fields
/// applied to every method of every table at once (a TAG variant and its baseline always run under the same
/// reading), merged last, over the spec's and the preset's `learners` tables. The default reading is none: the
/// specs as they are.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Reading {
    /// What the reading says and where its values come from (each value's source is in `docs/agents.md`).
    pub description: String,
    /// Per learner id, fields of its config (`tag_agents::SacConfig`, …); a SAC-based baseline takes `sac`'s.
    #[serde(default)]
    pub learners: BTreeMap<String, toml::Table>,
    /// Sparse-reach options (`[env]`: `observation`, `time_limit_factor`, `reach_radius`), for every
    /// sparse-reach row; a table of MuJoCo robots is left as it is.
    #[serde(default)]
    pub env: Option<tag_envs::SparseReachOptions>,
    /// The local GP teacher (`[local_gp]`: fields of `tag_gp::LocalConfig`, the paper's Section VI future
    /// work) for every GP-teacher cell in place of the exact one; the other methods are left as they are.
    #[serde(default)]
    pub local_gp: Option<tag_gp::LocalConfig>,
    /// How every GP teacher reads σ²(s) (`[sigma2]`: fields of `tag_gp::Sigma2Reading`, scikit-learn's
    /// `normalize_y` and the noise in σ²), in place of the spec's; the other methods are left as they are.
    #[serde(default)]
    pub sigma2: Option<tag_gp::Sigma2Reading>,
    /// Policy iterations per epoch of the on-policy learners (VPG, PPO and their TAG variants): each collects
    /// `steps_per_epoch / updates_per_epoch` env steps per update instead of one update per epoch (the
    /// paper's Section V-A-2 gives the epoch, not how many updates it holds). Must divide every row's
    /// steps per epoch; the off-policy learners are left as they are.
    #[serde(default)]
    pub updates_per_epoch: Option<usize>,
    /// Per row of a table of named envs (`[rows.delayed-hopper]`, …): the demonstrations, T_gp and teacher
    /// that a rule chose for that row ([`RowReading`]), for every method of the row that uses them; rows not
    /// named, and tables of sizes, are left as they are.
    #[serde(default)]
    pub rows: BTreeMap<String, RowReading>,
}

/// A reading's settings for one row (a named env): the demonstrations every method of the row that uses
/// them reads (the GP and Euclidean teachers, SACfD, GAIL-SAC, VAIL-SAC), the teacher's T_gp (eq. 16) and
/// its local GP, each in place of the spec's; and the rule that chose them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RowReading {
    /// The rule that chose the values below, and the table it was read off.
    pub rule: String,
    /// The demonstrations (a path under the workspace root), in place of the spec's `tag.demos`.
    #[serde(default)]
    pub demos: Option<String>,
    /// T_gp, in place of the spec's `tag.t_gp`.
    #[serde(default)]
    pub t_gp: Option<f64>,
    /// The local GP teacher (`tag_gp::LocalConfig`) for the row's GP teachers, in place of the exact one.
    #[serde(default)]
    pub local_gp: Option<tag_gp::LocalConfig>,
}

impl Reading {
    /// Loads and checks `data/readings/<name>.toml` under `root`. A field that its learner's config lacks is an
    /// error when the grid expands, before any cell runs.
    pub fn load(root: &Path, name: &str) -> Result<Self> {
        let bad = |message: String| BenchError::Invalid {
            file: format!("--reading {name}"),
            message,
        };
        if name.is_empty()
            || !name
                .chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-')
        {
            return Err(bad(
                "a reading's name is lowercase letters, digits and dashes (a file of data/readings/)".into(),
            ));
        }
        let path = root.join("data/readings").join(format!("{name}.toml"));
        if !path.is_file() {
            let known: Vec<String> = std::fs::read_dir(root.join("data/readings"))
                .into_iter()
                .flatten()
                .flatten()
                .filter_map(|e| {
                    e.file_name()
                        .to_str()
                        .and_then(|n| n.strip_suffix(".toml"))
                        .map(str::to_string)
                })
                .collect();
            return Err(bad(format!(
                "no file {}; the readings are: {}",
                path.display(),
                if known.is_empty() {
                    "none".into()
                } else {
                    known.join(", ")
                }
            )));
        }
        let r: Self = read_toml(&path)?;
        let invalid = |message: String| BenchError::Invalid {
            file: path.display().to_string(),
            message,
        };
        check_learner_keys(&r.learners).map_err(|m| invalid(format!("learners: {m}")))?;
        if let Some(e) = &r.env {
            // The paper's smallest arena: an option that breaks L = 10 is refused before any cell runs.
            e.check(10).map_err(|err| invalid(format!("env: {err}")))?;
        }
        if let Some(l) = &r.local_gp {
            l.validate()
                .map_err(|err| invalid(format!("local_gp: {err}")))?;
        }
        if r.updates_per_epoch == Some(0) {
            return Err(invalid(
                "updates_per_epoch = 0: give at least 1 policy iteration per epoch (1 is the specs' cadence)"
                    .into(),
            ));
        }
        for (row, rr) in &r.rows {
            if tag_envs::locomotion::Locomotion::parse_delayed(row).is_none() {
                return Err(invalid(format!(
                    "rows.{row}: a row of a reading is a named env of Table IV (delayed-hopper, \
                     delayed-walker2d, delayed-halfcheetah)"
                )));
            }
            if let Some(t) = rr.t_gp.filter(|t| !(t.is_finite() && *t > 0.0)) {
                return Err(invalid(format!(
                    "rows.{row}.t_gp = {t}: T_gp must be finite and > 0"
                )));
            }
            if let Some(l) = &rr.local_gp {
                l.validate()
                    .map_err(|err| invalid(format!("rows.{row}.local_gp: {err}")))?;
            }
            if rr.local_gp.is_some() && r.sigma2.is_some_and(|s| !s.is_default()) {
                return Err(invalid(format!(
                    "rows.{row}.local_gp and sigma2 together: the local GP teacher reads σ² as eq. 10 on \
                     the raw actions only; drop one of them"
                )));
            }
        }
        if r.local_gp.is_some() && r.sigma2.is_some_and(|s| !s.is_default()) {
            return Err(invalid(
                "local_gp and sigma2 together: the local GP teacher reads σ² as eq. 10 on the raw actions only; \
                 drop one of them"
                    .into(),
            ));
        }
        Ok(r)
    }
}

fn check_learner_keys(l: &BTreeMap<String, toml::Table>) -> std::result::Result<(), String> {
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Every registry learner is a method alone, with TAG and with TAE, and the ids round-trip, dashes in a
    /// learner's id included.
    #[test]
    fn every_registry_learner_is_a_method_of_each_kind() {
        for e in crate::learner::LEARNERS {
            let l = Learner::parse(e.id).unwrap();
            for (id, m) in [
                (e.id.to_string(), Method::Plain(l)),
                (format!("tag-{}", e.id), Method::Tag(l)),
                (format!("tae-{}", e.id), Method::Tae(l)),
            ] {
                assert_eq!(Method::parse(&id).unwrap(), m, "{id}");
                assert_eq!(m.id(), id);
                assert_eq!(m.trained().map(|t| t.id), Some(e.id));
            }
        }
        assert_eq!(Method::parse("gp").unwrap(), Method::TeacherOnly);
        assert_eq!(Method::parse("vail-sac").unwrap().name(), "VAIL with SAC");
        assert_eq!(
            Method::parse("tag-gail-sac").unwrap().name(),
            "TAG-GAIL with SAC"
        );
        for bad in ["", "tag-", "tag-gp", "sacfd-x", "tae-tag-sac"] {
            let e = Method::parse(bad).unwrap_err().to_string();
            assert!(e.contains("vail-sac"), "{bad}: {e}");
        }
    }
}
