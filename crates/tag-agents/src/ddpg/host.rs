//! DDPG's gradient step on the host (`crate::host`): critic, then actor against the updated critic, then
//! Polyak (fused into each Adam pass), with the gradients written out.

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
    critic_grads: NetGrads,
    a: Vec<f32>,
    y: Vec<f32>,
    g: Vec<f32>,
    tmp: BackwardBufs,
}

impl DdpgCore {
    /// One gradient step: critic on y = r + γ (1 − terminated) Q̄(s′, μ̄(s′)) with L_Q = mean (Q(s, a) − y)²,
    /// actor on L_μ = −mean Q(s, μ(s)) (eq. 23), then Polyak on both targets.
    pub(crate) fn step_host(&mut self, b: &Batch) -> Result<Losses> {
        let mut s = std::mem::take(&mut self.scratch);
        let out = self.step_host_in(&mut s, b);
        self.scratch = s;
        out
    }

    fn step_host_in(&mut self, s: &mut Scratch, b: &Batch) -> Result<Losses> {
        let clip = self.cfg.max_grad_norm;
        let critic = finite_value("DDPG", "critic", self.critic_grads(s, b)? as f64)?;
        // Each Adam step averages its target network toward the updated one in the same pass (nothing reads
        // either target again in this step).
        let tau = self.cfg.tau;
        let grads = s.critic_grads.slices_mut().collect();
        (self.opt_critic).step_clipped_polyak(grads, clip, &self.critic_target.vars(), tau)?;

        let actor = finite_value("DDPG", "actor", self.actor_grads(s, b)? as f64)?;
        let grads = s.actor_grads.slices_mut().collect();
        (self.opt_actor).step_clipped_polyak(grads, clip, &self.actor_target.vars(), tau)?;
        Ok(vec![("critic", critic), ("actor", actor)])
    }

    /// L_Q, its gradient to the critic's parameters into `s.critic_grads`.
    pub(super) fn critic_grads(&self, s: &mut Scratch, b: &Batch) -> Result<f32> {
        let n = b.len;
        let o = b.obs.len() / n;
        let m = b.action.len() / n;
        let (actor_target, critic_target) = (self.actor_target.host()?, self.critic_target.host()?);
        let critic = self.critic.host()?;

        // The target (no gradient): μ̄(s′) = tanh of the target actor's output.
        s.actor_acts.input_mut(n, o).copy_from_slice(&b.next_obs);
        actor_target.forward(&mut s.actor_acts);
        s.a.clear();
        s.a.extend(s.actor_acts.output().iter().map(|z| z.tanh()));
        concat_rows(s.critic_acts.input_mut(n, o + m), &b.next_obs, o, &s.a, m);
        critic_target.forward(&mut s.critic_acts);
        let gamma = self.cfg.gamma as f32;
        s.y.clear();
        s.y.extend(
            s.critic_acts
                .output()
                .iter()
                .enumerate()
                .map(|(i, &q)| b.reward[i] + q * (1.0 - b.terminated[i]) * gamma),
        );

        // ∂L_Q/∂Q(s_i, a_i) = 2 (Q − y_i) / n.
        concat_rows(s.critic_acts.input_mut(n, o + m), &b.obs, o, &b.action, m);
        critic.forward(&mut s.critic_acts);
        let inv_n = 1.0 / n as f32;
        let mut sq = 0.0f32;
        s.g.clear();
        for (&q, &y) in s.critic_acts.output().iter().zip(&s.y) {
            let d = q - y;
            sq += d * d;
            s.g.push(2.0 * d * inv_n);
        }
        critic.backward(
            &s.critic_acts,
            &mut s.g,
            &mut s.tmp,
            Some(&mut s.critic_grads),
            None,
        );
        Ok(sq * inv_n)
    }

    /// L_μ against the critic as it is now, its gradient to the actor's parameters into `s.actor_grads`:
    /// ∂L/∂Q = −1/n, back through the critic to its action columns, then through tanh (1 − a²).
    pub(super) fn actor_grads(&self, s: &mut Scratch, b: &Batch) -> Result<f32> {
        let n = b.len;
        let o = b.obs.len() / n;
        let m = b.action.len() / n;
        let (actor, critic) = (self.actor.host()?, self.critic.host()?);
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
    use crate::ddpg::{Ddpg, DdpgConfig};
    use crate::offpolicy::batch_tensors;
    use crate::testing::{assert_close, assert_grads_close};

    /// The host step's critic and actor gradients equal candle's autograd on DDPG's losses built from candle
    /// ops, from the same parameters, at two sizes.
    #[test]
    fn host_gradients_equal_candle_autograd() {
        let dev = Device::Cpu;
        for (o, m, hidden, rows) in [(4, 2, 64, 64), (17, 6, 256, 32)] {
            let cfg = DdpgConfig {
                hidden: vec![hidden, hidden],
                ..DdpgConfig::default()
            };
            let d = Ddpg::new(o, &vec![-1.0; m], &vec![1.0; m], cfg).unwrap();
            let core = &d.core;
            let mut rng = ChaCha8Rng::seed_from_u64(4);
            let b = Batch::random(rows, o, m, 3, &mut rng);
            let [obs, act, rew, next, term] = batch_tensors(&b, &dev).unwrap();

            // candle's graph of the same losses.
            let critic_loss = core
                .critic_loss(&[obs.clone(), act, rew, next, term])
                .unwrap();
            let critic_store = critic_loss.backward().unwrap();
            let actor_loss = core.actor_loss(&obs).unwrap();
            let actor_store = actor_loss.backward().unwrap();

            let mut s = Scratch::default();
            let critic = core.critic_grads(&mut s, &b).unwrap();
            let actor = core.actor_grads(&mut s, &b).unwrap();
            let scalar = |t: &Tensor| t.to_scalar::<f32>().unwrap();
            assert_close(&[critic], &[scalar(&critic_loss)], "critic loss");
            assert_close(&[actor], &[scalar(&actor_loss)], "actor loss");
            let critic_grads = s.critic_grads.slices();
            assert_grads_close(
                core.critic.vars(),
                critic_grads,
                &critic_store,
                "critic grad",
            );
            assert_grads_close(
                core.actor.vars(),
                s.actor_grads.slices(),
                &actor_store,
                "actor grad",
            );
        }
    }
}
