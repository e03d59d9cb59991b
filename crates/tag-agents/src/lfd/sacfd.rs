//! SAC from demonstrations (DQfD, Hester et al. 2018; Nair et al. 2018): a permanent demonstration buffer,
//! minibatches with a fixed share of demonstration transitions, and a behaviour-cloning term on the actor gated
//! by the Q-filter.

impl crate::CheckedConfig for SacFdConfig {
    fn validate(&self) -> Result<()> {
        SacFdConfig::validate(self)
    }
}

use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tag_envs::Demonstrations;

use super::{DemoBuffer, append, bad};
use crate::agent::Losses;
use crate::buffer::Batch;
use crate::error::{Result, check_spaces};
use crate::offpolicy::{Acting, OffPolicy, OffPolicyCore, Schedule};
use crate::sac::{SacConfig, SacCore};
use crate::state::Parts;

#[cfg(test)]
mod reference;

/// SACfD's hyperparameters: SAC's, and the demonstration share and behaviour-cloning weight.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SacFdConfig {
    /// SAC underneath.
    #[serde(flatten)]
    pub sac: SacConfig,
    /// Share of each minibatch drawn from the demonstrations (Nair et al.: 128 of 1024 = 0.125).
    pub demo_share: f64,
    /// λ_BC, the weight of the behaviour-cloning term mean_i 1{Q-filter} ‖π(s_i) − a_i‖² over the
    /// demonstration rows of the minibatch, added to SAC's actor loss.
    pub bc_weight: f64,
    /// Nair et al.'s Q-filter: clone a demonstration action only where Q(s, a_demo) > Q(s, π(s)).
    pub q_filter: bool,
}

impl Default for SacFdConfig {
    fn default() -> Self {
        Self {
            sac: SacConfig::default(),
            demo_share: 0.125,
            bc_weight: 1.0,
            q_filter: true,
        }
    }
}

impl SacFdConfig {
    fn validate(&self) -> Result<()> {
        self.sac.validate()?;
        if !(self.demo_share > 0.0 && self.demo_share < 1.0) {
            return Err(bad(
                "demo_share",
                self.demo_share,
                "the demonstration share of a minibatch must lie in (0, 1)",
            ));
        }
        let n_demo = self.demo_rows();
        if n_demo == 0 || n_demo >= self.sac.batch_size {
            return Err(bad(
                "demo_share",
                self.demo_share,
                "demo_share × batch_size must round to at least 1 and leave at least 1 replay row",
            ));
        }
        if !(self.bc_weight.is_finite() && self.bc_weight >= 0.0) {
            return Err(bad(
                "bc_weight",
                self.bc_weight,
                "the behaviour-cloning weight must be finite and >= 0",
            ));
        }
        Ok(())
    }

    /// Demonstration rows per minibatch: round(demo_share × batch_size).
    pub fn demo_rows(&self) -> usize {
        (self.demo_share * self.sac.batch_size as f64).round() as usize
    }
}

/// SACfD inside the off-policy shell.
pub type SacFd = OffPolicy<SacFdCore>;

/// SACfD's SAC, demonstrations and minibatch mix.
pub struct SacFdCore {
    pub(super) cfg: SacFdConfig,
    pub(super) sac: SacCore,
    pub(super) demos: DemoBuffer,
}

impl SacFd {
    /// SACfD for `obs_dim`-D observations, the action box [`low`, `high`] and the demonstrations `demos`.
    pub fn new(
        obs_dim: usize,
        low: &[f64],
        high: &[f64],
        cfg: SacFdConfig,
        demos: &Demonstrations,
    ) -> Result<Self> {
        cfg.validate()?;
        let act_dim = check_spaces("SACfD", obs_dim, low, high)?;
        let demos = DemoBuffer::new(demos, obs_dim, low, high)?;
        let (seed, capacity) = (cfg.sac.seed, cfg.sac.buffer_capacity);
        OffPolicy::build(obs_dim, low, high, seed, capacity, |rng, dev| {
            Ok(SacFdCore {
                sac: SacCore::new(obs_dim, act_dim, cfg.sac.clone(), rng, dev)?,
                cfg,
                demos,
            })
        })
    }
}

impl SacFdCore {
    /// The minibatch of a gradient step: the replay rows, then `demo_rows` demonstration rows.
    pub fn mix(&self, replay: &Batch, rng: &mut ChaCha8Rng) -> Result<Batch> {
        let mut b = replay.clone();
        append(&mut b, &self.demos.sample(self.cfg.demo_rows(), rng)?);
        Ok(b)
    }
}

impl OffPolicyCore for SacFdCore {
    type Config = SacFdConfig;

    fn name(&self) -> &'static str {
        "SACfD"
    }

    fn config(&self) -> &SacFdConfig {
        &self.cfg
    }

    fn schedule(&self) -> Schedule {
        Schedule {
            replay_batch: self.cfg.sac.batch_size - self.cfg.demo_rows(),
            ..self.sac.schedule()
        }
    }

    fn acting(&self) -> &dyn Acting {
        &self.sac
    }

    /// SAC's host step on the mixed minibatch with the behaviour-cloning term added to the actor's loss
    /// (`SacCore::bc_term`, the host form of the candle reference `SacFdCore::bc_term` in the tests). The term
    /// reads the critics at the start of the step (before SAC's critic update) for its Q-filter; its gradient
    /// reaches the actor through SAC's actor step.
    fn gradient_step(&mut self, replay: &Batch, rng: &mut ChaCha8Rng) -> Result<Losses> {
        let batch = self.mix(replay, rng)?;
        let from = batch.len - self.cfg.demo_rows();
        let bc = self
            .sac
            .bc_term(&batch, from, self.cfg.bc_weight, self.cfg.q_filter)?;
        self.sac.step_host_with("SACfD", &batch, rng, Some(bc))
    }

    fn parts(&mut self) -> Parts<'_> {
        self.sac.parts()
    }

    fn extra_state(&self) -> serde_json::Value {
        serde_json::json!({ "demo_fingerprint": self.demos.fingerprint.to_string() })
    }

    fn load_extra_state(&mut self, v: &serde_json::Value) -> Result<()> {
        self.demos.check_fingerprint(v)
    }
}

// ---------------------------------------------------------------------------------------------------------
// The adversarial baselines: GAIL-SAC and VAIL-SAC.

#[cfg(test)]
mod tests {
    use candle_core::{Device, Tensor};
    use rand::{Rng, SeedableRng};

    use super::*;
    use crate::lfd::tests::{small_sac, toy_demos};
    use crate::lfd::*;

    use crate::offpolicy::{OffPolicyCore, batch_tensors};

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
}
