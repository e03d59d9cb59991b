//! DDPG's and TD3's losses on candle's autograd over candle's own ops: the reference that the host step
//! (`host.rs`) is tested against, with its random draws in its order. Test code only.

use candle_core::Tensor;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::DdpgCore;
use crate::error::Result;
use crate::nn::Mlp;

/// μ(s) = tanh of the actor's output; `frozen`: no gradient to its parameters.
fn mu(net: &Mlp, obs: &Tensor, frozen: bool) -> Result<Tensor> {
    let z = if frozen {
        net.forward_frozen(obs)?
    } else {
        net.forward(obs)?
    };
    Ok(z.tanh()?)
}

/// Q(s, a); `frozen`: no gradient to the critic's parameters (only ∂Q/∂a is used).
fn q(net: &Mlp, obs: &Tensor, act: &Tensor, frozen: bool) -> Result<Tensor> {
    let x = Tensor::cat(&[obs, act], 1)?;
    if frozen {
        net.forward_frozen(&x)
    } else {
        net.forward(&x)
    }
}

impl DdpgCore {
    /// The critics' loss Σ_j mean (Q_j(s, a) − y)², y = r + γ (1 − terminated) min_j Q̄_j(s', ã') with no gradient
    /// to y; ã' = μ̄(s'), plus TD3's clipped noise and clip to [−1, 1].
    pub(crate) fn critic_loss(
        &self,
        [obs, act, rew, next, term]: &[Tensor; 5],
        rng: &mut ChaCha8Rng,
    ) -> Result<Tensor> {
        let mut a_next = mu(&self.actor_target, next, true)?;
        if let Some(t) = self.td3 {
            let e: Vec<f32> = (0..a_next.elem_count())
                .map(|_| rng.sample::<f32, _>(StandardNormal))
                .collect();
            let e = Tensor::from_vec(e, a_next.shape(), a_next.device())?
                .affine(t.target_noise as f64, 0.0)?
                .clamp(-t.noise_clip, t.noise_clip)?;
            a_next = (a_next + e)?.clamp(-1f32, 1f32)?;
        }
        let mut q_next = q(&self.critic_targets[0], next, &a_next, true)?;
        for target in &self.critic_targets[1..] {
            q_next = q_next.minimum(&q(target, next, &a_next, true)?)?;
        }
        let not_done = term.affine(-1.0, 1.0)?;
        let y = (rew + (q_next * not_done)?.affine(self.cfg.gamma, 0.0)?)?.detach();
        let mut loss = Tensor::new(0f32, obs.device())?;
        for critic in &self.critics {
            loss = (loss + (q(critic, obs, act, false)? - &y)?.sqr()?.mean_all()?)?;
        }
        Ok(loss)
    }

    /// The actor's loss −mean Q₁(s, μ(s)) (eq. 23), the critic frozen.
    pub(crate) fn actor_loss(&self, obs: &Tensor) -> Result<Tensor> {
        let mu = mu(&self.actor, obs, false)?;
        Ok((q(&self.critics[0], obs, &mu, true)?.mean_all()? * -1.0)?)
    }
}
