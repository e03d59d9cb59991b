//! The two inner loops of a prediction, with run-time dispatch to AVX2 + FMA where the CPU has them.
//!
//! Each loop is written once, generically, and compiled twice: for the baseline target and inside a
//! `#[target_feature(enable = "avx2,fma")]` wrapper. Results agree to rounding (FMA fuses a multiply-add).

use crate::points::Points;

/// Whether the AVX2 + FMA versions may be used on this CPU.
#[inline]
fn has_avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[inline(always)]
fn fmadd<const FMA: bool>(a: f64, b: f64, c: f64) -> f64 {
    if FMA { a.mul_add(b, c) } else { a * b + c }
}

/// Dot product with 8 independent accumulators (vectorisable without re-association by the compiler).
#[inline(always)]
fn dot_generic<const FMA: bool>(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 8];
    let ca = a.chunks_exact(8);
    let cb = b.chunks_exact(8);
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            acc[k] = fmadd::<FMA>(x[k], y[k], acc[k]);
        }
    }
    let mut s = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for (x, y) in ra.iter().zip(rb) {
        s = fmadd::<FMA>(*x, *y, s);
    }
    s
}

/// Forward substitution L v = b in place, with L lower triangular packed row by row.
#[inline(always)]
fn forward_sub_generic<const FMA: bool>(l_packed: &[f64], b: &mut [f64]) {
    let n = b.len();
    let mut base = 0;
    for i in 0..n {
        let row = &l_packed[base..base + i + 1];
        let s = dot_generic::<FMA>(&row[..i], &b[..i]);
        b[i] = (b[i] - s) / row[i];
        base += i + 1;
    }
}

#[inline(always)]
fn cross_r2_generic<const FMA: bool>(pts: &Points, q: &[f64], inv_l: &[f64], out: &mut [f64]) {
    out.fill(0.0);
    for (d, &qd) in q.iter().enumerate() {
        let s = if inv_l.len() == 1 { inv_l[0] } else { inv_l[d] };
        let (col, qs) = (pts.col(d), qd * s);
        for (o, &x) in out.iter_mut().zip(col) {
            let t = fmadd::<FMA>(x, s, -qs);
            *o = fmadd::<FMA>(t, t, *o);
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn forward_sub_avx2(l_packed: &[f64], b: &mut [f64]) {
    forward_sub_generic::<true>(l_packed, b)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn cross_r2_avx2(pts: &Points, q: &[f64], inv_l: &[f64], out: &mut [f64]) {
    cross_r2_generic::<true>(pts, q, inv_l, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn dot_avx2(a: &[f64], b: &[f64]) -> f64 {
    dot_generic::<true>(a, b)
}

/// a · b.
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if has_avx2_fma() {
        // SAFETY: the CPU supports AVX2 and FMA (checked above).
        return unsafe { dot_avx2(a, b) };
    }
    dot_generic::<false>(a, b)
}

/// Solves L v = b in place (L lower triangular, packed row by row, n(n+1)/2 entries).
pub fn forward_sub(l_packed: &[f64], b: &mut [f64]) {
    debug_assert_eq!(l_packed.len(), b.len() * (b.len() + 1) / 2);
    #[cfg(target_arch = "x86_64")]
    if has_avx2_fma() {
        // SAFETY: the CPU supports AVX2 and FMA (checked above).
        return unsafe { forward_sub_avx2(l_packed, b) };
    }
    forward_sub_generic::<false>(l_packed, b)
}

/// out_i = Σ_d ((x_id − q_d)/l_d)², the squared scaled distances from q to every point
/// (`inv_l` has one entry, isotropic, or one per dimension).
pub fn cross_r2(pts: &Points, q: &[f64], inv_l: &[f64], out: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if has_avx2_fma() {
        // SAFETY: the CPU supports AVX2 and FMA (checked above).
        return unsafe { cross_r2_avx2(pts, q, inv_l, out) };
    }
    cross_r2_generic::<false>(pts, q, inv_l, out)
}
