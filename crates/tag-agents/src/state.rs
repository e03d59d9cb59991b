//! What a learner saves to continue exactly where it stopped ([`AgentState`]), the list of its parts that saving
//! and loading both walk ([`Parts`]), and the names its networks' parameters and optimisers' moments take in a
//! checkpoint's tensor files. `checkpoint.rs` writes and reads the files.

use candle_core::{Tensor, Var};
use serde::Serialize;

use crate::error::{AgentError, Result};
use crate::nn::{Adam, Mlp};

/// What a learner saves to continue exactly where it stopped.
#[derive(Debug, Default)]
pub struct AgentState {
    /// Network parameters (→ `weights-*.safetensors`).
    pub weights: TensorMap,
    /// Other tensors: optimiser moments, replay contents (→ `state-*.safetensors`).
    pub tensors: TensorMap,
    /// Everything else: config, RNG state, counters (→ the manifest).
    pub meta: serde_json::Value,
}

impl AgentState {
    /// A state from lists of named tensors.
    pub fn new(
        weights: Vec<(String, Tensor)>,
        tensors: Vec<(String, Tensor)>,
        meta: serde_json::Value,
    ) -> Self {
        Self {
            weights: TensorMap(weights.into_iter().collect()),
            tensors: TensorMap(tensors.into_iter().collect()),
            meta,
        }
    }

    /// The metadata field `key`, deserialised.
    pub fn meta_field<T: serde::de::DeserializeOwned>(&self, key: &str) -> Result<T> {
        let v = self.meta.get(key).ok_or_else(|| {
            AgentError::Checkpoint(format!(
                "agent metadata lacks {key:?}; the checkpoint is from another learner or version"
            ))
        })?;
        T::deserialize(v)
            .map_err(|e| AgentError::Checkpoint(format!("agent metadata {key:?}: {e}")))
    }

    /// Errors unless the saved config `meta["config"]` equals `cfg` (a resumed run must be the same run).
    pub fn check_config<C: Serialize>(&self, learner: &str, cfg: &C) -> Result<()> {
        let ours = serde_json::to_value(cfg)
            .map_err(|e| AgentError::Checkpoint(format!("could not serialise the config: {e}")))?;
        let saved: serde_json::Value = self.meta_field("config")?;
        if saved != ours {
            return Err(AgentError::Checkpoint(format!(
                "the checkpoint was written by a {learner} with config {saved}, this one has {ours}; resume \
                 with the same config or start in a fresh directory"
            )));
        }
        Ok(())
    }
}

/// A learner's networks, loose parameters and optimisers, listed once (by the learner's `parts`): saving and
/// loading a checkpoint both walk this list, so a part cannot be saved and forgotten on load, or the reverse.
/// Tensor names: `{net}.{layer}.weight` / `.bias`, `{var}`, `{adam}.m.{i}` / `.v.{i}`.
#[derive(Default)]
pub struct Parts<'a> {
    nets: Vec<(&'static str, &'a Mlp)>,
    vars: Vec<(&'static str, &'a Var)>,
    opts: Vec<(&'static str, &'a mut Adam)>,
}

impl<'a> Parts<'a> {
    /// An empty list.
    pub fn new() -> Self {
        Self::default()
    }

    /// A network (its weights go to the weights file).
    pub fn net(mut self, name: &'static str, net: &'a Mlp) -> Self {
        self.nets.push((name, net));
        self
    }

    /// A parameter outside a network, e.g. SAC's log α (weights file).
    pub fn var(mut self, name: &'static str, var: &'a Var) -> Self {
        self.vars.push((name, var));
        self
    }

    /// An optimiser (its moments go to the state file, its step count to the manifest).
    pub fn adam(mut self, name: &'static str, opt: &'a mut Adam) -> Self {
        self.opts.push((name, opt));
        self
    }

    /// Appends the weights and the optimiser moments; returns the step counts, by optimiser name.
    pub(crate) fn save(
        self,
        weights: &mut Vec<(String, Tensor)>,
        tensors: &mut Vec<(String, Tensor)>,
    ) -> serde_json::Value {
        for (name, net) in &self.nets {
            net.named_tensors(name, weights);
        }
        for (name, var) in &self.vars {
            weights.push((name.to_string(), var.as_tensor().clone()));
        }
        let mut steps = serde_json::Map::new();
        for (name, opt) in &self.opts {
            opt.named_moments(name, tensors);
            steps.insert(name.to_string(), serde_json::json!(opt.steps()));
        }
        serde_json::Value::Object(steps)
    }

    /// Restores what [`Parts::save`] wrote.
    pub(crate) fn load(self, s: &AgentState, steps: &serde_json::Value) -> Result<()> {
        for (name, net) in &self.nets {
            net.load_named(name, &s.weights)?;
        }
        for (name, var) in &self.vars {
            var.set(&s.weights.get_like(name, var.as_tensor())?)?;
        }
        for (name, opt) in self.opts {
            let t = steps.get(name).and_then(serde_json::Value::as_u64).ok_or_else(|| {
                AgentError::Checkpoint(format!(
                    "the manifest lacks the step count of optimiser {name}; the checkpoint is from another \
                     learner or version"
                ))
            })?;
            opt.load_moments(name, &s.tensors, t)?;
        }
        Ok(())
    }
}

/// Named tensors read from a checkpoint, with shape-checked lookups.
#[derive(Debug, Default)]
pub struct TensorMap(pub std::collections::HashMap<String, Tensor>);

impl TensorMap {
    /// The tensor called `name`, which must have the shape of `like`.
    pub fn get_like(&self, name: &str, like: &Tensor) -> Result<Tensor> {
        let t = self.get(name)?;
        if t.dims() != like.dims() || t.dtype() != like.dtype() {
            return Err(AgentError::Checkpoint(format!(
                "tensor {name} has shape {:?} ({:?}) but the learner expects {:?} ({:?}); the checkpoint \
                 was written by a learner with other sizes",
                t.dims(),
                t.dtype(),
                like.dims(),
                like.dtype()
            )));
        }
        Ok(t.clone())
    }

    /// The tensor called `name`.
    pub fn get(&self, name: &str) -> Result<&Tensor> {
        self.0.get(name).ok_or_else(|| {
            AgentError::Checkpoint(format!(
                "tensor {name} is missing; the checkpoint is incomplete or from another learner"
            ))
        })
    }
}

impl Mlp {
    /// The parameters as named tensors `{prefix}.{layer}.weight` / `.bias`.
    pub fn named_tensors(&self, prefix: &str, out: &mut Vec<(String, Tensor)>) {
        for (i, l) in self.layers.iter().enumerate() {
            out.push((format!("{prefix}.{i}.weight"), l.weight.as_tensor().clone()));
            out.push((format!("{prefix}.{i}.bias"), l.bias.as_tensor().clone()));
        }
    }

    /// Sets the parameters from tensors saved by [`Mlp::named_tensors`] (shapes checked).
    pub fn load_named(&self, prefix: &str, map: &TensorMap) -> Result<()> {
        for (i, l) in self.layers.iter().enumerate() {
            let w = map.get_like(&format!("{prefix}.{i}.weight"), l.weight.as_tensor())?;
            let b = map.get_like(&format!("{prefix}.{i}.bias"), l.bias.as_tensor())?;
            l.weight.set(&w)?;
            l.bias.set(&b)?;
        }
        Ok(())
    }
}

impl Adam {
    /// The moments as named tensors `{prefix}.m.{i}`, `{prefix}.v.{i}` (each shaped like its parameter), for
    /// a checkpoint.
    pub fn named_moments(&self, prefix: &str, out: &mut Vec<(String, Tensor)>) {
        for (i, ((m, v), var)) in self.m.iter().zip(&self.v).zip(&self.vars).enumerate() {
            let t = |x: &[f32]| {
                Tensor::from_slice(x, var.shape(), var.device())
                    .expect("moments are sized like their parameter")
            };
            out.push((format!("{prefix}.m.{i}"), t(m)));
            out.push((format!("{prefix}.v.{i}"), t(v)));
        }
    }

    /// Restores moments saved by [`Adam::named_moments`] and the step count `t`.
    pub fn load_moments(&mut self, prefix: &str, map: &TensorMap, t: u64) -> Result<()> {
        for (i, ((m, v), var)) in self
            .m
            .iter_mut()
            .zip(&mut self.v)
            .zip(&self.vars)
            .enumerate()
        {
            let like = var.as_tensor();
            *m = map
                .get_like(&format!("{prefix}.m.{i}"), like)?
                .flatten_all()?
                .to_vec1::<f32>()?;
            *v = map
                .get_like(&format!("{prefix}.v.{i}"), like)?
                .flatten_all()?
                .to_vec1::<f32>()?;
        }
        self.t = t;
        Ok(())
    }
}
