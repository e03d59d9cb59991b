//! DDPG's and TD3's gradient step on the host (`crate::host`): critics, then (TD3: every `policy_delay`-th
//! step) the actor against the updated Q₁, with Polyak fused into each Adam pass, the gradients written out.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::DdpgCore;
use crate::agent::Losses;
use crate::buffer::Batch;
use crate::error::Result;
use crate::host::{Acts, BackwardBufs, NetGrads, concat_rows};
use crate::offpolicy::finite_value;

/// The host step's buffers, reused from one step to the next.
#[derive(Debug, Default)]
pub(crate) struct Scratch {
    actor_acts: Acts,
    critic_acts: Acts,
    actor_grads: NetGrads,
    /// One per critic.
    critic_grads: Vec<NetGrads>,
    a: Vec<f32>,
    y: Vec<f32>,
    g: Vec<f32>,
    tmp: BackwardBufs,
}

impl DdpgCore {
    /// One gradient step: the critics on y = r + γ (1 − terminated) min_j Q̄_j(s′, ã′) with
    /// L_Q = Σ_j mean (Q_j(s, a) − y)², then the actor on L_μ = −mean Q₁(s, μ(s)) (eq. 23) and Polyak on every
    /// target: on every step for DDPG, on every `policy_delay`-th for TD3 (whose other steps report the actor's
    /// last loss).
    pub(crate) fn step_host(&mut self, b: &Batch, rng: &mut ChaCha8Rng) -> Result<Losses> {
        let mut s = std::mem::take(&mut self.scratch);
        let out = self.step_host_in(&mut s, b, rng);
        self.scratch = s;
        out
    }

    fn step_host_in(&mut self, s: &mut Scratch, b: &Batch, rng: &mut ChaCha8Rng) -> Result<Losses> {
        let (clip, tau, name) = (self.cfg.max_grad_norm, self.cfg.tau, self.name);
        let critic = finite_value(name, "critic", self.critic_grads(s, b, rng)? as f64)?;
        // Stable-Baselines3's count: the n-th gradient step (from 1) updates the actor when n % delay = 0.
        let delay = self.td3.map_or(1, |t| t.policy_delay) as u64;
        let grads = s
            .critic_grads
            .iter_mut()
            .flat_map(NetGrads::slices_mut)
            .collect();
        if !(self.opt_critic.steps() + 1).is_multiple_of(delay) {
            self.opt_critic.step_clipped(grads, clip)?;
            return Ok(vec![("critic", critic), ("actor", self.last_actor)]);
        }
        // Each Adam step averages its target networks toward the updated ones in the same pass (nothing reads
        // a target again in this step).
        let targets: Vec<_> = self.critic_targets.iter().flat_map(|t| t.vars()).collect();
        (self.opt_critic).step_clipped_polyak(grads, clip, &targets, tau)?;

        self.last_actor = finite_value(name, "actor", self.actor_grads(s, b)? as f64)?;
        let grads = s.actor_grads.slices_mut().collect();
        (self.opt_actor).step_clipped_polyak(grads, clip, &self.actor_target.vars(), tau)?;
        Ok(vec![("critic", critic), ("actor", self.last_actor)])
    }

    /// L_Q, its gradient to each critic's parameters into `s.critic_grads`. The target action is μ̄(s′) =
    /// tanh of the target actor's output; TD3 adds clip(σ̃ ε, −c, c), ε ~ N(0, 1) one `f32` draw per component
    /// row by row, and clips the sum to [−1, 1].
    pub(super) fn critic_grads(
        &self,
        s: &mut Scratch,
        b: &Batch,
        rng: &mut ChaCha8Rng,
    ) -> Result<f32> {
        let n = b.len;
        let o = b.obs.len() / n;
        let m = b.action.len() / n;

        // The target (no gradient).
        let actor_target = self.actor_target.host()?;
        s.actor_acts.input_mut(n, o).copy_from_slice(&b.next_obs);
        actor_target.forward(&mut s.actor_acts);
        s.a.clear();
        s.a.extend(s.actor_acts.output().iter().map(|z| z.tanh()));
        if let Some(t) = self.td3 {
            for a in &mut s.a {
                let e = rng.sample::<f32, _>(StandardNormal) * t.target_noise;
                *a = (*a + e.clamp(-t.noise_clip, t.noise_clip)).clamp(-1.0, 1.0);
            }
        }
        concat_rows(s.critic_acts.input_mut(n, o + m), &b.next_obs, o, &s.a, m);
        s.y.clear();
        for target in &self.critic_targets {
            target.host()?.forward(&mut s.critic_acts);
            let q = s.critic_acts.output();
            if s.y.is_empty() {
                s.y.extend_from_slice(q);
            } else {
                s.y.iter_mut().zip(q).for_each(|(y, &q)| *y = y.min(q));
            }
        }
        let gamma = self.cfg.gamma as f32;
        for (i, y) in s.y.iter_mut().enumerate() {
            *y = b.reward[i] + *y * (1.0 - b.terminated[i]) * gamma;
        }

        // ∂L_Q/∂Q_j(s_i, a_i) = 2 (Q_j − y_i) / n.
        concat_rows(s.critic_acts.input_mut(n, o + m), &b.obs, o, &b.action, m);
        s.critic_grads
            .resize_with(self.critics.len(), NetGrads::default);
        let inv_n = 1.0 / n as f32;
        let mut loss = 0.0f32;
        for (critic, grads) in self.critics.iter().zip(&mut s.critic_grads) {
            let critic = critic.host()?;
            critic.forward(&mut s.critic_acts);
            let mut sq = 0.0f32;
            s.g.clear();
            for (&q, &y) in s.critic_acts.output().iter().zip(&s.y) {
                let d = q - y;
                sq += d * d;
                s.g.push(2.0 * d * inv_n);
            }
            critic.backward(&s.critic_acts, &mut s.g, &mut s.tmp, Some(grads), None);
            loss += sq * inv_n;
        }
        Ok(loss)
    }

    /// L_μ against Q₁ as it is now, its gradient to the actor's parameters into `s.actor_grads`:
    /// ∂L/∂Q = −1/n, back through the critic to its action columns, then through tanh (1 − a²).
    pub(super) fn actor_grads(&self, s: &mut Scratch, b: &Batch) -> Result<f32> {
        let n = b.len;
        let o = b.obs.len() / n;
        let m = b.action.len() / n;
        let (actor, critic) = (self.actor.host()?, self.critics[0].host()?);
        s.actor_acts.input_mut(n, o).copy_from_slice(&b.obs);
        actor.forward(&mut s.actor_acts);
        s.a.clear();
        s.a.extend(s.actor_acts.output().iter().map(|z| z.tanh()));
        concat_rows(s.critic_acts.input_mut(n, o + m), &b.obs, o, &s.a, m);
        critic.forward(&mut s.critic_acts);
        let inv_n = 1.0 / n as f32;
        let loss = -s.critic_acts.output().iter().sum::<f32>() * inv_n;

        s.g.clear();
        s.g.resize(n, -inv_n);
        critic.backward(&s.critic_acts, &mut s.g, &mut s.tmp, None, Some(o..o + m));
        let mut g_z = std::mem::take(&mut s.y);
        g_z.clear();
        for (row, a) in s.g.chunks_exact(m).zip(s.a.chunks_exact(m)) {
            g_z.extend(row.iter().zip(a).map(|(&d, &a)| d * (1.0 - a * a)));
        }
        actor.backward(
            &s.actor_acts,
            &mut g_z,
            &mut s.tmp,
            Some(&mut s.actor_grads),
            None,
        );
        s.y = g_z;
        Ok(loss)
    }
}

#[cfg(test)]
mod tests {
    use candle_core::{Device, Tensor};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::ddpg::{Ddpg, DdpgConfig, Td3Changes};
    use crate::offpolicy::batch_tensors;
    use crate::testing::{assert_close, assert_grads_close};

    /// TD3's core at its defaults (`Td3Config::default()`'s d, σ̃ and c), built as `Td3::new` builds it.
    fn td3(o: usize, m: usize, cfg: DdpgConfig) -> DdpgCore {
        let changes = Td3Changes {
            policy_delay: 2,
            target_noise: 0.2,
            noise_clip: 0.5,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        DdpgCore::new("TD3", o, m, cfg, Some(changes), &mut rng, &Device::Cpu).unwrap()
    }

    /// The host step's critic and actor gradients equal candle's autograd on DDPG's and TD3's losses built from
    /// candle ops (`reference.rs`, with the same draws), from the same parameters, at two sizes.
    #[test]
    fn host_gradients_equal_candle_autograd() {
        let dev = Device::Cpu;
        for (o, m, hidden, rows) in [(4, 2, 64, 64), (17, 6, 256, 32)] {
            let cfg = DdpgConfig {
                hidden: vec![hidden, hidden],
                ..DdpgConfig::default()
            };
            let (low, high) = (vec![-1.0; m], vec![1.0; m]);
            let ddpg = Ddpg::new(o, &low, &high, cfg.clone()).unwrap();
            let td3 = td3(o, m, cfg);
            for core in [&ddpg.core, &td3] {
                let mut rng = ChaCha8Rng::seed_from_u64(4);
                let b = Batch::random(rows, o, m, 3, &mut rng);
                let [obs, act, rew, next, term] = batch_tensors(&b, &dev).unwrap();

                // candle's graph of the same losses.
                let t = [obs.clone(), act, rew, next, term];
                let critic_loss = core.critic_loss(&t, &mut rng.clone()).unwrap();
                let critic_store = critic_loss.backward().unwrap();
                let actor_loss = core.actor_loss(&obs).unwrap();
                let actor_store = actor_loss.backward().unwrap();

                let mut s = Scratch::default();
                let critic = core.critic_grads(&mut s, &b, &mut rng.clone()).unwrap();
                let actor = core.actor_grads(&mut s, &b).unwrap();
                let scalar = |t: &Tensor| t.to_scalar::<f32>().unwrap();
                assert_close(&[critic], &[scalar(&critic_loss)], "critic loss");
                assert_close(&[actor], &[scalar(&actor_loss)], "actor loss");
                let critic_vars = core.critics.iter().flat_map(|c| c.vars());
                let critic_grads = s.critic_grads.iter().flat_map(|g| g.slices());
                assert_grads_close(critic_vars, critic_grads, &critic_store, "critic grad");
                assert_grads_close(
                    core.actor.vars(),
                    s.actor_grads.slices(),
                    &actor_store,
                    "actor grad",
                );
            }
        }
    }

    /// TD3 updates its actor and its targets on every second step only; DDPG on every step.
    #[test]
    fn td3_delays_the_actor_and_the_targets() {
        let (o, m) = (3, 2);
        let (low, high) = (vec![-1.0; m], vec![1.0; m]);
        let cfg = DdpgConfig {
            hidden: vec![16, 16],
            ..DdpgConfig::default()
        };
        let mut ddpg = Ddpg::new(o, &low, &high, cfg.clone()).unwrap();
        let mut td3 = td3(o, m, cfg);
        let bits = |net: &crate::nn::Mlp| -> Vec<u32> {
            (net.vars().iter())
                .flat_map(|v| v.flatten_all().unwrap().to_vec1::<f32>().unwrap())
                .map(f32::to_bits)
                .collect()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for step in 1..=4u64 {
            let b = Batch::random(8, o, m, 3, &mut rng);
            for (core, delay) in [(&mut ddpg.core, 1), (&mut td3, 2)] {
                let before = (bits(&core.actor), bits(&core.actor_target));
                let targets: Vec<_> = core.critic_targets.iter().map(bits).collect();
                core.step_host(&b, &mut rng).unwrap();
                let moved = step % delay == 0;
                assert_eq!(bits(&core.actor) != before.0, moved, "step {step}: actor");
                assert_eq!(
                    bits(&core.actor_target) != before.1,
                    moved,
                    "step {step}: μ̄"
                );
                for (t, was) in core.critic_targets.iter().zip(&targets) {
                    assert_eq!(&bits(t) != was, moved, "step {step}: Q̄");
                }
            }
        }
    }
}
