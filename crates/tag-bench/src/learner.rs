//! The learner registry: every learner a cell can train, one entry each: its id, its display name, the spec
//! tables its fields come from, how its config is resolved from a spec (what a cell id hashes) and how the
//! agent is built from that config (what a cell runs). Adding a learner to the grid is one entry here and its
//! experiment fields: `spec::Method` makes it a method alone, with TAG and with TAE.

use serde::{Deserialize, Serialize, de::DeserializeOwned};
use tag_agents::{
    AdversarialConfig, AdversarialCore, Agent, Bottleneck, Ddpg, DdpgConfig, LearnerKind, Ppo,
    PpoConfig, Sac, SacConfig, SacFd, SacFdConfig, Td3, Td3Config, Vpg, VpgConfig,
};
use tag_envs::Demonstrations;

use crate::error::{BenchError, Result};

/// The config of variant `$variant` of a resolved config, cloned for the learner to own; another variant is an
/// error (a registry entry whose resolve and build disagree).
macro_rules! typed {
    ($v:expr, $b:expr, $variant:ident) => {
        match $v {
            LearnerConfig::$variant(c) => c.clone(),
            other => {
                return Err(BenchError::Invalid {
                    file: $b.label.to_string(),
                    message: format!(
                        "the learner's config is not a {} config: {other:?}",
                        stringify!($variant)
                    ),
                });
            }
        }
    };
}

/// Network sizes shared by every learner of a table (Section V-A-3: the same hidden layers).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetworkSpec {
    /// Hidden widths.
    pub hidden: Vec<usize>,
    /// Adam learning rate (paper: 1e-3).
    pub lr: f64,
    /// Discount γ (paper: 0.99).
    pub gamma: f64,
}

/// What a spec says about one learner of one cell, before defaults.
pub struct LearnerInputs<'a> {
    /// The table's network sizes, learning rate and γ.
    pub network: &'a NetworkSpec,
    /// The cell's seed.
    pub seed: u64,
    /// Env steps per epoch: on-policy learners collect one epoch per update (the paper's protocol).
    pub rollout_steps: usize,
    /// The fields of the entry's spec tables ([`LearnerEntry::tables`]), spec then preset, merged, as the
    /// spec's TOML gives them.
    pub fields: &'a toml::Table,
    /// Names the cell in error messages.
    pub label: &'a str,
}

/// What building an agent needs besides its config.
pub struct BuildInputs<'a> {
    /// Observation dimension.
    pub obs_dim: usize,
    /// The action box.
    pub low: &'a [f64],
    /// The action box.
    pub high: &'a [f64],
    /// The demonstrations, for a learner that learns from them ([`LearnerEntry::uses_demos`]).
    pub demos: Option<&'a Demonstrations>,
    /// Names the cell in error messages.
    pub label: &'a str,
}

/// A learner's resolved config, typed: what a cell id hashes and what its agent is built from. It serialises as
/// the config itself (untagged), the JSON a cell id has always hashed; a stored cell's config is read back
/// through its learner's entry ([`LearnerEntry::read_config`]), which knows the variant.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum LearnerConfig {
    /// VPG's.
    Vpg(VpgConfig),
    /// PPO's.
    Ppo(PpoConfig),
    /// DDPG's.
    Ddpg(DdpgConfig),
    /// TD3's.
    Td3(Td3Config),
    /// SAC's.
    Sac(SacConfig),
    /// SACfD's.
    SacFd(SacFdConfig),
    /// GAIL-SAC's and VAIL-SAC's.
    Adversarial(AdversarialConfig),
}

type Resolve = fn(&LearnerInputs) -> Result<LearnerConfig>;
type Read = fn(serde_json::Value) -> std::result::Result<LearnerConfig, serde_json::Error>;
type Build = fn(&LearnerConfig, &BuildInputs) -> Result<Box<dyn Agent + Send>>;

/// One learner.
pub struct LearnerEntry {
    /// The id in specs and algorithm ids: `sac`, `sacfd`, ….
    pub id: &'static str,
    /// As the paper prints it.
    pub name: &'static str,
    /// The `[learners.<table>]` spec tables whose fields it takes, in order. A SAC-based baseline takes
    /// `sac`'s first: every SAC of a table runs with the same SAC settings.
    pub tables: &'static [&'static str],
    /// It learns from the demonstrations itself (the learning-from-demonstration baselines).
    pub uses_demos: bool,
    /// Its `kind()`: a value-based learner's rewards are shaped under a teacher (eq. 24). Checked against the
    /// built agent's `kind()` when a cell runs.
    pub kind: LearnerKind,
    resolve: Resolve,
    read: Read,
    build: Build,
}

impl LearnerEntry {
    /// The learner's full config: its `Default`, then the network sizes and seed (for the fields the config
    /// has), then the spec's fields (each must be a field of the config), in one conversion from the spec's
    /// TOML to the typed config, checked by the learner's own `validate`.
    pub fn resolve_config(&self, inputs: &LearnerInputs) -> Result<LearnerConfig> {
        (self.resolve)(inputs)
    }

    /// A stored cell's config (its `summary.json`), read back as this learner's.
    pub fn read_config(
        &self,
        v: serde_json::Value,
    ) -> std::result::Result<LearnerConfig, serde_json::Error> {
        (self.read)(v)
    }

    /// The agent of a resolved config.
    pub fn build(
        &self,
        config: &LearnerConfig,
        inputs: &BuildInputs,
    ) -> Result<Box<dyn Agent + Send>> {
        let agent = (self.build)(config, inputs)?;
        if agent.kind() != self.kind {
            return Err(BenchError::Runner(format!(
                "{}: the registry says {:?}, the agent is {:?}",
                self.id,
                self.kind,
                agent.kind()
            )));
        }
        Ok(agent)
    }

    /// Whether eq. 24 shapes its rewards under a teacher.
    pub fn value_based(&self) -> bool {
        self.kind == LearnerKind::ValueBased
    }
}

/// Every learner, in the paper's order (TD3, which the paper does not have, beside DDPG).
pub const LEARNERS: &[LearnerEntry] = &[
    LearnerEntry {
        id: "vpg",
        name: "VPG",
        tables: &["vpg"],
        uses_demos: false,
        kind: LearnerKind::PolicyBased,
        resolve: |i| resolve::<VpgConfig>("VpgConfig", i).map(LearnerConfig::Vpg),
        read: |v| serde_json::from_value(v).map(LearnerConfig::Vpg),
        build: |v, b| {
            Ok(Box::new(
                Vpg::new(b.obs_dim, b.low, b.high, typed!(v, b, Vpg)).map_err(agent(b))?,
            ))
        },
    },
    LearnerEntry {
        id: "ppo",
        name: "PPO",
        tables: &["ppo"],
        uses_demos: false,
        kind: LearnerKind::PolicyBased,
        resolve: |i| resolve::<PpoConfig>("PpoConfig", i).map(LearnerConfig::Ppo),
        read: |v| serde_json::from_value(v).map(LearnerConfig::Ppo),
        build: |v, b| {
            Ok(Box::new(
                Ppo::new(b.obs_dim, b.low, b.high, typed!(v, b, Ppo)).map_err(agent(b))?,
            ))
        },
    },
    LearnerEntry {
        id: "ddpg",
        name: "DDPG",
        tables: &["ddpg"],
        uses_demos: false,
        kind: LearnerKind::ValueBased,
        resolve: |i| resolve::<DdpgConfig>("DdpgConfig", i).map(LearnerConfig::Ddpg),
        read: |v| serde_json::from_value(v).map(LearnerConfig::Ddpg),
        build: |v, b| {
            Ok(Box::new(
                Ddpg::new(b.obs_dim, b.low, b.high, typed!(v, b, Ddpg)).map_err(agent(b))?,
            ))
        },
    },
    LearnerEntry {
        id: "td3",
        name: "TD3",
        tables: &["ddpg", "td3"],
        uses_demos: false,
        kind: LearnerKind::ValueBased,
        resolve: |i| resolve::<Td3Config>("Td3Config", i).map(LearnerConfig::Td3),
        read: |v| serde_json::from_value(v).map(LearnerConfig::Td3),
        build: |v, b| {
            Ok(Box::new(
                Td3::new(b.obs_dim, b.low, b.high, typed!(v, b, Td3)).map_err(agent(b))?,
            ))
        },
    },
    LearnerEntry {
        id: "sac",
        name: "SAC",
        tables: &["sac"],
        uses_demos: false,
        kind: LearnerKind::ValueBased,
        resolve: |i| resolve::<SacConfig>("SacConfig", i).map(LearnerConfig::Sac),
        read: |v| serde_json::from_value(v).map(LearnerConfig::Sac),
        build: |v, b| {
            Ok(Box::new(
                Sac::new(b.obs_dim, b.low, b.high, typed!(v, b, Sac)).map_err(agent(b))?,
            ))
        },
    },
    LearnerEntry {
        id: "sacfd",
        name: "SACfD",
        tables: &["sac", "sacfd"],
        uses_demos: true,
        kind: LearnerKind::ValueBased,
        resolve: |i| resolve::<SacFdConfig>("SacFdConfig", i).map(LearnerConfig::SacFd),
        read: |v| serde_json::from_value(v).map(LearnerConfig::SacFd),
        build: |v, b| {
            let d = demos(b)?;
            Ok(Box::new(
                SacFd::new(b.obs_dim, b.low, b.high, typed!(v, b, SacFd), d).map_err(agent(b))?,
            ))
        },
    },
    LearnerEntry {
        id: "gail-sac",
        name: "GAIL with SAC",
        tables: &["sac", "gail-sac"],
        uses_demos: true,
        kind: LearnerKind::ValueBased,
        resolve: |i| {
            resolve::<AdversarialConfig>("AdversarialConfig", i).map(LearnerConfig::Adversarial)
        },
        read: |v| serde_json::from_value(v).map(LearnerConfig::Adversarial),
        build: |v, b| adversarial(Bottleneck::None, v, b),
    },
    LearnerEntry {
        id: "vail-sac",
        name: "VAIL with SAC",
        tables: &["sac", "vail-sac"],
        uses_demos: true,
        kind: LearnerKind::ValueBased,
        resolve: |i| {
            resolve::<AdversarialConfig>("AdversarialConfig", i).map(LearnerConfig::Adversarial)
        },
        read: |v| serde_json::from_value(v).map(LearnerConfig::Adversarial),
        build: |v, b| adversarial(Bottleneck::Variational, v, b),
    },
];

/// The entry of `id`.
pub fn entry(id: &str) -> Option<&'static LearnerEntry> {
    LEARNERS.iter().find(|e| e.id == id)
}

/// The ids of every entry, comma-separated (for messages).
pub fn ids() -> String {
    LEARNERS.iter().map(|e| e.id).collect::<Vec<_>>().join(", ")
}

fn adversarial(
    kind: Bottleneck,
    v: &LearnerConfig,
    b: &BuildInputs,
) -> Result<Box<dyn Agent + Send>> {
    let d = demos(b)?;
    Ok(Box::new(
        AdversarialCore::learner(kind, b.obs_dim, b.low, b.high, typed!(v, b, Adversarial), d)
            .map_err(agent(b))?,
    ))
}

fn demos<'a>(b: &BuildInputs<'a>) -> Result<&'a Demonstrations> {
    b.demos.ok_or_else(|| BenchError::Invalid {
        file: b.label.to_string(),
        message: "this learner learns from demonstrations; the cell has none".into(),
    })
}

fn agent(b: &BuildInputs) -> impl FnOnce(tag_agents::AgentError) -> BenchError {
    let cell = b.label.to_string();
    move |source| BenchError::Agent { cell, source }
}

fn resolve<C: Serialize + DeserializeOwned + Default + tag_agents::CheckedConfig>(
    type_name: &str,
    inputs: &LearnerInputs,
) -> Result<C> {
    let label = inputs.label;
    let toml_err = |e: toml::ser::Error| BenchError::Invalid {
        file: label.to_string(),
        message: format!("{type_name} does not serialise to a TOML table: {e}"),
    };
    // The default as a table: its keys are the config's fields (an optional one, `None` by default, is left out
    // and is still a field: the config must take it and give it back).
    let mut table = toml::Table::try_from(C::default()).map_err(toml_err)?;
    let mut set = |k: &str, x: toml::Value| {
        if let Some(v) = table.get_mut(k) {
            *v = x;
        }
    };
    let n = inputs.network;
    let int = |x: usize| toml::Value::Integer(x as i64);
    set(
        "hidden",
        toml::Value::Array(n.hidden.iter().map(|&h| int(h)).collect()),
    );
    set("lr", toml::Value::Float(n.lr));
    set("gamma", toml::Value::Float(n.gamma));
    set("seed", toml::Value::Integer(inputs.seed as i64));
    set("rollout_steps", int(inputs.rollout_steps));
    let defaults: Vec<String> = table.keys().cloned().collect();
    let not_a_field = |k: &str| BenchError::Invalid {
        file: label.to_string(),
        message: format!(
            "learner field `{k}` is not a field of {type_name}; its fields: {} (and the optional fields its docs \
             name)",
            defaults.join(", ")
        ),
    };
    let base = table.clone();
    for (k, x) in inputs.fields {
        table.insert(k.clone(), x.clone());
    }
    let c = C::deserialize(toml::Value::Table(table)).map_err(|e| {
        if let Some(k) = inputs.fields.keys().find(|k| !defaults.contains(k))
            && e.to_string().contains("unknown field")
        {
            return not_a_field(k);
        }
        // serde's message names the value, not the field: the field is the one that fails on its own.
        let alone = |k: &String, x: &toml::Value| {
            let mut one = base.clone();
            one.insert(k.clone(), x.clone());
            C::deserialize(toml::Value::Table(one)).err()
        };
        match inputs
            .fields
            .iter()
            .find_map(|(k, x)| alone(k, x).map(|e| (k, x, e)))
        {
            Some((k, x, e)) => BenchError::Invalid {
                file: label.to_string(),
                message: format!(
                    "learner field `{k}` = {x}: {e}; give a value of {type_name}'s type for it"
                ),
            },
            None => BenchError::Invalid {
                file: label.to_string(),
                message: format!("{type_name}: {e}"),
            },
        }
    })?;
    // A field the config read without keeping (one a flattened part ignores) is not one of its fields.
    let out = toml::Table::try_from(&c).map_err(toml_err)?;
    if let Some(k) = inputs.fields.keys().find(|k| !out.contains_key(k.as_str())) {
        return Err(not_a_field(k));
    }
    // Every field in range (the learner's own checks), when the grid expands, rather than by the learner when its cell starts.
    c.validate().map_err(|source| BenchError::Agent {
        cell: label.to_string(),
        source,
    })?;
    Ok(c)
}
