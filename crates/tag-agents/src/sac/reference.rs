//! SAC's losses on candle's autograd over candle's own ops: the reference that the host step (`host.rs`) is
//! tested against, in the host step's order and with its random draws. Test code only.

use candle_core::Tensor;
use rand_chacha::ChaCha8Rng;

use super::SacCore;
use crate::agent::Losses;
use crate::error::Result;
use crate::nn::Mlp;
use crate::offpolicy::finite_loss;

impl SacCore {
    /// The deterministic action tanh(μ(s)) for a batch of states, with the gradient to the actor's
    /// parameters (SACfD's behaviour-cloning term).
    pub(crate) fn mean_action(&self, obs: &Tensor) -> Result<Tensor> {
        Ok(self.actor_heads(obs, false)?.0.tanh()?)
    }

    fn q(net: &Mlp, obs: &Tensor, act: &Tensor) -> Result<Tensor> {
        net.forward(&Tensor::cat(&[obs, act], 1)?)
    }

    /// The critics' loss L_Q = ½ Σ_j mean (Q_j(s, a) − y)² on candle's graph, with
    /// y = r + γ (1 − terminated) (min_j Q̄_j(s', a') − α log π(a'|s')), a' ~ π(·|s') (no gradient to y).
    pub(super) fn critic_loss(
        &self,
        [obs, act, rew, next_obs, term]: &[Tensor; 5],
        rng: &mut ChaCha8Rng,
    ) -> Result<Tensor> {
        let alpha = self.log_alpha.as_tensor().exp()?.detach();
        let (a_next, logp_next) = self.sample_squashed(next_obs, true, rng)?;
        let q_next = Self::q_frozen(&self.q1_target, next_obs, &a_next)?
            .minimum(&Self::q_frozen(&self.q2_target, next_obs, &a_next)?)?;
        let soft = (q_next - logp_next.broadcast_mul(&alpha)?)?;
        let not_done = term.affine(-1.0, 1.0)?;
        let y = (rew + (soft * not_done)?.affine(self.cfg.gamma, 0.0)?)?.detach();
        let l1 = (Self::q(&self.q1, obs, act)? - &y)?.sqr()?.mean_all()?;
        let l2 = (Self::q(&self.q2, obs, act)? - &y)?.sqr()?.mean_all()?;
        Ok(((l1 + l2)? * 0.5)?)
    }

    /// The actor's loss L_π = mean(α log π(ã|s) − min_j Q_j(s, ã)) on candle's graph (the critics enter
    /// frozen: only ∂Q/∂a is needed), and log π(ã|s).
    pub(super) fn actor_loss(
        &self,
        obs: &Tensor,
        alpha: &Tensor,
        rng: &mut ChaCha8Rng,
    ) -> Result<(Tensor, Tensor)> {
        let (a_new, logp) = self.sample_squashed(obs, false, rng)?;
        let q_new = self.q_min_frozen(obs, &a_new)?;
        Ok(((logp.broadcast_mul(alpha)? - q_new)?.mean_all()?, logp))
    }

    /// The gradient step on candle's autograd: critics (`critic_loss`), then the actor against the updated
    /// critics (`actor_loss` plus `actor_extra`), then the temperature L_α = −mean(log α · (log π(ã|s) + H̄)),
    /// then Polyak: Q̄_j ← (1 − τ) Q̄_j + τ Q_j.
    pub(crate) fn step_reference(
        &mut self,
        name: &'static str,
        t: [Tensor; 5],
        rng: &mut ChaCha8Rng,
        actor_extra: Option<(&'static str, Tensor)>,
    ) -> Result<Losses> {
        let alpha = self.log_alpha.as_tensor().exp()?.detach();
        let critic_loss = self.critic_loss(&t, rng)?;
        let critic = finite_loss(name, "critic", &critic_loss)?;
        self.opt_critic
            .minimize(&critic_loss, self.cfg.max_grad_norm)?;

        let (mut actor_loss, logp) = self.actor_loss(&t[0], &alpha, rng)?;
        let mut extra = None;
        if let Some((extra_name, t)) = actor_extra {
            extra = Some((extra_name, finite_loss(name, extra_name, &t)?));
            actor_loss = (actor_loss + t)?;
        }
        let actor = finite_loss(name, "actor", &actor_loss)?;
        self.opt_actor
            .minimize(&actor_loss, self.cfg.max_grad_norm)?;

        let gap = logp.detach().affine(1.0, self.target_entropy)?;
        let alpha_loss = (gap.broadcast_mul(self.log_alpha.as_tensor())?.mean_all()? * -1.0)?;
        let alpha_l = finite_loss(name, "alpha", &alpha_loss)?;
        if self.cfg.fixed_alpha.is_none() {
            self.opt_alpha
                .minimize(&alpha_loss, self.cfg.max_grad_norm)?;
        }

        self.q1_target.polyak_from(&self.q1, self.cfg.tau)?;
        self.q2_target.polyak_from(&self.q2, self.cfg.tau)?;
        let mut losses = vec![
            ("critic", critic),
            ("actor", actor),
            ("alpha_loss", alpha_l),
            ("alpha", self.alpha()?),
        ];
        losses.extend(extra);
        Ok(losses)
    }
}
