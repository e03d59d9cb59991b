//! The policy-gradient losses on candle's autograd over candle's own ops: the reference that the host step
//! (`host.rs`) is tested against. Test code only.

use candle_core::{D, Tensor};

use super::GaussianActorCritic;
use crate::error::Result;

impl GaussianActorCritic {
    /// V(s) for a batch, shape `[n]`.
    pub(crate) fn v(&self, obs: &Tensor) -> Result<Tensor> {
        Ok(self.value.forward(obs)?.squeeze(1)?)
    }

    /// log π_θ(a|s) of a batch of [−1, 1] actions, shape `[n]`:
    /// Σ_i [−½ ((a_i − μ_i)/σ_i)² − log σ_i − ½ log 2π].
    pub(crate) fn log_prob(&self, obs: &Tensor, act: &Tensor) -> Result<Tensor> {
        let mu = self.mean.forward(obs)?;
        let log_std = self.log_std.as_tensor();
        let z = (act - mu)?.broadcast_div(&log_std.exp()?)?;
        let half_log_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln();
        Ok((z.sqr()? * -0.5)?
            .broadcast_sub(log_std)?
            .affine(1.0, -half_log_2pi)?
            .sum(D::Minus1)?)
    }

    /// mean(V(s) − R)² over `obs`, `ret`.
    pub(crate) fn value_loss(&self, obs: &Tensor, ret: &Tensor) -> Result<Tensor> {
        Ok((self.v(obs)? - ret)?.sqr()?.mean_all()?)
    }
}
