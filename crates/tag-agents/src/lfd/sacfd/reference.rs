//! SACfD's behaviour-cloning term on candle's autograd over candle's own ops: the reference that its host form
//! (`SacCore::bc_term`, in SAC's host step) is tested against, with SAC's own reference (`sac/reference.rs`) for
//! the rest of the step. Test code only.

use candle_core::Tensor;

use super::SacFdCore;
use crate::error::Result;

impl SacFdCore {
    /// The behaviour-cloning term on the demonstration rows `obs`, `act` (the last rows of a minibatch):
    /// λ_BC · mean_i m_i ‖π(s_i) − a_i‖², m_i = 1{Q(s_i, a_i) > Q(s_i, π(s_i))} under the Q-filter, else 1;
    /// π(s) = tanh(μ(s)), the actor's deterministic action. The reference of the host form `SacCore::bc_term`.
    pub(crate) fn bc_term(&self, obs: &Tensor, act: &Tensor) -> Result<Tensor> {
        let pi = self.sac.mean_action(obs)?;
        let sq = (&pi - act)?.sqr()?.sum_keepdim(candle_core::D::Minus1)?;
        let masked = if self.cfg.q_filter {
            let q_demo = self.sac.q_min_frozen(obs, act)?;
            let q_pi = self.sac.q_min_frozen(obs, &pi.detach())?;
            let mask = q_demo
                .gt(&q_pi)?
                .to_dtype(candle_core::DType::F32)?
                .detach();
            (sq * mask)?
        } else {
            sq
        };
        Ok((masked.mean_all()? * self.cfg.bc_weight)?)
    }
}
