//! DDPG's losses on candle's autograd over candle's own ops: the reference that the host step (`host.rs`) is
//! tested against. Test code only.

use candle_core::Tensor;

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
    /// The critic's loss mean (Q(s, a) − y)², y = r + γ (1 − terminated) Q̄(s', μ̄(s')) with no gradient to y.
    pub(crate) fn critic_loss(&self, [obs, act, rew, next, term]: &[Tensor; 5]) -> Result<Tensor> {
        let q_next = q(
            &self.critic_target,
            next,
            &mu(&self.actor_target, next, true)?,
            true,
        )?;
        let not_done = term.affine(-1.0, 1.0)?;
        let y = (rew + (q_next * not_done)?.affine(self.cfg.gamma, 0.0)?)?.detach();
        Ok((q(&self.critic, obs, act, false)? - y)?.sqr()?.mean_all()?)
    }

    /// The actor's loss −mean Q(s, μ(s)) (eq. 23), the critic frozen.
    pub(crate) fn actor_loss(&self, obs: &Tensor) -> Result<Tensor> {
        let mu = mu(&self.actor, obs, false)?;
        Ok((q(&self.critic, obs, &mu, true)?.mean_all()? * -1.0)?)
    }
}
