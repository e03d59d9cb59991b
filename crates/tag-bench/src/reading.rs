//! Readings of the paper's setup where the paper is silent (`data/readings/<name>.toml`), applied to every method
//! of a table alike.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{BenchError, Result, read_toml};
use crate::spec::check_learner_keys;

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
