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

// ---------------------------------------------------------------------------------------------------------
// Demonstrations as transitions.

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

// ---------------------------------------------------------------------------------------------------------
// SACfD.

#[cfg(test)]
mod tests {
    use candle_core::{Device, Tensor};
    use rand::{Rng, SeedableRng};

    use super::*;
    use crate::nn::Mlp;
    use crate::offpolicy::{OffPolicyCore, batch_tensors};
    use crate::sac::SacConfig;

    fn toy_demos(n: usize) -> Demonstrations {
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

    fn small_sac() -> SacConfig {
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

    #[test]
    fn a_sacfd_minibatch_has_the_configured_demonstration_share() {
        let cfg = SacFdConfig {
            sac: small_sac(),
            demo_share: 0.25,
            ..SacFdConfig::default()
        };
        let agent = SacFd::new(2, &[-1.0; 2], &[1.0; 2], cfg, &toy_demos(10)).unwrap();
        let core = agent.core();
        let s = core.schedule();
        assert_eq!((s.batch_size, s.replay_batch), (16, 12));
        // Replay rows are marked by an impossible state (5, 5); the demonstration rows are the demos'.
        let replay = Batch {
            len: 12,
            obs: vec![5.0; 24],
            action: vec![0.0; 24],
            reward: vec![0.0; 12],
            next_obs: vec![5.0; 24],
            terminated: vec![0.0; 12],
        };
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let b = core.mix(&replay, &mut rng).unwrap();
        assert_eq!(b.len, 16);
        let demo_rows = b.obs.chunks(2).filter(|r| r[0] != 5.0).count();
        assert_eq!(demo_rows, 4, "round(0.25 × 16) demonstration rows");
        assert!(b.obs[..24].iter().all(|&x| x == 5.0), "replay rows first");
        // Bad shares are errors naming the field.
        for share in [0.0, 1.0, 0.01, f64::NAN] {
            let cfg = SacFdConfig {
                sac: small_sac(),
                demo_share: share,
                ..SacFdConfig::default()
            };
            let e = SacFd::new(2, &[-1.0; 2], &[1.0; 2], cfg, &toy_demos(10))
                .err()
                .unwrap()
                .to_string();
            assert!(e.contains("demo_share"), "{share}: {e}");
        }
    }

    /// SACfD's host step (behaviour cloning on the host) against the reference on candle's autograd (the BC term as
    /// a candle tensor added to SAC's actor loss on candle's autograd): the same losses, step after step, with
    /// and without the Q-filter.
    #[test]
    fn the_host_sacfd_step_matches_the_candle_step() {
        for q_filter in [true, false] {
            let cfg = SacFdConfig {
                sac: small_sac(),
                q_filter,
                bc_weight: 2.0,
                ..SacFdConfig::default()
            };
            let mk = || SacFd::new(2, &[-1.0; 2], &[1.0; 2], cfg.clone(), &toy_demos(10)).unwrap();
            let (mut host, mut cand) = (mk(), mk());
            let mut data = ChaCha8Rng::seed_from_u64(8);
            let mut v = |n: usize| -> Vec<f32> {
                (0..n).map(|_| data.random_range(-1.0f32..1.0)).collect()
            };
            let replay = Batch {
                len: 12,
                obs: v(24),
                action: v(24),
                reward: v(12),
                next_obs: v(24),
                terminated: vec![0.0; 12],
            };
            let (mut rng_h, mut rng_c) =
                (ChaCha8Rng::seed_from_u64(1), ChaCha8Rng::seed_from_u64(1));
            let dev = Device::Cpu;
            for step in 0..3 {
                let h = host.core.gradient_step(&replay, &mut rng_h).unwrap();
                let core = &mut cand.core;
                let batch = core.mix(&replay, &mut rng_c).unwrap();
                let t = batch_tensors(&batch, &dev).unwrap();
                let (n, k) = (batch.len, core.cfg.demo_rows());
                let bc = core
                    .bc_term(
                        &t[0].narrow(0, n - k, k).unwrap(),
                        &t[1].narrow(0, n - k, k).unwrap(),
                    )
                    .unwrap();
                let c = core
                    .sac
                    .step_reference("SACfD", t, &mut rng_c, Some(("bc", bc)))
                    .unwrap();
                assert_eq!(h.len(), c.len());
                for ((name, a), (name_c, b)) in h.iter().zip(&c) {
                    assert_eq!(name, name_c);
                    assert!(
                        (a - b).abs() <= 1e-3 * (1.0 + b.abs()),
                        "q_filter {q_filter}, step {step}, {name}: host {a} vs candle {b}"
                    );
                }
            }
        }
    }

    #[test]
    fn the_bc_term_is_zero_where_the_q_filter_rejects() {
        let mk = |q_filter| {
            let cfg = SacFdConfig {
                sac: small_sac(),
                q_filter,
                bc_weight: 2.0,
                ..SacFdConfig::default()
            };
            SacFd::new(2, &[-1.0; 2], &[1.0; 2], cfg, &toy_demos(10)).unwrap()
        };
        let (on, off) = (mk(true), mk(false));
        let core = on.core();
        let dev = Device::Cpu;
        // For each state, the worse of two candidate actions under the (random) critics, and one worse than
        // the policy's own action: every row is rejected by the Q-filter.
        let mut obs = Vec::new();
        let mut act = Vec::new();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        while obs.len() < 2 * 8 {
            let s = [
                rng.random_range(-1.0f32..1.0),
                rng.random_range(-1.0f32..1.0),
            ];
            let a = [
                rng.random_range(-1.0f32..1.0),
                rng.random_range(-1.0f32..1.0),
            ];
            let st = Tensor::from_slice(&s, (1, 2), &dev).unwrap();
            let at = Tensor::from_slice(&a, (1, 2), &dev).unwrap();
            let pi = core.sac.mean_action(&st).unwrap().detach();
            let q = |t: &Tensor| {
                core.sac
                    .q_min_frozen(&st, t)
                    .unwrap()
                    .to_vec2::<f32>()
                    .unwrap()[0][0]
            };
            if q(&at) < q(&pi) {
                obs.extend(s);
                act.extend(a);
            }
        }
        let o = Tensor::from_slice(&obs, (8, 2), &dev).unwrap();
        let a = Tensor::from_slice(&act, (8, 2), &dev).unwrap();
        let filtered = on
            .core()
            .bc_term(&o, &a)
            .unwrap()
            .to_scalar::<f32>()
            .unwrap();
        assert_eq!(filtered, 0.0);
        // Without the filter the same rows are cloned (the two learners share their seed, so their nets).
        let plain = off
            .core()
            .bc_term(&o, &a)
            .unwrap()
            .to_scalar::<f32>()
            .unwrap();
        assert!(plain > 0.0, "{plain}");
    }

    fn toy_pairs(n: usize, expert: bool, rng: &mut ChaCha8Rng) -> Tensor {
        // Expert: a = s; random: a uniform on the box.
        let mut v = Vec::with_capacity(4 * n);
        for _ in 0..n {
            let s = [
                rng.random_range(-0.9f32..0.9),
                rng.random_range(-0.9f32..0.9),
            ];
            let a = if expert {
                s
            } else {
                [
                    rng.random_range(-1.0f32..1.0),
                    rng.random_range(-1.0f32..1.0),
                ]
            };
            v.extend(s);
            v.extend(a);
        }
        Tensor::from_vec(v, (n, 4), &Device::Cpu).unwrap()
    }

    fn held_out_accuracy(d: &Discriminator, rng: &mut ChaCha8Rng) -> f64 {
        let e = d
            .reward(&toy_pairs(500, true, rng))
            .unwrap()
            .flatten_all()
            .unwrap();
        let p = d
            .reward(&toy_pairs(500, false, rng))
            .unwrap()
            .flatten_all()
            .unwrap();
        let e = e.to_vec1::<f32>().unwrap();
        let p = p.to_vec1::<f32>().unwrap();
        (e.iter().filter(|&&x| x > 0.0).count() + p.iter().filter(|&&x| x < 0.0).count()) as f64
            / 1000.0
    }

    #[test]
    fn the_discriminators_separate_expert_from_random_pairs() {
        for kind in [Bottleneck::None, Bottleneck::Variational] {
            let mut rng = ChaCha8Rng::seed_from_u64(4);
            let cfg = DiscriminatorConfig {
                hidden: vec![32, 32],
                ..DiscriminatorConfig::default()
            };
            let mut d = Discriminator::new(4, cfg, kind, &mut rng, &Device::Cpu).unwrap();
            let before = held_out_accuracy(&d, &mut rng);
            // GAIL's gradient penalty (λ = 10) holds its slope near 1, so it separates more slowly than
            // VAIL's: 2000 steps of 64 + 64 rows (measured: 0.89 held-out after 2000, 0.99 for VAIL).
            for _ in 0..2000 {
                let e = toy_pairs(64, true, &mut rng);
                let p = toy_pairs(64, false, &mut rng);
                d.step(&e, &p, &mut rng).unwrap();
            }
            let after = held_out_accuracy(&d, &mut rng);
            assert!(
                after >= 0.85,
                "{kind:?}: held-out accuracy {before} → {after}"
            );
        }
    }

    #[test]
    fn the_gradient_penalty_uses_the_exact_input_gradient() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let net = Mlp::new(&[3, 8, 8, 1], &mut rng, &Device::Cpu).unwrap();
        let x = [0.3f32, -0.2, 0.7];
        let g = net
            .input_gradient(&Tensor::from_slice(&x, (1, 3), &Device::Cpu).unwrap())
            .unwrap()
            .to_vec2::<f32>()
            .unwrap();
        let f = |x: &[f32]| {
            let t = Tensor::from_slice(x, (1, 3), &Device::Cpu).unwrap();
            net.forward(&t).unwrap().to_vec2::<f32>().unwrap()[0][0] as f64
        };
        for i in 0..3 {
            let h = 1e-2f32;
            let (mut up, mut dn) = (x, x);
            up[i] += h;
            dn[i] -= h;
            let fd = (f(&up) - f(&dn)) / (2.0 * h as f64);
            assert!(
                (fd - g[0][i] as f64).abs() < 1e-3,
                "dim {i}: {fd} vs {}",
                g[0][i]
            );
        }
    }

    #[test]
    fn beta_rises_while_the_kl_exceeds_i_c_and_falls_back_to_zero_below_it() {
        let (lr, i_c) = (1e-5, 0.5);
        let mut beta = 0.0;
        let mut last = beta;
        for _ in 0..100 {
            beta = dual_step(beta, lr, 1.5, i_c);
            assert!(beta > last);
            last = beta;
        }
        assert!((beta - 100.0 * lr).abs() < 1e-12, "{beta}");
        for _ in 0..300 {
            beta = dual_step(beta, lr, 0.1, i_c);
            assert!(beta <= last);
            last = beta;
        }
        assert_eq!(beta, 0.0, "held at 0 once the constraint is slack");
        // The discriminator applies it to its own KL: a fresh encoder's KL is far above 0.5 at first.
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let cfg = DiscriminatorConfig {
            hidden: vec![16],
            beta_lr: 1e-2,
            ..DiscriminatorConfig::default()
        };
        let mut d =
            Discriminator::new(4, cfg, Bottleneck::Variational, &mut rng, &Device::Cpu).unwrap();
        let e = toy_pairs(32, true, &mut rng);
        let p = toy_pairs(32, false, &mut rng);
        let s = d.step(&e, &p, &mut rng).unwrap();
        assert_eq!(s.beta, dual_step(0.0, 1e-2, s.kl, 0.5));
        assert_eq!(s.beta > 0.0, s.kl > 0.5, "kl {}", s.kl);
    }
}
