//! A trained SAC actor kept as a deterministic policy, a = tanh(μ(s)) mapped onto the env's action box: the
//! form of the experts the MuJoCo demonstrations are recorded with (Section V-A-3: "collected by the
//! best-trained agent in the dense reward setting").
//!
//! On disk: `<name>.safetensors` (the actor's layers as `actor.<i>.weight` / `actor.<i>.bias`, its output the
//! 2m heads μ and log σ) beside `<name>.json` ([`PolicyMeta`]: layer sizes, the action box and the weights
//! file's SHA-256, checked on load).

use std::path::Path;

use candle_core::{Device, Tensor};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tag_envs::ActionBox;

use crate::checkpoint::{read_tensors, write_tensors};
use crate::error::{AgentError, Result, check_finite, check_len};
use crate::nn::Mlp;
use crate::sac::Sac;
use crate::state::TensorMap;

/// What `<name>.json` holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyMeta {
    /// Always `"sac-actor"`.
    pub kind: String,
    /// The actor's layer widths `[obs_dim, hidden…, 2 × act_dim]`.
    pub sizes: Vec<usize>,
    /// The env's action box, low end.
    pub low: Vec<f64>,
    /// The env's action box, high end.
    pub high: Vec<f64>,
    /// SHA-256 (hex) of the weights file.
    pub weights_sha256: String,
}

const KIND: &str = "sac-actor";

/// A deterministic policy from a SAC actor.
#[derive(Debug)]
pub struct SacPolicy {
    sizes: Vec<usize>,
    actor: Mlp,
    action_box: ActionBox,
}

fn bad_file(path: &Path, what: String) -> AgentError {
    AgentError::Checkpoint(format!("{}: {what}", path.display()))
}

impl Sac {
    /// The current actor as a deterministic policy (a copy: training on does not change it).
    pub fn policy(&self) -> Result<SacPolicy> {
        let action_box = self.action_box().clone();
        Ok(SacPolicy {
            sizes: self.core.actor_sizes(),
            actor: self.core.actor().deep_clone()?,
            action_box,
        })
    }
}

impl SacPolicy {
    /// Observation width.
    pub fn obs_dim(&self) -> usize {
        self.sizes[0]
    }

    /// Action width.
    pub fn act_dim(&self) -> usize {
        self.action_box.dim()
    }

    /// tanh(μ(s)) in env units for one observation.
    pub fn act(&self, obs: &[f64]) -> Result<Vec<f64>> {
        check_len("policy observation", obs, self.obs_dim())?;
        check_finite("policy observation", obs)?;
        let x: Vec<f32> = obs.iter().map(|&v| v as f32).collect();
        let out = self
            .actor
            .forward(&Tensor::from_vec(x, (1, obs.len()), &Device::Cpu)?)?
            .flatten_all()?
            .to_vec1::<f32>()?;
        let m = self.act_dim();
        let unit: Vec<f64> = out[..m].iter().map(|&u| f64::from(u.tanh())).collect();
        Ok(self.action_box.to_env(&unit))
    }

    /// Writes `weights` (safetensors) and its `.json` beside it, each atomically.
    pub fn save(&self, weights: &Path) -> Result<()> {
        let mut named = Vec::new();
        self.actor.named_tensors("actor", &mut named);
        let weights_sha256 = write_tensors(weights, &TensorMap(named.into_iter().collect()))?;
        let meta = PolicyMeta {
            kind: KIND.into(),
            sizes: self.sizes.clone(),
            low: self.action_box.low().to_vec(),
            high: self.action_box.high().to_vec(),
            weights_sha256,
        };
        let json = weights.with_extension("json");
        let text = serde_json::to_string_pretty(&meta)
            .map_err(|e| bad_file(&json, format!("could not serialise: {e}")))?;
        tag_io::write_atomic(&json, (text + "\n").as_bytes())
            .map_err(|source| AgentError::Io { path: json, source })
    }

    /// Reads a policy written by [`SacPolicy::save`]: the `.json` beside `weights` first, then the weights,
    /// whose digest must match it and whose tensors must have the layer sizes it names.
    pub fn load(weights: &Path) -> Result<Self> {
        let json = weights.with_extension("json");
        let text = std::fs::read_to_string(&json).map_err(|source| AgentError::Io {
            path: json.clone(),
            source,
        })?;
        let meta: PolicyMeta = serde_json::from_str(&text).map_err(|e| {
            bad_file(
                &json,
                format!("not a policy description ({e}); it is written by SacPolicy::save"),
            )
        })?;
        if meta.kind != KIND
            || meta.sizes.len() < 2
            || meta.sizes.last() != Some(&(2 * meta.low.len()))
        {
            return Err(bad_file(
                &json,
                format!(
                    "kind {:?} with sizes {:?} and a {}-D action box is not a SAC actor (its output is 2 × the \
                     action width)",
                    meta.kind,
                    meta.sizes,
                    meta.low.len()
                ),
            ));
        }
        let map = read_tensors(weights, Some(&meta.weights_sha256))?;
        // The initialisation is overwritten by the file's tensors (shapes checked).
        let actor = Mlp::new(&meta.sizes, &mut ChaCha8Rng::seed_from_u64(0), &Device::Cpu)?;
        actor.load_named("actor", &map)?;
        Ok(Self {
            action_box: ActionBox::new(&meta.low, &meta.high)?,
            sizes: meta.sizes,
            actor,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Agent, SacConfig};

    /// Saved and loaded, the policy acts as the learner's deterministic action, bit for bit; a weights file
    /// that is not the one its description names is refused.
    #[test]
    fn a_saved_policy_acts_as_the_learner_and_a_swapped_file_is_refused() {
        let cfg = SacConfig {
            hidden: vec![16, 16],
            seed: 3,
            ..SacConfig::default()
        };
        let sac = Sac::new(5, &[-2.0, 0.0], &[2.0, 1.0], cfg.clone()).unwrap();
        let dir = std::env::temp_dir().join(format!("tag-expert-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("actor.safetensors");
        sac.policy().unwrap().save(&path).unwrap();
        let p = SacPolicy::load(&path).unwrap();
        assert_eq!((p.obs_dim(), p.act_dim()), (5, 2));
        for k in 0..5 {
            let obs: Vec<f64> = (0..5).map(|i| ((i * 3 + k) as f64).sin()).collect();
            let a = p.act(&obs).unwrap();
            assert_eq!(a, sac.act_deterministic(&obs).unwrap());
            assert!((-2.0..=2.0).contains(&a[0]) && (0.0..=1.0).contains(&a[1]));
        }
        assert!(p.act(&[0.0; 4]).is_err());

        // Another learner's weights under the same description.
        let other = Sac::new(5, &[-2.0, 0.0], &[2.0, 1.0], SacConfig { seed: 4, ..cfg }).unwrap();
        let other_path = dir.join("other.safetensors");
        other.policy().unwrap().save(&other_path).unwrap();
        std::fs::copy(&other_path, &path).unwrap();
        let e = SacPolicy::load(&path).unwrap_err().to_string();
        assert!(
            e.contains("SHA-256") && e.contains("swapped with another"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
