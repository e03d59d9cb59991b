//! A register-blocked product for the shallow products of our networks (depth k ≤ 64, and ≤ 32 for outputs
//! wider than 64: the sparse-reach networks' 64-wide products, and the first layers' forward and the heads' ∂x
//! of the 256-wide paper-size and Hopper networks), on CPUs with AVX2 and FMA but no AVX-512, where `gemm` runs
//! its AVX2 microkernels: at these depths its packing and per-call setup cost more than the products
//! (`docs/performance.md`).
//!
//! Each element is computed as gemm's packed microkernels compute it, a chain of fused multiply-adds from +0
//! over p = 0..k in order, so the bits are gemm's: a test pins that against gemm, and the kernel against
//! that chain written with `f32::mul_add`. [`takes`] keeps every product gemm sends down another path (its
//! matrix–vector and small-k paths, its horizontal kernels) and every product on an AVX-512 CPU on gemm.
//!
//! Deep products (k = 256) stay on gemm: there gemm's microkernels run at this core's FMA peak, and a version
//! of this kernel with B packed into 16-column strips and a transposed A into 6-row panels (unpacked, the
//! strips' k lines at a 1 KiB stride conflict in L1) came out at 0.95–1.06× gemm's time on the 256 × 256 × 256
//! products (Zen 3, `examples/matmul_kernels_vs_gemm.rs` with `docs/log/blocked-kernel-packed-256.patch`
//! applied): no gain to pay for the code.

use std::cell::RefCell;

use super::Epilogue;

/// Whether `blocked::matmul` computes dst = A · B (`m × n` from `m × k` and `k × n`, strides as in
/// `kernels::matmul`) in place of gemm: a width divisible by 16, m and n up to 256, a depth k up to 64, and up to 32
/// when n > 64 (gemm's depth blocks are at least 512 deep, so its chain over k is one, as here; a 16-column strip
/// of B, k cache lines at a stride of n values, then stays in a 32 KiB 8-way L1 between the tiles that reuse it),
/// shapes gemm sends through its packed microkernels (m, n ≥ 2, k ≥ 3, not its horizontal kernels'
/// row-by-column case), and a CPU with AVX2 and FMA and without AVX-512 (gemm's AVX-512 kernels are faster than
/// this one).
pub fn takes((m, n, k): (usize, usize, usize), a_cs: usize, b_rs: usize) -> bool {
    let horizontal = a_cs == 1 && b_rs == 1 && m * n <= 16 * 16;
    let depth = k <= 64 && (n <= 64 || k <= 32);
    let shape = n % 16 == 0 && m >= 2 && k >= 3 && m <= 256 && n <= 256 && depth && !horizontal;
    shape && cpu_fits()
}

#[cfg(target_arch = "x86_64")]
fn cpu_fits() -> bool {
    is_x86_feature_detected!("avx2")
        && is_x86_feature_detected!("fma")
        && !is_x86_feature_detected!("avx512f")
}

#[cfg(not(target_arch = "x86_64"))]
fn cpu_fits() -> bool {
    false
}

thread_local! {
    /// B as k rows of n contiguous values, when its rows are not contiguous already (the forward's Wᵀ).
    static B_ROWS: RefCell<Vec<f32>> = const { RefCell::new(Vec::new()) };
}

/// dst = A · B for a product [`takes`] accepted: tiles of 6 rows × 16 columns held in 12 AVX2 accumulators,
/// B read along its rows (copied into rows first when they are strided). With `epi`, each tile gets its bias and
/// ReLU in registers before it is stored, the same operations as the pass [`Epilogue::apply`] makes over a
/// stored product, so the same bits without a second pass over dst.
///
/// # Safety
/// The CPU has AVX2 and FMA ([`takes`] checked it), and the caller checked that A, B and dst hold every
/// element the strides address (`kernels::matmul`'s asserts).
#[cfg(target_arch = "x86_64")]
pub(super) unsafe fn matmul(
    (m, n, k): (usize, usize, usize),
    dst: &mut [f32],
    a: &[f32],
    (a_rs, a_cs): (usize, usize),
    b: &[f32],
    (b_rs, b_cs): (usize, usize),
    epi: Option<Epilogue>,
) {
    B_ROWS.with_borrow_mut(|rows| {
        let (rows, rs) = if b_cs == 1 {
            (b, b_rs)
        } else {
            // SAFETY: as this function's contract.
            unsafe { rows_of((k, n), b, (b_rs, b_cs), rows) };
            (&rows[..], n)
        };
        let p = Tiles {
            k,
            n,
            a_rs,
            a_cs,
            rs,
            epi,
        };
        // SAFETY: as this function's contract; each tile's rows are < m and its columns < n.
        unsafe {
            for j0 in (0..n).step_by(16) {
                let mut i0 = 0;
                while i0 + 6 <= m {
                    tile::<6>(p, (i0, j0), a, rows, dst);
                    i0 += 6;
                }
                match m - i0 {
                    0 => {}
                    1 => tile::<1>(p, (i0, j0), a, rows, dst),
                    2 => tile::<2>(p, (i0, j0), a, rows, dst),
                    3 => tile::<3>(p, (i0, j0), a, rows, dst),
                    4 => tile::<4>(p, (i0, j0), a, rows, dst),
                    _ => tile::<5>(p, (i0, j0), a, rows, dst),
                }
            }
        }
    });
}

/// B (k × n, B(q, j) = `b[q·b_rs + j·b_cs]`) copied into `rows` as k rows of n contiguous values. The forward's
/// B is Wᵀ (`b_rs = 1`): W's rows are read 8 × 8 at a time and transposed in registers, since a copy one strided
/// element at a time cost ≈ 16 % of a sparse-reach DDPG step (perf). A copy: the values, and so the product's
/// bits, are unchanged.
///
/// # Safety
/// AVX2; every B(q, j) for q < k, j < n lies inside `b`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn rows_of(
    (k, n): (usize, usize),
    b: &[f32],
    (b_rs, b_cs): (usize, usize),
    rows: &mut Vec<f32>,
) {
    use std::arch::x86_64::*;
    rows.clear();
    if b_rs != 1 {
        for q in 0..k {
            rows.extend((0..n).map(|j| b[q * b_rs + j * b_cs]));
        }
        return;
    }
    rows.reserve(k * n);
    let (k8, n8) = (k - k % 8, n - n % 8);
    let (src, dst) = (b.as_ptr(), rows.as_mut_ptr());
    // SAFETY: column j of W (row j of the copy's transpose) is `b[j·b_cs..j·b_cs + k]`, inside `b` by the
    // contract for j < n; `rows` has room for k × n values, and the loops below write every one of them (the
    // 8 × 8 blocks, the rows q ≥ k8 of each block column, the columns j ≥ n8) before its length is set.
    unsafe {
        for j0 in (0..n8).step_by(8) {
            for q0 in (0..k8).step_by(8) {
                let at = |i: usize| src.add((j0 + i) * b_cs + q0);
                let r = [
                    _mm256_loadu_ps(at(0)),
                    _mm256_loadu_ps(at(1)),
                    _mm256_loadu_ps(at(2)),
                    _mm256_loadu_ps(at(3)),
                    _mm256_loadu_ps(at(4)),
                    _mm256_loadu_ps(at(5)),
                    _mm256_loadu_ps(at(6)),
                    _mm256_loadu_ps(at(7)),
                ];
                // r[i] = B(q0..q0 + 8, j0 + i); transpose to o[c] = B(q0 + c, j0..j0 + 8).
                let t0 = _mm256_unpacklo_ps(r[0], r[1]);
                let t1 = _mm256_unpackhi_ps(r[0], r[1]);
                let t2 = _mm256_unpacklo_ps(r[2], r[3]);
                let t3 = _mm256_unpackhi_ps(r[2], r[3]);
                let t4 = _mm256_unpacklo_ps(r[4], r[5]);
                let t5 = _mm256_unpackhi_ps(r[4], r[5]);
                let t6 = _mm256_unpacklo_ps(r[6], r[7]);
                let t7 = _mm256_unpackhi_ps(r[6], r[7]);
                let u0 = _mm256_shuffle_ps::<0x44>(t0, t2);
                let u1 = _mm256_shuffle_ps::<0xEE>(t0, t2);
                let u2 = _mm256_shuffle_ps::<0x44>(t1, t3);
                let u3 = _mm256_shuffle_ps::<0xEE>(t1, t3);
                let u4 = _mm256_shuffle_ps::<0x44>(t4, t6);
                let u5 = _mm256_shuffle_ps::<0xEE>(t4, t6);
                let u6 = _mm256_shuffle_ps::<0x44>(t5, t7);
                let u7 = _mm256_shuffle_ps::<0xEE>(t5, t7);
                let o = [
                    _mm256_permute2f128_ps::<0x20>(u0, u4),
                    _mm256_permute2f128_ps::<0x20>(u1, u5),
                    _mm256_permute2f128_ps::<0x20>(u2, u6),
                    _mm256_permute2f128_ps::<0x20>(u3, u7),
                    _mm256_permute2f128_ps::<0x31>(u0, u4),
                    _mm256_permute2f128_ps::<0x31>(u1, u5),
                    _mm256_permute2f128_ps::<0x31>(u2, u6),
                    _mm256_permute2f128_ps::<0x31>(u3, u7),
                ];
                for (c, o) in o.iter().enumerate() {
                    _mm256_storeu_ps(dst.add((q0 + c) * n + j0), *o);
                }
            }
            for q in k8..k {
                for j in j0..j0 + 8 {
                    *dst.add(q * n + j) = *src.add(j * b_cs + q);
                }
            }
        }
        for j in n8..n {
            for q in 0..k {
                *dst.add(q * n + j) = *src.add(j * b_cs + q);
            }
        }
        rows.set_len(k * n);
    }
}

#[cfg(not(target_arch = "x86_64"))]
pub(super) unsafe fn matmul(
    _: (usize, usize, usize),
    _: &mut [f32],
    _: &[f32],
    _: (usize, usize),
    _: &[f32],
    _: (usize, usize),
    _: Option<Epilogue>,
) {
    unreachable!("`takes` is false off x86-64")
}

/// What a tile needs of the product: the depth, dst's width, A's strides, the row stride of B's rows and the
/// epilogue.
#[derive(Clone, Copy)]
struct Tiles<'a> {
    k: usize,
    n: usize,
    a_rs: usize,
    a_cs: usize,
    rs: usize,
    epi: Option<Epilogue<'a>>,
}

/// The R × 16 tile of dst at (i0, j0): acc = +0, then acc += A(i, q) · B(q, j..j + 16) fused, q = 0..k; then,
/// with an epilogue, acc + b_j and ReLU (`acc < 0 → +0`, an ordered compare, so a NaN stays a NaN and −0 stays
/// −0, as in [`Epilogue::apply`]).
///
/// # Safety
/// AVX2 and FMA; A(i, q) for i < i0 + R, q < k, B's rows q < k up to column j0 + 16, dst's rows up to i0 + R
/// and the epilogue's bias up to column j0 + 16 lie inside their slices.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn tile<const R: usize>(
    p: Tiles<'_>,
    (i0, j0): (usize, usize),
    a: &[f32],
    rows: &[f32],
    dst: &mut [f32],
) {
    use std::arch::x86_64::*;
    let mut acc = [[_mm256_setzero_ps(); 2]; R];
    let (a, rows, d) = (a.as_ptr(), rows.as_ptr(), dst.as_mut_ptr());
    // Raw pointers: bounds checks in this loop would cost more than its multiply-adds.
    unsafe {
        for q in 0..p.k {
            let w = rows.add(q * p.rs + j0);
            let (w0, w1) = (_mm256_loadu_ps(w), _mm256_loadu_ps(w.add(8)));
            for (r, acc) in acc.iter_mut().enumerate() {
                let x = _mm256_broadcast_ss(&*a.add((i0 + r) * p.a_rs + q * p.a_cs));
                acc[0] = _mm256_fmadd_ps(x, w0, acc[0]);
                acc[1] = _mm256_fmadd_ps(x, w1, acc[1]);
            }
        }
        if let Some(e) = p.epi {
            let b = e.bias.as_ptr().add(j0);
            let (b0, b1) = (_mm256_loadu_ps(b), _mm256_loadu_ps(b.add(8)));
            let zero = _mm256_setzero_ps();
            for acc in &mut acc {
                acc[0] = _mm256_add_ps(acc[0], b0);
                acc[1] = _mm256_add_ps(acc[1], b1);
                if e.relu {
                    for v in acc.iter_mut() {
                        let negative = _mm256_cmp_ps::<_CMP_LT_OQ>(*v, zero);
                        *v = _mm256_andnot_ps(negative, *v);
                    }
                }
            }
        }
        for (r, acc) in acc.iter().enumerate() {
            let out = d.add((i0 + r) * p.n + j0);
            _mm256_storeu_ps(out, acc[0]);
            _mm256_storeu_ps(out.add(8), acc[1]);
        }
    }
}
