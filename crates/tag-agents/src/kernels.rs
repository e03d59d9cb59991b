//! The host kernels: the matrix products every host step runs (on `gemm`, the kernels candle itself uses, or
//! for shallow products on AVX2 CPUs the register-blocked kernel of `kernels/blocked.rs`, with gemm's bits),
//! their epilogues, and the SIMD dispatch of the element-wise loops. Public only for the measurements that time
//! them (the bench's matmul floor in `benches/sac_update.rs`, `examples/matmul_kernels_vs_gemm.rs`): not a
//! stable API.

use gemm::{Parallelism, gemm};

mod blocked;

pub use blocked::takes as blocked_takes;

/// Runs `f` compiled for the best instruction set of this CPU (AVX-512, AVX2 or the x86-64 baseline), so that
/// the element-wise loops written inside it vectorise. Only element-wise arithmetic goes through here, and Rust
/// never fuses a multiply and an add on its own, so every instruction set gives the same bits.
#[inline(always)]
pub(crate) fn simd<R>(f: impl FnOnce() -> R) -> R {
    pulp::Arch::new().dispatch(f)
}

/// What a layer's forward does to its product before the next layer reads it: z + b (b one value per output
/// column), then ReLU when `relu` (`v < 0 → 0`, so a NaN stays a NaN and is reported as a non-finite loss).
#[derive(Clone, Copy, Debug)]
pub struct Epilogue<'a> {
    pub bias: &'a [f32],
    pub relu: bool,
}

impl Epilogue<'_> {
    /// The epilogue as one pass over a stored product `z` (rows of `bias.len()` values).
    fn apply(self, z: &mut [f32]) {
        let Epilogue { bias, relu } = self;
        simd(
            #[inline(always)]
            || {
                for row in z.chunks_exact_mut(bias.len()) {
                    for (v, &bj) in row.iter_mut().zip(bias) {
                        let y = *v + bj;
                        *v = if relu && y < 0.0 { 0.0 } else { y };
                    }
                }
            },
        );
    }
}

/// `dst = A · B` for `dst` of `m × n` (row-major, overwritten), A of `m × k` with A(i, p) = `a[i·a_rs + p·a_cs]`
/// and B of `k × n` with B(p, j) = `b[p·b_rs + j·b_cs]`: transposed operands are strides, never copies.
/// Single-threaded (`Parallelism::None`): at these sizes a second thread costs more than it brings, and the
/// result cannot depend on the thread count. Shallow products (k ≤ 64: the sparse-reach networks', the first
/// layers' and the heads') go to a register-blocked kernel of ours on AVX2 CPUs (`kernels/blocked.rs`), with
/// gemm's bits.
///
/// # Panics
/// On an empty or undersized operand (every caller sizes them from the network's shapes).
pub fn matmul(
    shape: (usize, usize, usize),
    dst: &mut [f32],
    a: &[f32],
    a_strides: (usize, usize),
    b: &[f32],
    b_strides: (usize, usize),
) {
    matmul_then(shape, dst, a, a_strides, b, b_strides, None);
}

/// [`matmul`], then the epilogue `epi` on dst: inside the blocked kernel's tiles where it runs (no second pass
/// over dst, the same bits), else as a pass after gemm.
#[allow(clippy::too_many_arguments)]
pub fn matmul_then(
    (m, n, k): (usize, usize, usize),
    dst: &mut [f32],
    a: &[f32],
    (a_rs, a_cs): (usize, usize),
    b: &[f32],
    (b_rs, b_cs): (usize, usize),
    epi: Option<Epilogue>,
) {
    let last = |rows: usize, cols: usize, rs: usize, cs: usize| (rows - 1) * rs + (cols - 1) * cs;
    assert!(m > 0 && n > 0 && k > 0, "matmul: empty operand");
    assert_eq!(dst.len(), m * n, "matmul: destination size");
    assert!(
        a.len() > last(m, k, a_rs, a_cs),
        "matmul: left operand size"
    );
    assert!(
        b.len() > last(k, n, b_rs, b_cs),
        "matmul: right operand size"
    );
    if let Some(e) = epi {
        assert_eq!(e.bias.len(), n, "matmul: one bias per output column");
    }
    if blocked::takes((m, n, k), a_cs, b_rs) {
        // SAFETY: `takes` checked the CPU, the asserts above the operands' extents.
        unsafe { blocked::matmul((m, n, k), dst, a, (a_rs, a_cs), b, (b_rs, b_cs), epi) };
    } else {
        // SAFETY: as the asserts above.
        unsafe { gemm_product((m, n, k), dst, a, (a_rs, a_cs), b, (b_rs, b_cs)) };
        if let Some(e) = epi {
            e.apply(dst);
        }
    }
}

/// The product of [`matmul`] on gemm.
///
/// # Safety
/// Every index the strides address in A (m × k), B (k × n) and dst (m × n contiguous rows) is inside its
/// slice ([`matmul`]'s asserts); `dst` is borrowed mutably, so it aliases neither operand.
pub unsafe fn gemm_product(
    (m, n, k): (usize, usize, usize),
    dst: &mut [f32],
    a: &[f32],
    (a_rs, a_cs): (usize, usize),
    b: &[f32],
    (b_rs, b_cs): (usize, usize),
) {
    // SAFETY: this function's contract.
    unsafe {
        gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            n as isize,
            false,
            a.as_ptr(),
            a_cs as isize,
            a_rs as isize,
            b.as_ptr(),
            b_cs as isize,
            b_rs as isize,
            0.0,
            1.0,
            false,
            false,
            false,
            Parallelism::None,
        );
    }
}

#[cfg(test)]
mod tests;
