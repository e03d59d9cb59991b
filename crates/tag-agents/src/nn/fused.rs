//! The fused layer of the discriminators: matmul, bias and ReLU as one candle op with its own backward.

use candle_core::backend::BackendStorage;
use candle_core::{CpuStorage, CustomOp3, Layout, Shape, Storage, Tensor};

use super::cpu_f32;

/// The fused layer y = x Wᵀ + b (then ReLU when `relu`) as one candle op, on the discriminators' path only
/// (GAIL's and VAIL's losses, on candle's autograd for their gradient penalty). Candle's own ops compute the
/// same values, but their backward sums in another order: with them, the GAIL-SAC and VAIL-SAC cells of the ci
/// preset differ from their committed records from the first epochs on (6 of 83 cells; every other learner's
/// cells are bit-identical), so the op stays for the committed runs to reproduce. Its gradients are tested
/// against candle's own ops (`fused_layers_equal_candle_ops`). Forward: candle's own CPU matmul
/// on W's storage read transposed, then bias and ReLU in one pass. Backward with g the output gradient
/// (masked by y > 0 under ReLU): ∂x = g W, ∂W = gᵀ x, ∂b = column sums of g, each only when that input
/// takes part in the gradient.
pub(super) struct LinearOp {
    pub(super) relu: bool,
}

/// `f` on the contiguous `f32` data of `t` (a CPU tensor).
fn with_f32<R>(t: &Tensor, f: impl FnOnce(&[f32]) -> R) -> candle_core::Result<R> {
    let t = t.contiguous()?;
    let (st, l) = t.storage_and_layout();
    match &*st {
        Storage::Cpu(cs) => Ok(f(cpu_f32(cs, l)?)),
        _ => candle_core::bail!("tag-agents networks run on the CPU"),
    }
}

impl CustomOp3 for LinearOp {
    fn name(&self) -> &'static str {
        "tag-linear"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (&[n, k], &[m, k2], &[m2]) = (l1.dims(), l2.dims(), l3.dims()) else {
            candle_core::bail!("linear: need x [batch, in], W [out, in], b [out]")
        };
        if k != k2 || m != m2 {
            candle_core::bail!(
                "linear: x {:?}, W {:?}, b {:?}",
                l1.dims(),
                l2.dims(),
                l3.dims()
            );
        }
        let y = s1.matmul(s2, (1, n, m, k), l1, &l2.transpose(0, 1)?)?;
        let CpuStorage::F32(mut y) = y else {
            candle_core::bail!("linear: f32 only")
        };
        let b = cpu_f32(s3, l3)?;
        for row in y.chunks_exact_mut(m) {
            for (v, &bj) in row.iter_mut().zip(b) {
                *v += bj;
                // `< 0` rather than `max`: a NaN stays a NaN and is reported as a non-finite loss.
                if self.relu && *v < 0.0 {
                    *v = 0.0;
                }
            }
        }
        Ok((CpuStorage::F32(y), Shape::from((n, m))))
    }

    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        b: &Tensor,
        res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (n, m) = res.dims2()?;
        let g = if self.relu {
            let masked = with_f32(grad, |g| {
                with_f32(res, |y| {
                    g.iter()
                        .zip(y)
                        .map(|(&g, &y)| if y > 0.0 { g } else { 0.0 })
                        .collect::<Vec<f32>>()
                })
            })??;
            Tensor::from_vec(masked, (n, m), grad.device())?
        } else {
            grad.contiguous()?.detach()
        };
        let dx = if x.track_op() {
            Some(g.matmul(&w.detach())?)
        } else {
            None
        };
        let dw = if w.track_op() {
            Some(g.t()?.matmul(&x.detach())?)
        } else {
            None
        };
        let db = if b.track_op() {
            let sums = with_f32(&g, |g| {
                let mut acc = vec![0.0f32; m];
                for row in g.chunks_exact(m) {
                    for (a, &v) in acc.iter_mut().zip(row) {
                        *a += v;
                    }
                }
                acc
            })?;
            Some(Tensor::from_vec(sums, m, grad.device())?)
        } else {
            None
        };
        Ok((dx, dw, db))
    }
}

#[cfg(test)]
mod tests {
    use super::super::Mlp;
    use super::*;
    use crate::testing::assert_close;
    use candle_core::backprop::GradStore;
    use candle_core::{Device, Var};
    use rand::Rng;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// [`LinearOp`]'s values and gradients (to the parameters and the input) equal candle's own ops on the same
    /// network, frozen and not, on random sizes and batches.
    #[test]
    fn fused_layers_equal_candle_ops() {
        let dev = Device::Cpu;
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for (sizes, rows) in [
            (vec![6, 64, 64, 1], 64),
            (vec![8, 32, 8], 5),
            (vec![3, 1], 1),
        ] {
            let net = Mlp::new(&sizes, &mut rng, &dev).unwrap();
            let mut draw =
                |n: usize| -> Vec<f32> { (0..n).map(|_| rng.random_range(-2.0f32..2.0)).collect() };
            let x = Var::from_vec(draw(rows * sizes[0]), (rows, sizes[0]), &dev).unwrap();
            let c = Tensor::from_vec(
                draw(rows * sizes[sizes.len() - 1]),
                (rows, sizes[sizes.len() - 1]),
                &dev,
            )
            .unwrap();
            for frozen in [false, true] {
                let grads = |out: Tensor| {
                    let v = out.flatten_all().unwrap().to_vec1::<f32>().unwrap();
                    (
                        v,
                        (out * &c).unwrap().sum_all().unwrap().backward().unwrap(),
                    )
                };
                let native = if frozen {
                    net.forward_frozen(x.as_tensor())
                } else {
                    net.forward(x.as_tensor())
                };
                let (want, want_g) = grads(native.unwrap());
                let (got, got_g) = grads(net.forward_fused(x.as_tensor(), frozen).unwrap());
                assert_close(&got, &want, "output");
                let mut vars = vec![x.clone()];
                if !frozen {
                    vars.extend(net.vars());
                }
                for v in &vars {
                    let flat = |g: &GradStore| {
                        g.get(v.as_tensor())
                            .unwrap()
                            .flatten_all()
                            .unwrap()
                            .to_vec1::<f32>()
                            .unwrap()
                    };
                    assert_close(&flat(&got_g), &flat(&want_g), "gradient");
                }
                if frozen {
                    assert!(
                        net.vars()
                            .iter()
                            .all(|v| got_g.get(v.as_tensor()).is_none())
                    );
                }
            }
        }
    }
}
