//! The learning-from-demonstration baselines of the paper's Table II, each a core of the off-policy shell with
//! SAC underneath ([`SacCore`]) and the same demonstrations as TAG:
//!
//! * [`SacFd`]: SAC from demonstrations, after DQfD (Hester et al. 2018) and Nair et al. 2018: a permanent
//!   demonstration buffer, minibatches with a fixed share of demonstration transitions, and a behaviour-cloning
//!   term on the actor gated by the Q-filter;
//! * [`AdversarialSac`] with [`Bottleneck::None`], GAIL-SAC: GAIL (Ho & Ermon 2016) in the off-policy form of DAC (Kostrikov et al. 2019): a discriminator
//!   D(s, a) trained by binary cross-entropy on demonstration pairs against replay samples with a gradient
//!   penalty, and SAC on the discriminator's reward only;
//! * [`AdversarialSac`] with [`Bottleneck::Variational`], VAIL-SAC: VAIL (Peng et al. 2019): the discriminator encodes (s, a) into a Gaussian latent z and
//!   classifies z, with the KL to N(0, I) held at I_c by a dual variable β; reward and SAC as in GAIL-SAC.
//!
//! `docs/agents.md` lists every choice, its reason and the source's value.

use rand_chacha::ChaCha8Rng;
use tag_envs::Demonstrations;

use crate::buffer::{Batch, ReplayBuffer};
use crate::error::{AgentError, Result};

mod adversarial;
mod sacfd;

pub use adversarial::{
    AdversarialConfig, AdversarialCore, AdversarialSac, Bottleneck, Discriminator,
    DiscriminatorConfig, DiscriminatorStep, dual_step,
};
pub use sacfd::{SacFd, SacFdConfig, SacFdCore};

/// The demonstrations as (s, a, r, s', terminated) transitions in a buffer that is never overwritten
/// (its capacity is their number), actions mapped to [−1, 1]^m like the replay's.
///
/// The files hold per episode its states, actions and rewards and whether the last step terminated. s' of
/// pair t is the state of pair t + 1; the last pair of a terminated episode gets s' = s (never used: there
/// is no bootstrapping from a terminal state); the last pair of an episode that was cut or truncated has no
/// s' and is left out of the transitions.
pub struct DemoBuffer {
    buffer: ReplayBuffer,
    /// FNV-1a over the stored values: a resumed run must see the same demonstrations.
    fingerprint: u64,
}

impl DemoBuffer {
    /// The transitions of `demos` for an env with `obs_dim`-D observations and the action box
    /// [`low`, `high`].
    pub fn new(demos: &Demonstrations, obs_dim: usize, low: &[f64], high: &[f64]) -> Result<Self> {
        if demos.state_dim != obs_dim || demos.action_dim != low.len() {
            return Err(AgentError::InvalidConfig {
                name: "demonstrations",
                value: format!(
                    "state dim {}, action dim {} for an env of {obs_dim} and {}",
                    demos.state_dim,
                    demos.action_dim,
                    low.len()
                ),
                hint: "record the demonstrations on the env the learner trains on",
            });
        }
        let mut rows = Vec::new();
        for ep in &demos.episodes {
            for t in 0..ep.len() {
                let last = t + 1 == ep.len();
                let next = if !last {
                    ep.states[t + 1].clone()
                } else if ep.terminated {
                    ep.states[t].clone()
                } else {
                    continue;
                };
                rows.push((t, ep, next, last && ep.terminated));
            }
        }
        if rows.is_empty() {
            return Err(AgentError::InvalidConfig {
                name: "demonstrations",
                value: "0 transitions".into(),
                hint: "give at least one demonstration step with a known next state",
            });
        }
        let action_box = tag_envs::ActionBox::new(low, high)?;
        let mut buffer = ReplayBuffer::new(obs_dim, low.len(), rows.len())?;
        let mut fingerprint = 0xcbf2_9ce4_8422_2325u64;
        for (t, ep, next, terminated) in rows {
            let a = action_box.to_unit(&ep.actions[t]);
            for x in ep.states[t]
                .iter()
                .chain(&a)
                .chain(&next)
                .chain([&ep.rewards[t]])
            {
                for byte in x.to_bits().to_le_bytes() {
                    fingerprint = (fingerprint ^ byte as u64).wrapping_mul(0x0100_0000_01b3);
                }
            }
            buffer.push(&ep.states[t], &a, ep.rewards[t], &next, terminated)?;
        }
        Ok(Self {
            buffer,
            fingerprint,
        })
    }

    /// Transitions stored.
    pub fn len(&self) -> usize {
        self.buffer.len()
    }

    /// Whether none are stored (never, once built).
    pub fn is_empty(&self) -> bool {
        self.buffer.is_empty()
    }

    /// `n` transitions drawn uniformly with replacement.
    pub fn sample(&self, n: usize, rng: &mut ChaCha8Rng) -> Result<Batch> {
        // With replacement: n may exceed the number of pairs (50 in the paper's setting).
        let mut out = Batch {
            len: 0,
            obs: Vec::new(),
            action: Vec::new(),
            reward: Vec::new(),
            next_obs: Vec::new(),
            terminated: Vec::new(),
        };
        let mut left = n;
        while left > 0 {
            let k = left.min(self.buffer.len());
            append(&mut out, &self.buffer.sample(k, rng)?);
            left -= k;
        }
        Ok(out)
    }

    fn check_fingerprint(&self, v: &serde_json::Value) -> Result<()> {
        let saved = v
            .get("demo_fingerprint")
            .and_then(serde_json::Value::as_str);
        if saved != Some(self.fingerprint.to_string().as_str()) {
            return Err(AgentError::Checkpoint(
                "the checkpoint was written with other demonstrations; resume with the same ones or start in a \
                 fresh directory"
                    .into(),
            ));
        }
        Ok(())
    }
}

/// Appends the rows of `b` to `out`.
pub(super) fn append(out: &mut Batch, b: &Batch) {
    out.len += b.len;
    out.obs.extend_from_slice(&b.obs);
    out.action.extend_from_slice(&b.action);
    out.reward.extend_from_slice(&b.reward);
    out.next_obs.extend_from_slice(&b.next_obs);
    out.terminated.extend_from_slice(&b.terminated);
}

pub(super) fn bad(name: &'static str, value: f64, hint: &'static str) -> AgentError {
    AgentError::InvalidConfig {
        name,
        value: value.to_string(),
        hint,
    }
}

#[cfg(test)]
pub(super) mod tests {

    use rand::{Rng, SeedableRng};

    use super::*;

    use crate::sac::SacConfig;

    pub(crate) fn toy_demos(n: usize) -> Demonstrations {
        // One terminated episode of n pairs on a 2-D state, the expert's action a = s (inside the box).
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let states: Vec<Vec<f64>> = (0..n)
            .map(|_| vec![rng.random_range(-0.9..0.9), rng.random_range(-0.9..0.9)])
            .collect();
        let ep = tag_envs::DemoEpisode {
            seed: None,
            actions: states.clone(),
            rewards: vec![1.0; n],
            states,
            terminated: true,
            truncated: false,
            cut: false,
            full_return: None,
        };
        Demonstrations {
            provenance: tag_envs::Provenance {
                env: "toy".into(),
                expert: "a = s".into(),
                seed: 0,
                date: "2026-12-15".into(),
                command: "unit test".into(),
            },
            state_dim: 2,
            action_dim: 2,
            episodes: vec![ep],
        }
    }

    pub(crate) fn small_sac() -> SacConfig {
        SacConfig {
            hidden: vec![16, 16],
            batch_size: 16,
            warmup_steps: 16,
            ..SacConfig::default()
        }
    }

    #[test]
    fn demonstrations_become_transitions_with_next_states() {
        let d = toy_demos(5);
        let b = DemoBuffer::new(&d, 2, &[-1.0; 2], &[1.0; 2]).unwrap();
        assert_eq!(b.len(), 5, "a terminated episode keeps its last pair");
        let mut cut = d.clone();
        cut.episodes[0].terminated = false;
        cut.episodes[0].cut = true;
        let b = DemoBuffer::new(&cut, 2, &[-1.0; 2], &[1.0; 2]).unwrap();
        assert_eq!(
            b.len(),
            4,
            "the last pair of a cut episode has no next state"
        );
        let e = DemoBuffer::new(&d, 3, &[-1.0; 2], &[1.0; 2])
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("demonstrations"), "{e}");
    }
}
