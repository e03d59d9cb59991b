//! The discriminators' losses on candle's autograd over candle's own ops: the reference that the host step
//! (`host.rs`) is tested against, with the host step's random draws in its order. Test code only.

use candle_core::{D, DType, Tensor};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::{Bottleneck, Discriminator};
use crate::error::Result;
use crate::nn::Mlp;

/// One step's loss and its terms, on candle's graph.
pub(super) struct ReferenceLoss {
    pub(super) loss: Tensor,
    pub(super) bce: Tensor,
    pub(super) grad_penalty: Tensor,
    pub(super) kl: Tensor,
    pub(super) accuracy: f64,
}

/// ∂f/∂x per row for a network with one output, built from candle ops so that it is itself differentiable in
/// the parameters: from the output down, g ← (g ⊙ 1{z_l > 0}) W_l, the masks held constant (the exact
/// derivative of a ReLU network almost everywhere).
fn input_gradient(net: &Mlp, x: &Tensor) -> Result<Tensor> {
    let last = net.layers.len() - 1;
    let mut h = x.clone();
    let mut masks = Vec::with_capacity(last);
    for l in &net.layers[..last] {
        let z = l.forward(&h)?;
        masks.push(z.gt(0f64)?.to_dtype(DType::F32)?.detach());
        h = z.relu()?;
    }
    let n = x.dims()[0];
    let mut g = Tensor::ones((n, 1), DType::F32, x.device())?
        .matmul(net.layers[last].weight.as_tensor())?;
    for (l, m) in net.layers[..last].iter().zip(&masks).rev() {
        g = (g * m)?.matmul(l.weight.as_tensor())?;
    }
    Ok(g)
}

/// softplus(x) = max(x, 0) + log(1 + e^{−|x|}).
fn softplus(x: &Tensor) -> Result<Tensor> {
    Ok((x.relu()? + (x.abs()?.neg()?.exp()? + 1.0)?.log()?)?)
}

impl Discriminator {
    /// (μ, clamped log σ) of VAIL's latent.
    fn encode(&self, x: &Tensor) -> Result<(Tensor, Tensor)> {
        let out = self.net.forward(x)?;
        let k = self.cfg.latent_dim;
        Ok((
            out.narrow(1, 0, k)?,
            out.narrow(1, k, k)?.clamp(-10f32, 5f32)?,
        ))
    }

    /// The loss of [`Discriminator::step`] on `expert` and `policy` rows (`n × in_dim` each).
    pub(super) fn reference_loss(
        &self,
        expert: &[f32],
        policy: &[f32],
        rng: &mut ChaCha8Rng,
    ) -> Result<ReferenceLoss> {
        let dev = candle_core::Device::Cpu;
        let d = self.net.sizes()[0];
        let n = expert.len() / d;
        let e = Tensor::from_slice(expert, (n, d), &dev)?;
        let p = Tensor::from_slice(policy, (n, d), &dev)?;
        let x = Tensor::cat(&[&e, &p], 0)?;
        let (l, kl) = match (&self.head, self.kind) {
            (Some(head), Bottleneck::Variational) => {
                let (mu, log_std) = self.encode(&x)?;
                let eps: Vec<f32> = (0..mu.elem_count())
                    .map(|_| rng.sample::<f32, _>(StandardNormal))
                    .collect();
                let eps = Tensor::from_vec(eps, mu.shape(), &dev)?;
                let z = (&mu + (log_std.exp()? * eps)?)?;
                // KL(N(μ, σ²) ‖ N(0, I)) per row = ½ Σ (μ² + σ² − 1 − 2 log σ), then its mean.
                let kl = ((mu.sqr()? + log_std.affine(2.0, 0.0)?.exp()?)?
                    - log_std.affine(2.0, 1.0)?)?
                .sum_keepdim(D::Minus1)?
                .affine(0.5, 0.0)?
                .mean_all()?;
                (head.forward(&z)?, kl)
            }
            _ => (self.net.forward(&x)?, Tensor::new(0f32, &dev)?),
        };
        let (l_e, l_p) = (l.narrow(0, 0, n)?, l.narrow(0, n, n)?);
        let bce = (softplus(&l_e.neg()?)?.mean_all()? + softplus(&l_p)?.mean_all()?)?;
        let mut loss = bce.clone();
        let mut grad_penalty = Tensor::new(0f32, &dev)?;
        if self.cfg.grad_penalty > 0.0 && self.kind == Bottleneck::None {
            let w: Vec<f32> = (0..n).map(|_| rng.random_range(0.0f32..1.0)).collect();
            let w = Tensor::from_vec(w, (n, 1), &dev)?;
            let mix = (e.broadcast_mul(&w)? + p.broadcast_mul(&w.affine(-1.0, 1.0)?)?)?;
            let g = input_gradient(&self.net, &mix)?;
            let norm = (g.sqr()?.sum_keepdim(D::Minus1)? + 1e-12)?.sqrt()?;
            grad_penalty = (norm - 1.0)?.sqr()?.mean_all()?;
            loss = (loss + (&grad_penalty * self.cfg.grad_penalty)?)?;
        }
        if self.kind == Bottleneck::Variational {
            loss = (loss + kl.affine(self.beta, -self.beta * self.cfg.i_c)?)?;
        }
        let v = l.flatten_all()?.to_vec1::<f32>()?;
        let correct = v[..n].iter().filter(|&&x| x > 0.0).count()
            + v[n..].iter().filter(|&&x| x < 0.0).count();
        Ok(ReferenceLoss {
            loss,
            bce,
            grad_penalty,
            kl,
            accuracy: correct as f64 / (2 * n) as f64,
        })
    }

    /// The reward of [`Discriminator::reward`]: the logit, VAIL's at z = μ.
    pub(super) fn reference_reward(&self, x: &Tensor) -> Result<Vec<f32>> {
        let l = match &self.head {
            Some(head) => head.forward(&self.encode(x)?.0)?,
            None => self.net.forward(x)?,
        };
        Ok(l.flatten_all()?.to_vec1::<f32>()?)
    }
}
