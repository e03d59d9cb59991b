//! The host MLP's gradients against candle's autograd, and the comparison helpers the learners' host tests use.

use super::*;
use crate::nn::Mlp;
use crate::testing::{assert_close, assert_grads_close, bits_equal, uniform};
use candle_core::{Device, Tensor};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// One network's parameter and input gradients for L = Σ c ⊙ f(x), against candle's autograd through
/// candle's own ops, on random sizes and batches.
#[test]
fn mlp_gradients_equal_candle_autograd() {
    let dev = Device::Cpu;
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for (sizes, rows) in [
        (vec![4, 64, 64, 1], 64),
        (vec![6, 32, 17, 5], 7),
        (vec![23, 256, 256, 12], 256),
        (vec![3, 2], 1),
    ] {
        let net = Mlp::new(&sizes, &mut rng, &dev).unwrap();
        let (fin, fout) = (sizes[0], *sizes.last().unwrap());
        let x = uniform(rows * fin, &mut rng);
        let c = uniform(rows * fout, &mut rng);

        // candle: L = sum(c ⊙ f(x)), gradients to the parameters and to x.
        let xv = candle_core::Var::from_vec(x.clone(), (rows, fin), &dev).unwrap();
        let ct = Tensor::from_vec(c.clone(), (rows, fout), &dev).unwrap();
        let out = net.forward(xv.as_tensor()).unwrap();
        let loss = (out.clone() * &ct).unwrap().sum_all().unwrap();
        let store = loss.backward().unwrap();

        let host = net.host().unwrap();
        let mut acts = Acts::default();
        acts.input_mut(rows, fin).copy_from_slice(&x);
        host.forward(&mut acts);
        let want_out = out.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        assert_close(acts.output(), &want_out, "output");
        let (mut g, mut tmp, mut grads) = (c.clone(), BackwardBufs::default(), NetGrads::default());
        host.backward(&acts, &mut g, &mut tmp, Some(&mut grads), Some(0..fin));
        let want_dx = store.get(xv.as_tensor()).unwrap();
        assert_close(&g, &want_dx.flatten_all().unwrap().to_vec1().unwrap(), "dx");
        assert_grads_close(net.vars(), grads.slices(), &store, "param");
    }
}

/// The input gradient of a subset of rows, or of some input columns, has the bits of the same rows and
/// columns of the whole backward (each element is the same chain of products), for subsets of two rows
/// or more, at the sparse-reach and the paper's sizes.
#[test]
fn input_gradient_of_some_rows_and_columns_keeps_the_bits() {
    let dev = Device::Cpu;
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for (sizes, rows) in [
        (vec![6, 64, 64, 1], 64),
        (vec![14, 256, 256, 1], 256),
        (vec![5, 9, 3], 7),
    ] {
        let net = Mlp::new(&sizes, &mut rng, &dev).unwrap();
        let host = net.host().unwrap();
        let (fin, fout) = (sizes[0], *sizes.last().unwrap());
        let mut acts = Acts::default();
        for x in acts.input_mut(rows, fin) {
            *x = rng.random_range(-2.0f32..2.0);
        }
        host.forward(&mut acts);
        let c: Vec<f32> = (0..rows * fout)
            .map(|_| rng.random_range(-1.0f32..1.0))
            .collect();
        let (mut whole, mut tmp) = (c.clone(), BackwardBufs::default());
        host.backward(&acts, &mut whole, &mut tmp, None, Some(0..fin));
        let cols = fin - 2..fin;
        let mut some_cols = c.clone();
        host.backward(&acts, &mut some_cols, &mut tmp, None, Some(cols.clone()));
        for (i, got) in some_cols.chunks_exact(cols.len()).enumerate() {
            let want = &whole[i * fin + cols.start..i * fin + cols.end];
            assert!(bits_equal(got, want), "columns {cols:?} of row {i}");
        }
        for take in [2, 3, rows / 2 + 1, rows] {
            // A random subset of `take` rows, in order.
            let mut sel: Vec<usize> = (0..rows).collect();
            while sel.len() > take {
                sel.remove(rng.random_range(0..sel.len()));
            }
            let mut g: Vec<f32> = sel
                .iter()
                .flat_map(|&i| c[i * fout..(i + 1) * fout].iter().copied())
                .collect();
            host.input_grad_rows(&acts, &sel, &mut g, &mut tmp, cols.clone());
            assert_eq!(g.len(), sel.len() * cols.len());
            for (&i, got) in sel.iter().zip(g.chunks_exact(cols.len())) {
                let want = &whole[i * fin + cols.start..i * fin + cols.end];
                assert!(
                    bits_equal(got, want),
                    "row {i} of {take} rows, sizes {sizes:?}"
                );
            }
        }
    }
}
