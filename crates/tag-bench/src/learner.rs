//! The learners a cell can train: a learner's config resolved from a spec (what a cell id hashes), and the
//! agent built from that config (what a cell runs). One match arm per learner in each.

use std::collections::BTreeMap;

use serde::{Serialize, de::DeserializeOwned};
use tag_agents::{Agent, Ddpg, DdpgConfig, Ppo, PpoConfig, Sac, SacConfig, Vpg, VpgConfig};

use crate::error::{BenchError, Result};
use crate::spec::{Learner, NetworkSpec};

/// `Ok` when `learner` is in this build; otherwise why not. One arm per learner.
pub fn learner_available(learner: Learner) -> std::result::Result<(), String> {
    match learner {
        Learner::Vpg | Learner::Ppo | Learner::Sac | Learner::Ddpg => Ok(()),
    }
}

/// Whether the loop shapes its rewards under TAG (eq. 24): the replay-buffer learners.
pub fn value_based(learner: Learner) -> bool {
    matches!(learner, Learner::Ddpg | Learner::Sac)
}

/// What a spec says about one learner of one cell, before defaults.
pub struct LearnerInputs<'a> {
    /// The table's network sizes, learning rate and γ.
    pub network: &'a NetworkSpec,
    /// The cell's seed.
    pub seed: u64,
    /// Env steps per epoch: on-policy learners collect one epoch per update (the paper's protocol).
    pub rollout_steps: usize,
    /// The spec's `[learners.<id>]` fields, then the preset's, merged.
    pub fields: &'a BTreeMap<String, serde_json::Value>,
    /// Names the cell in error messages.
    pub label: &'a str,
}

/// The learner's full config as JSON: its `Default`, then the network sizes and seed (for the fields the
/// config has), then the spec's extra fields (each must be a field of the config), normalised by a round trip
/// through the typed config, so that two specs that mean the same config give the same JSON.
pub fn resolve_config(learner: Learner, inputs: &LearnerInputs) -> Result<serde_json::Value> {
    match learner {
        Learner::Sac => resolve::<SacConfig>("SacConfig", inputs),
        Learner::Ddpg => resolve::<DdpgConfig>("DdpgConfig", inputs),
        Learner::Vpg => resolve::<VpgConfig>("VpgConfig", inputs),
        Learner::Ppo => resolve::<PpoConfig>("PpoConfig", inputs),
    }
}

/// A learner built from its resolved config ([`resolve_config`]) for an env's spaces.
pub fn build_agent(
    learner: Learner,
    config: &serde_json::Value,
    obs_dim: usize,
    low: &[f64],
    high: &[f64],
    label: &str,
) -> Result<Box<dyn Agent + Send>> {
    learner_available(learner).map_err(|reason| BenchError::NotAvailable {
        algorithm: learner.name().into(),
        reason,
    })?;
    let agent_err = |source| BenchError::Agent {
        cell: label.to_string(),
        source,
    };
    Ok(match learner {
        Learner::Sac => {
            Box::new(Sac::new(obs_dim, low, high, typed(config, label)?).map_err(agent_err)?)
        }
        Learner::Ddpg => {
            Box::new(Ddpg::new(obs_dim, low, high, typed(config, label)?).map_err(agent_err)?)
        }
        Learner::Vpg => {
            Box::new(Vpg::new(obs_dim, low, high, typed(config, label)?).map_err(agent_err)?)
        }
        Learner::Ppo => {
            Box::new(Ppo::new(obs_dim, low, high, typed(config, label)?).map_err(agent_err)?)
        }
    })
}

fn typed<C: DeserializeOwned>(v: &serde_json::Value, label: &str) -> Result<C> {
    serde_json::from_value(v.clone()).map_err(|source| BenchError::Json {
        what: format!("{label}: the learner's config"),
        source,
    })
}

fn resolve<C: Serialize + DeserializeOwned + Default>(
    type_name: &str,
    inputs: &LearnerInputs,
) -> Result<serde_json::Value> {
    let label = inputs.label;
    let json_err = |source| BenchError::Json {
        what: format!("{label}: {type_name}"),
        source,
    };
    let mut v = serde_json::to_value(C::default()).map_err(json_err)?;
    let obj = v.as_object_mut().ok_or_else(|| BenchError::Invalid {
        file: label.to_string(),
        message: format!("{type_name} does not serialize to an object"),
    })?;
    let mut set = |k: &str, x: serde_json::Value| {
        if obj.contains_key(k) {
            obj.insert(k.to_string(), x);
        }
    };
    let n = inputs.network;
    set("hidden", serde_json::json!(n.hidden));
    set("lr", serde_json::json!(n.lr));
    set("gamma", serde_json::json!(n.gamma));
    set("seed", serde_json::json!(inputs.seed));
    set("rollout_steps", serde_json::json!(inputs.rollout_steps));
    for (k, x) in inputs.fields {
        if !obj.contains_key(k) {
            return Err(BenchError::Invalid {
                file: label.to_string(),
                message: format!(
                    "learner field `{k}` is not a field of {type_name}; its fields: {}",
                    obj.keys().cloned().collect::<Vec<_>>().join(", ")
                ),
            });
        }
        obj.insert(k.clone(), x.clone());
    }
    let c: C = serde_json::from_value(v).map_err(json_err)?;
    serde_json::to_value(&c).map_err(json_err)
}
