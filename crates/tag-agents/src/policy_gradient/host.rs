//! The policy-gradient learners' updates on the host (`crate::host`): V(s) for GAE, log π_θ(a|s) of the
//! diagonal Gaussian, and one Adam step of the policy or of V with the gradients written out. VPG and PPO
//! build their losses' ∂L/∂log π from these; the candle methods of [`GaussianActorCritic`] stay as the
//! reference the tests compare against.
//!
//! With z = (a − μ)/σ and log π = Σ_i [−½ z_i² − log σ_i − ½ log 2π]:
//! ∂log π/∂μ_i = z_i/σ_i and ∂log π/∂log σ_i = z_i² − 1.

use super::GaussianActorCritic;
use crate::error::Result;
use crate::host::{Acts, BackwardBufs, NetGrads};
use crate::offpolicy::finite_value;

/// The host path's buffers, reused from one update to the next.
#[derive(Debug, Default)]
pub(crate) struct Scratch {
    mean_acts: Acts,
    value_acts: Acts,
    mean_grads: NetGrads,
    value_grads: NetGrads,
    /// σ of the last [`GaussianActorCritic::log_prob_host`].
    std: Vec<f32>,
    /// z = (a − μ)/σ of the last [`GaussianActorCritic::log_prob_host`], rows × m.
    z: Vec<f32>,
    logp: Vec<f32>,
    log_std_grad: Vec<f32>,
    g: Vec<f32>,
    tmp: BackwardBufs,
}

impl GaussianActorCritic {
    /// V's forward on `n` observations (`n × obs_dim`, row-major) into `scratch.value_acts`, V's parameters
    /// read in place.
    fn value_forward(&mut self, obs: &[f32], n: usize) -> Result<()> {
        let s = &mut self.scratch;
        s.value_acts
            .input_mut(n, obs.len() / n.max(1))
            .copy_from_slice(obs);
        self.value.host()?.forward(&mut s.value_acts);
        Ok(())
    }

    /// V(s) of `n` observations (`n × obs_dim`, row-major).
    pub(crate) fn values_host(&mut self, obs: &[f32], n: usize) -> Result<Vec<f64>> {
        self.value_forward(obs, n)?;
        Ok(self
            .scratch
            .value_acts
            .output()
            .iter()
            .map(|&v| f64::from(v))
            .collect())
    }

    /// log π_θ(a|s) of `n` rows of observations and [−1, 1] actions under the current policy; keeps what
    /// [`GaussianActorCritic::step_policy_host`] needs.
    pub(crate) fn log_prob_host(&mut self, obs: &[f32], act: &[f32], n: usize) -> Result<&[f32]> {
        let m = self.act_dim;
        let s = &mut self.scratch;
        let log_std = self.log_std.as_tensor().to_vec1::<f32>()?;
        s.std.clear();
        s.std.extend(log_std.iter().map(|l| l.exp()));
        s.mean_acts
            .input_mut(n, obs.len() / n.max(1))
            .copy_from_slice(obs);
        self.mean.host()?.forward(&mut s.mean_acts);
        let half_log_2pi = (0.5 * (2.0 * std::f64::consts::PI).ln()) as f32;
        s.z.clear();
        s.logp.clear();
        for (mu, a) in s
            .mean_acts
            .output()
            .chunks_exact(m)
            .zip(act.chunks_exact(m))
        {
            let mut lp = 0.0f32;
            for j in 0..m {
                let z = (a[j] - mu[j]) / s.std[j];
                s.z.push(z);
                lp += -0.5 * z * z - log_std[j] - half_log_2pi;
            }
            s.logp.push(lp);
        }
        Ok(&s.logp)
    }

    /// One Adam step of the policy (mean and log σ) on a loss L given by `dlogp` = ∂L/∂log π of each row of
    /// the last [`GaussianActorCritic::log_prob_host`], minus `entropy_coef` × the entropy (whose gradient
    /// is 1 on each log σ_i), the gradients' global norm clipped to `max_grad_norm`.
    pub(crate) fn step_policy_host(
        &mut self,
        dlogp: &[f32],
        entropy_coef: f64,
        max_grad_norm: Option<f64>,
    ) -> Result<()> {
        let m = self.act_dim;
        let s = &mut self.scratch;
        // ∂L/∂μ_ij = ∂L/∂log π_i · z_ij/σ_j; ∂L/∂log σ_j = Σ_i ∂L/∂log π_i · (z_ij² − 1) − c_H.
        s.g.clear();
        s.log_std_grad.clear();
        s.log_std_grad.resize(m, 0.0);
        for (z, &d) in s.z.chunks_exact(m).zip(dlogp) {
            for ((&z, &sd), gl) in z.iter().zip(&s.std).zip(&mut s.log_std_grad) {
                s.g.push(d * z / sd);
                *gl += d * (z * z - 1.0);
            }
        }
        if entropy_coef > 0.0 {
            let c = entropy_coef as f32;
            s.log_std_grad.iter_mut().for_each(|g| *g -= c);
        }
        // The parameters are those of the last `log_prob_host`: nothing has stepped them since.
        self.mean.host()?.backward(
            &s.mean_acts,
            &mut s.g,
            &mut s.tmp,
            Some(&mut s.mean_grads),
            None,
        );
        let mut grads: Vec<&mut [f32]> = s.mean_grads.slices_mut().collect();
        grads.push(&mut s.log_std_grad);
        self.opt_policy.step_clipped(grads, max_grad_norm)
    }

    /// L_V = mean (V(s) − R)² over `n` rows, then one Adam step of V on it, its gradients' global norm
    /// clipped to `max_grad_norm`. Returns L_V before the step; a non-finite L_V is an error, and no step is
    /// taken.
    pub(crate) fn step_value_host(
        &mut self,
        obs: &[f32],
        ret: &[f32],
        max_grad_norm: Option<f64>,
    ) -> Result<f64> {
        let n = ret.len();
        self.value_forward(obs, n)?;
        let s = &mut self.scratch;
        // ∂L/∂V_i = 2 (V_i − R_i) / n.
        let inv_n = 1.0 / n as f32;
        let mut sq = 0.0f32;
        s.g.clear();
        for (&v, &r) in s.value_acts.output().iter().zip(ret) {
            let d = v - r;
            sq += d * d;
            s.g.push(2.0 * d * inv_n);
        }
        let loss = finite_value(self.learner, "value", f64::from(sq * inv_n))?;
        self.value.host()?.backward(
            &s.value_acts,
            &mut s.g,
            &mut s.tmp,
            Some(&mut s.value_grads),
            None,
        );
        self.opt_value
            .step_clipped(s.value_grads.slices_mut().collect(), max_grad_norm)?;
        Ok(loss)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{assert_close, assert_grads_close};
    use candle_core::{Device, Tensor};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The host policy and value gradients against candle's autograd on the same losses: VPG's −mean(log π ·
    /// A) with an entropy bonus, and mean (V − R)², on random nets and batches of three sizes. The gradients
    /// are read after the Adam steps, which do not touch them.
    #[test]
    fn host_gradients_equal_candle_autograd() {
        let dev = Device::Cpu;
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for (obs_dim, act_dim, hidden, n) in [(4, 2, 64, 64), (17, 6, 256, 1000), (3, 1, 8, 5)] {
            let mut ac = GaussianActorCritic::new(
                "PPO",
                obs_dim,
                act_dim,
                &[hidden, hidden],
                -0.5,
                1e-3,
                &mut rng,
                &dev,
            )
            .unwrap();
            let mut draw =
                |k: usize| -> Vec<f32> { (0..k).map(|_| rng.random_range(-1.5f32..1.5)).collect() };
            let (obs, act, adv, ret) = (draw(n * obs_dim), draw(n * act_dim), draw(n), draw(n));
            let t = |v: &[f32], shape: (usize, usize)| Tensor::from_slice(v, shape, &dev).unwrap();
            let (ot, at) = (t(&obs, (n, obs_dim)), t(&act, (n, act_dim)));
            let (advt, rett) = (
                t(&adv, (n, 1)).squeeze(1).unwrap(),
                t(&ret, (n, 1)).squeeze(1).unwrap(),
            );
            let coef = 0.01;

            // candle: the losses and their gradients.
            let logp = ac.log_prob(&ot, &at).unwrap();
            let policy_loss = ((logp.clone() * &advt)
                .unwrap()
                .mean_all()
                .unwrap()
                .neg()
                .unwrap()
                - (ac.entropy().unwrap() * coef).unwrap())
            .unwrap();
            let pstore = policy_loss.backward().unwrap();
            let value_loss = ac.value_loss(&ot, &rett).unwrap();
            let vstore = value_loss.backward().unwrap();

            // host: log π, then the gradients of the same losses (read back before Adam consumes them).
            let got_logp = ac.log_prob_host(&obs, &act, n).unwrap().to_vec();
            assert_close(&got_logp, &logp.to_vec1::<f32>().unwrap(), "log pi");
            let inv_n = 1.0 / n as f32;
            let dlogp: Vec<f32> = adv.iter().map(|a| -a * inv_n).collect();
            let mut vars = ac.mean.vars();
            vars.push(ac.log_std.clone());
            ac.step_policy_host(&dlogp, coef, None).unwrap();
            let s = &ac.scratch;
            assert_grads_close(
                vars,
                s.mean_grads.slices().chain([s.log_std_grad.as_slice()]),
                &pstore,
                "policy",
            );
            let got_v = ac.step_value_host(&obs, &ret, None).unwrap();
            assert_close(
                &[got_v as f32],
                &[value_loss.to_scalar::<f32>().unwrap()],
                "value loss",
            );
            assert_grads_close(
                ac.value.vars(),
                ac.scratch.value_grads.slices(),
                &vstore,
                "value",
            );
        }
    }
}
