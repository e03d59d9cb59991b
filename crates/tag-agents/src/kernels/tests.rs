//! The products against gemm's bits, and the epilogue against its two-pass form.

use super::*;
use crate::testing::{bits_equal, uniform};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The products `matmul` runs (gemm, or the register-blocked kernel where it takes them) have gemm's bits,
/// on the shapes and layouts of the sparse-reach and paper-size steps; and the kernel, wherever the CPU
/// can run it, equals the chain of fused multiply-adds from +0 that defines it.
#[test]
fn every_product_has_gemm_bits() {
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    // (fan_in, fan_out, rows): the layers of the sparse-reach and the paper's networks, and odd sizes.
    let layers = [
        (4, 64, 64),
        (6, 64, 64),
        (64, 64, 64),
        (64, 4, 64),
        (64, 1, 64),
        (6, 64, 32),
        (64, 64, 31),
        (64, 64, 2),
        (17, 256, 256),
        (256, 256, 256),
        (14, 256, 256),
        (256, 6, 256),
        (64, 64, 256),
        (6, 64, 256),
        (5, 48, 7),
        (20, 32, 16),
    ];
    let mut taken = 0;
    for (fan_in, fan_out, rows) in layers {
        // The forward x Wᵀ, ∂W = gᵀ h and ∂x = g W, as `HostNet` calls them.
        for (m, n, k, sa, sb) in [
            (rows, fan_out, fan_in, (fan_in, 1), (1, fan_in)),
            (fan_out, fan_in, rows, (1, fan_out), (fan_in, 1)),
            (rows, fan_in, fan_out, (fan_out, 1), (fan_in, 1)),
        ] {
            let (a, b) = (uniform(m * k, &mut rng), uniform(k * n, &mut rng));
            let mut got = vec![f32::NAN; m * n];
            matmul((m, n, k), &mut got, &a, sa, &b, sb);
            let mut want = vec![f32::NAN; m * n];
            // SAFETY: the operands hold what the strides address (the same call as `matmul`'s).
            unsafe { gemm_product((m, n, k), &mut want, &a, sa, &b, sb) };
            assert!(bits_equal(&got, &want), "{m} × {n} × {k}: not gemm's bits");
            taken += usize::from(blocked::takes((m, n, k), sa.1, sb.0));
            #[cfg(target_arch = "x86_64")]
            if n % 16 == 0 && is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
                let chain: Vec<f32> = (0..m * n)
                    .map(|e| {
                        let (i, j) = (e / n, e % n);
                        (0..k).fold(0.0f32, |s, p| {
                            a[i * sa.0 + p * sa.1].mul_add(b[p * sb.0 + j * sb.1], s)
                        })
                    })
                    .collect();
                got.fill(f32::NAN);
                // SAFETY: AVX2 and FMA were detected; the operands hold what the strides address.
                unsafe { blocked::matmul((m, n, k), &mut got, &a, sa, &b, sb, None) };
                assert!(
                    bits_equal(&got, &chain),
                    "{m} × {n} × {k}: the kernel is not the chain"
                );
            }
        }
    }
    // On a CPU where the kernel runs, it ran on the 64-wide products.
    if blocked::takes((64, 64, 64), 1, 64) {
        assert!(taken >= 8, "the kernel took only {taken} products");
    }
}

/// A forward's product with its epilogue (bias and ReLU inside the blocked kernel's tiles, or a pass after
/// gemm) has the bits of gemm's product followed by the epilogue's own pass, NaN rows included.
#[test]
fn the_epilogue_keeps_the_bits() {
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    for (fan_in, fan_out, rows) in [
        (4, 64, 64),
        (64, 64, 64),
        (64, 64, 31),
        (6, 48, 7),
        (64, 4, 64),
        (17, 256, 256),
    ] {
        let (m, n, k, sa, sb) = (rows, fan_out, fan_in, (fan_in, 1), (1, fan_in));
        let mut a = uniform(m * k, &mut rng);
        a[k] = f32::NAN;
        let b = uniform(k * n, &mut rng);
        let bias: Vec<f32> = (0..n).map(|_| rng.random_range(-3.0f32..3.0)).collect();
        for relu in [true, false] {
            let epi = Epilogue { bias: &bias, relu };
            let mut got = vec![f32::NAN; m * n];
            matmul_then((m, n, k), &mut got, &a, sa, &b, sb, Some(epi));
            let mut want = vec![f32::NAN; m * n];
            // SAFETY: the operands hold what the strides address (the same call as `matmul`'s).
            unsafe { gemm_product((m, n, k), &mut want, &a, sa, &b, sb) };
            epi.apply(&mut want);
            assert!(
                bits_equal(&got, &want),
                "{m} × {n} × {k}, relu {relu}: not the epilogue's bits"
            );
            assert!(
                got[n..2 * n].iter().all(|v| v.is_nan()),
                "a NaN row stays NaN"
            );
            if relu {
                assert!(got.contains(&0.0), "ReLU cut nothing");
            }
        }
    }
}
