//! A measurement, not a path any learner takes: the host path's product (`tag_agents::kernels::matmul`, which
//! runs the register-blocked kernel of `kernels/blocked.rs` where it takes the product, gemm elsewhere) and a simple
//! kernel of our own against `gemm` alone, on the products of the sparse-reach SAC step (at batch 64 and 256) and
//! of the paper-size and Hopper networks (batch 256), for `docs/performance.md`. Each computes every element as
//! gemm's packed microkernels do (a chain of fused multiply-adds from +0 over p = 0..k, in order), so each is
//! checked bit for bit against gemm first, then timed (best of 7).
//!
//! ```sh
//! RAYON_NUM_THREADS=1 cargo run --release -p tag-agents --example matmul_kernels_vs_gemm
//! ```
//!
//! - `chain`: per output row, one fused multiply-add chain per element over the row held in 64-, 16- and 8-wide
//!   blocks; B is copied into k × n rows first. A prototype that lost to the blocked kernel; kept for the figure.
//! - `host`: the library's product; the line says whether the blocked kernel took it.
//!
//! Needs an x86-64 CPU with AVX2 and FMA.

use std::time::Instant;

/// One product dst = A · B, dst `m × n` row-major, A(i, p) = `a[i·a.0 + p·a.1]`, B(p, j) = `b[p·b.0 + j·b.1]`.
#[derive(Clone, Copy)]
struct Product {
    name: &'static str,
    m: usize,
    n: usize,
    k: usize,
    a: (usize, usize),
    b: (usize, usize),
}

/// gemm as `tag_agents`' host path calls it: single-threaded, dst overwritten (alpha 0, beta 1).
fn gemm(p: Product, dst: &mut [f32], a: &[f32], b: &[f32]) {
    // SAFETY: `main` draws m × k values for A and k × n for B, which the products' strides address (row-major or
    // transposed views); dst holds m × n and aliases neither.
    unsafe { tag_agents::kernels::gemm_product((p.m, p.n, p.k), dst, a, p.a, b, p.b) };
}

/// The host path's product.
fn host(p: Product, dst: &mut [f32], a: &[f32], b: &[f32]) {
    tag_agents::kernels::matmul((p.m, p.n, p.k), dst, a, p.a, b, p.b);
}

/// B(p, j) as k rows of n contiguous values.
fn rows_of_b(p: Product, b: &[f32], out: &mut Vec<f32>) {
    out.clear();
    for q in 0..p.k {
        out.extend((0..p.n).map(|j| b[q * p.b.0 + j * p.b.1]));
    }
}

/// `chain`: see the module's doc.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn chain(p: Product, dst: &mut [f32], a: &[f32], b: &[f32], bp: &mut Vec<f32>) {
    /// dst[j..j + W] for row i: W chains, each a fused multiply-add per p.
    #[inline(always)]
    fn block<const W: usize>(p: Product, i: usize, j: usize, a: &[f32], bp: &[f32], d: &mut [f32]) {
        let mut acc = [0.0f32; W];
        for q in 0..p.k {
            let x = a[i * p.a.0 + q * p.a.1];
            let w = &bp[q * p.n + j..q * p.n + j + W];
            for (s, &v) in acc.iter_mut().zip(w) {
                *s = x.mul_add(v, *s);
            }
        }
        d[j..j + W].copy_from_slice(&acc);
    }
    rows_of_b(p, b, bp);
    for (i, d) in dst.chunks_exact_mut(p.n).enumerate() {
        let mut j = 0;
        while j + 64 <= p.n {
            block::<64>(p, i, j, a, bp, d);
            j += 64;
        }
        while j + 16 <= p.n {
            block::<16>(p, i, j, a, bp, d);
            j += 16;
        }
        while j + 8 <= p.n {
            block::<8>(p, i, j, a, bp, d);
            j += 8;
        }
        for jj in j..p.n {
            block::<1>(p, i, jj, a, bp, d);
        }
    }
}

/// Best of 7 rounds of 2000 calls after a warm-up, in µs per call.
fn time(mut f: impl FnMut()) -> f64 {
    for _ in 0..2000 {
        f();
    }
    (0..7)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..2000 {
                f();
            }
            t.elapsed().as_secs_f64() / 2000.0 * 1e6
        })
        .fold(f64::INFINITY, f64::min)
}

/// The layer products of `tag_agents`' host path (`host.rs`): the forward x Wᵀ (W stored `[out, in]`), ∂W = gᵀ h
/// and ∂x = g W, for `rows` inputs.
fn layer(
    name: &'static str,
    (fan_in, fan_out, rows): (usize, usize, usize),
    which: &str,
) -> Product {
    let (m, n, k, a, b) = match which {
        "forward" => (rows, fan_out, fan_in, (fan_in, 1), (1, fan_in)),
        "dW" => (fan_out, fan_in, rows, (1, fan_out), (fan_in, 1)),
        _ => (rows, fan_in, fan_out, (fan_out, 1), (fan_in, 1)),
    };
    Product {
        name,
        m,
        n,
        k,
        a,
        b,
    }
}

#[cfg(target_arch = "x86_64")]
fn main() {
    if !(is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")) {
        println!("this measurement needs AVX2 and FMA");
        return;
    }
    let products = [
        layer("first layer forward, 4 -> 64", (4, 64, 64), "forward"),
        layer("first layer forward, 6 -> 64", (6, 64, 64), "forward"),
        layer("first layer dW, 6 -> 64", (6, 64, 64), "dW"),
        layer("first layer dW, 4 -> 64", (4, 64, 64), "dW"),
        layer("critic input dx, 6 -> 64", (6, 64, 64), "dx"),
        layer("actor head dW, 64 -> 4", (64, 4, 64), "dW"),
        layer("actor head dx, 64 -> 4", (64, 4, 64), "dx"),
        layer("hidden forward, 64 -> 64", (64, 64, 64), "forward"),
        layer("hidden dW, 64 -> 64", (64, 64, 64), "dW"),
        layer("hidden dx, 64 -> 64", (64, 64, 64), "dx"),
        layer("hidden forward, batch 256", (64, 64, 256), "forward"),
        layer("hidden dx, batch 256", (64, 64, 256), "dx"),
        layer("first layer forward, batch 256", (6, 64, 256), "forward"),
        layer(
            "paper hidden forward, 256 -> 256",
            (256, 256, 256),
            "forward",
        ),
        layer("paper hidden dx, 256 -> 256", (256, 256, 256), "dx"),
        layer("paper hidden dW, 256 -> 256", (256, 256, 256), "dW"),
        layer("hopper first fwd 14 -> 256", (14, 256, 256), "forward"),
        layer("hopper first dW 14 -> 256", (14, 256, 256), "dW"),
        layer("hopper head fwd 256 -> 6", (256, 6, 256), "forward"),
        layer("hopper head dx 256 -> 6", (256, 6, 256), "dx"),
        layer(
            "paper first layer forward, 17 -> 256",
            (17, 256, 256),
            "forward",
        ),
    ];
    let mut state = 1u32;
    let mut draw = |len: usize| -> Vec<f32> {
        (0..len)
            .map(|_| {
                state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                (state >> 8) as f32 / (1u32 << 24) as f32 - 0.5
            })
            .collect()
    };
    let mut bp = Vec::new();
    for p in products {
        let a = draw(p.m * p.k);
        let b = draw(p.k * p.n);
        let same = |x: &[f32], y: &[f32]| x.iter().zip(y).all(|(u, v)| u.to_bits() == v.to_bits());
        let mut want = vec![0.0; p.m * p.n];
        gemm(p, &mut want, &a, &b);
        let t_gemm = time(|| gemm(p, std::hint::black_box(&mut want), &a, &b));
        let mut got = vec![f32::NAN; p.m * p.n];
        // SAFETY: AVX2 and FMA were detected above.
        unsafe { chain(p, &mut got, &a, &b, &mut bp) };
        let chain_same = same(&got, &want);
        let t_chain = time(|| unsafe { chain(p, std::hint::black_box(&mut got), &a, &b, &mut bp) });
        got.fill(f32::NAN);
        host(p, &mut got, &a, &b);
        let host_same = same(&got, &want);
        let t_host = time(|| host(p, std::hint::black_box(&mut got), &a, &b));
        let kernel = if tag_agents::kernels::blocked_takes((p.m, p.n, p.k), p.a.1, p.b.0) {
            "blocked kernel"
        } else {
            "gemm"
        };
        println!(
            "{:<38} m {:>3} n {:>3} k {:>3}: gemm {t_gemm:.2} µs, chain {t_chain:.2} µs (gemm's bits: {chain_same}), host ({kernel}) {t_host:.2} µs (gemm's bits: {host_same})",
            p.name, p.m, p.n, p.k
        );
    }
}

#[cfg(not(target_arch = "x86_64"))]
fn main() {
    println!("this measurement needs an x86-64 CPU with AVX2 and FMA");
}
