//! MLP forward and backward written out on the host, outside candle's autograd: the path of every learner's
//! update (SAC's, DDPG's, SACfD's, VPG's and PPO's).
//!
//! At the sparse-reach tables' size (64-64 networks, minibatch 64) one SAC update is ≈ 3 MFLOP, and under
//! candle most of its time was per-op cost: a tensor allocated per op and an autograd graph walked per loss
//! (`docs/performance.md`, "tag-agents: SAC update"). Here a forward keeps every layer's activations in
//! buffers reused from one step to the next, the backward of a layer is its ReLU mask, two products and a
//! column sum, and every product runs on the `gemm` kernels candle itself uses (AVX-512 where the CPU has
//! it). Parameters stay in candle [`Var`](candle_core::Var)s (checkpoints, Adam's moments and Polyak are
//! unchanged); a step reads them in place through [`Mlp::host`](crate::nn::Mlp::host) and hands its gradients
//! to [`Adam::step_clipped`](crate::nn::Adam::step_clipped), which writes them in place.
//!
//! The gradients equal candle's autograd over candle's own ops (matmul, bias, ReLU: code we did not write) on
//! the same losses, to round-off: tests here (one network) and in `sac/host.rs`, `ddpg/host.rs`,
//! `policy_gradient/host.rs` and `lfd.rs` (whole updates, against reference losses on candle that exist only
//! under `#[cfg(test)]`).

use std::ops::Range;

mod blocked;

pub use blocked::takes as blocked_takes;

use candle_core::{CpuStorage, Storage, StorageRef};
use gemm::{Parallelism, gemm};

/// One MLP's parameters read in place from the storage of its candle `Var`s (no copy): layer `l` maps
/// `sizes[l]` inputs to `sizes[l + 1]` outputs, with W_l of shape `[out, in]` (row-major, as in
/// [`Linear`](crate::nn::Linear)) and b_l of length `out`. ReLU follows every layer but the last. It holds a
/// read lock on each parameter: drop it before the optimiser writes them ([`Mlp::host`](crate::nn::Mlp::host)
/// makes one).
pub(crate) struct HostNet<'a> {
    pub(crate) sizes: Vec<usize>,
    /// W_0, b_0, W_1, b_1, …: each parameter's storage and the range of its elements there.
    pub(crate) params: Vec<(StorageRef<'a>, std::ops::Range<usize>)>,
}

/// Gradients shaped like a [`HostNet`]'s parameters.
#[derive(Debug, Default)]
pub(crate) struct NetGrads {
    pub(crate) w: Vec<Vec<f32>>,
    pub(crate) b: Vec<Vec<f32>>,
}

impl NetGrads {
    /// W, b, W, b, … in layer order: the order of [`Mlp::vars`](crate::nn::Mlp::vars).
    #[cfg(test)]
    pub(crate) fn slices(&self) -> impl Iterator<Item = &[f32]> {
        self.w
            .iter()
            .zip(&self.b)
            .flat_map(|(w, b)| [w.as_slice(), b.as_slice()])
    }

    /// The same, mutable (for clipping).
    pub(crate) fn slices_mut(&mut self) -> impl Iterator<Item = &mut [f32]> {
        self.w
            .iter_mut()
            .zip(&mut self.b)
            .flat_map(|(w, b)| [w.as_mut_slice(), b.as_mut_slice()])
    }
}

/// The activations of one forward pass of `rows` inputs: `h[0]` is the input, `h[l + 1]` the output of layer
/// `l` (after its ReLU on hidden layers); the backward reads them.
#[derive(Debug, Default)]
pub(crate) struct Acts {
    pub(crate) rows: usize,
    pub(crate) h: Vec<Vec<f32>>,
}

impl Acts {
    /// The network's output, `rows × out`.
    pub(crate) fn output(&self) -> &[f32] {
        self.h.last().map_or(&[], |h| h.as_slice())
    }

    /// The input buffer, sized for `rows × width`, for the caller to fill (then call [`HostNet::forward`]).
    pub(crate) fn input_mut(&mut self, rows: usize, width: usize) -> &mut [f32] {
        if self.h.is_empty() {
            self.h.push(Vec::new());
        }
        self.rows = rows;
        self.h[0].resize(rows * width, 0.0);
        &mut self.h[0]
    }
}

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
/// layers' and the heads') go to a register-blocked kernel of ours on AVX2 CPUs (`host/blocked.rs`), with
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

impl HostNet<'_> {
    /// Number of layers.
    pub(crate) fn depth(&self) -> usize {
        self.params.len() / 2
    }

    /// Parameter `i` (W_0, b_0, W_1, …). `Mlp::host` checked that each is contiguous `f32` on the CPU.
    fn param(&self, i: usize) -> &[f32] {
        match &*self.params[i].0 {
            Storage::Cpu(CpuStorage::F32(v)) => &v[self.params[i].1.clone()],
            _ => &[],
        }
    }

    /// W_l, `[out, in]` row-major.
    fn w(&self, l: usize) -> &[f32] {
        self.param(2 * l)
    }

    /// b_l.
    fn b(&self, l: usize) -> &[f32] {
        self.param(2 * l + 1)
    }

    /// The forward pass on the `acts.rows` inputs already in `acts.h[0]` ([`Acts::input_mut`]): layer by
    /// layer z = h Wᵀ + b, then ReLU on hidden layers ([`Epilogue`]).
    pub(crate) fn forward(&self, acts: &mut Acts) {
        let rows = acts.rows;
        let depth = self.depth();
        acts.h.resize_with(depth + 1, Vec::new);
        for l in 0..depth {
            let (fan_in, fan_out) = (self.sizes[l], self.sizes[l + 1]);
            let (done, rest) = acts.h.split_at_mut(l + 1);
            let (x, z) = (&done[l], &mut rest[0]);
            z.resize(rows * fan_out, 0.0);
            // Wᵀ(p, j) = W(j, p) = w[j·in + p]: row stride 1, column stride `in`.
            let epi = Epilogue {
                bias: self.b(l),
                relu: l + 1 < depth,
            };
            matmul_then(
                (rows, fan_out, fan_in),
                z,
                x,
                (fan_in, 1),
                self.w(l),
                (1, fan_in),
                Some(epi),
            );
        }
    }

    /// The backward pass from `g` = ∂L/∂(output) (`rows × out`) through the forward that filled `acts`. With
    /// `grads`, ∂L/∂W = gᵀ h and ∂L/∂b = column sums of g are written for every layer (not accumulated). With
    /// `input = Some(cols)`, `g` holds ∂L/∂x of those input columns (`rows × cols.len()`) on return; with
    /// `None` the first layer's input product is skipped and `g` is left as it came. Under ReLU, g is masked by
    /// the layer's output > 0 (candle's convention here, and PyTorch's: the derivative at exactly 0 is 0).
    /// `bufs` holds the layers' gradients on the way.
    pub(crate) fn backward(
        &self,
        acts: &Acts,
        g: &mut Vec<f32>,
        bufs: &mut BackwardBufs,
        grads: Option<&mut NetGrads>,
        input: Option<Range<usize>>,
    ) {
        self.backward_in(acts, None, g, bufs, grads, input);
    }

    /// ∂L/∂x of the input columns `cols` for the forward rows `rows` only (`g`: `rows.len() × out` on entry,
    /// `rows.len() × cols.len()` on return), no parameter gradients. Each row's input gradient depends on its
    /// own row alone (the products g W and the ReLU masks are row by row), so a row left out is one whose g is
    /// 0: its ∂x is exactly ±0 and adding it changes nothing. Every element is the same product chain as in
    /// [`backward`](Self::backward) over all rows, so the bits are the same, as long as gemm takes its packed
    /// path: with a single row it takes its matrix–vector path, which sums in another order, so give it two
    /// rows or more (a test pins the bits).
    pub(crate) fn input_grad_rows(
        &self,
        acts: &Acts,
        rows: &[usize],
        g: &mut Vec<f32>,
        bufs: &mut BackwardBufs,
        cols: Range<usize>,
    ) {
        self.backward_in(acts, Some(rows), g, bufs, None, Some(cols));
    }

    /// [`backward`](Self::backward) on the forward rows `sel` (all when `None`); `grads` needs all rows.
    fn backward_in(
        &self,
        acts: &Acts,
        sel: Option<&[usize]>,
        g: &mut Vec<f32>,
        bufs: &mut BackwardBufs,
        mut grads: Option<&mut NetGrads>,
        input: Option<Range<usize>>,
    ) {
        debug_assert!(sel.is_none() || grads.is_none(), "∂W needs every row");
        let rows = sel.map_or(acts.rows, <[usize]>::len);
        let depth = self.depth();
        if let Some(gr) = grads.as_deref_mut() {
            gr.w.resize_with(depth, Vec::new);
            gr.b.resize_with(depth, Vec::new);
        }
        // ∂L/∂(layer l's output) is `g` for the output layer; below it, `pre` before the layer's ReLU mask and
        // `post` after it, `len` values each.
        let BackwardBufs { pre, post } = bufs;
        let mut len = g.len();
        for l in (0..depth).rev() {
            let (fan_in, fan_out) = (self.sizes[l], self.sizes[l + 1]);
            if l + 1 < depth {
                let y = &acts.h[l + 1];
                // The mask is written into another buffer: masked in place, the compiler turns the loop into
                // a masked store of the zeros (`vmaskmovps`), microcoded on AMD Zen, where it cost 8 % of a
                // sparse-reach SAC step. A full store to another buffer cannot be one.
                let (t, gr) = (sized(post, len), &pre[..len]);
                // With parameter gradients, ∂b's column sums of the masked g are taken in the same pass.
                let db = grads.as_deref_mut().map(|gr| zeroed(&mut gr.b[l], fan_out));
                simd(
                    #[inline(always)]
                    || match (sel, db) {
                        (None, None) => mask(t, gr, y),
                        (None, Some(db)) => {
                            let pairs = t.chunks_exact_mut(fan_out).zip(gr.chunks_exact(fan_out));
                            for ((t, gr), y) in pairs.zip(y.chunks_exact(fan_out)) {
                                mask(t, gr, y);
                                column_sums(db, t);
                            }
                        }
                        (Some(sel), _) => {
                            let pairs = t.chunks_exact_mut(fan_out).zip(gr.chunks_exact(fan_out));
                            for ((t, gr), &i) in pairs.zip(sel) {
                                mask(t, gr, &y[i * fan_out..(i + 1) * fan_out]);
                            }
                        }
                    },
                );
            }
            let cur: &[f32] = if l + 1 == depth { &g[..] } else { &post[..len] };
            if let Some(gr) = grads.as_deref_mut() {
                // ∂W = gᵀ h: gᵀ(i, p) = g[p·out + i] (row stride 1, column stride `out`).
                let dw = &mut gr.w[l];
                dw.resize(fan_out * fan_in, 0.0);
                matmul(
                    (fan_out, fan_in, rows),
                    dw,
                    cur,
                    (1, fan_out),
                    &acts.h[l],
                    (fan_in, 1),
                );
                if l + 1 == depth {
                    // ∂b of the output layer (a hidden layer's was summed with its mask above).
                    let db = zeroed(&mut gr.b[l], fan_out);
                    simd(
                        #[inline(always)]
                        || {
                            cur.chunks_exact(fan_out)
                                .for_each(|row| column_sums(db, row))
                        },
                    );
                }
            }
            let cols = match (l, &input) {
                (0, None) => continue,
                (0, Some(cols)) => cols.clone(),
                _ => 0..fan_in,
            };
            // ∂x = g W, on the wanted columns of W (a column's chain of products is the same either way).
            len = rows * cols.len();
            matmul(
                (rows, cols.len(), fan_out),
                sized(pre, len),
                cur,
                (fan_out, 1),
                &self.w(l)[cols.start..],
                (fan_in, 1),
            );
        }
        if input.is_some() {
            g.clear();
            g.extend_from_slice(&pre[..len]);
        }
    }
}

/// A backward pass's two work buffers: a layer's gradient before its ReLU mask and after it. Each keeps its
/// largest size from one pass to the next and is overwritten, never zero-filled: a buffer that shrank and
/// grew again would be zeroed each time, a memset of a whole 256 × 256 layer per backward of the Hopper step.
#[derive(Debug, Default)]
pub(crate) struct BackwardBufs {
    pre: Vec<f32>,
    post: Vec<f32>,
}

/// The first `len` values of `v`, grown (never shrunk) to hold them.
fn sized(v: &mut Vec<f32>, len: usize) -> &mut [f32] {
    if v.len() < len {
        v.resize(len, 0.0);
    }
    &mut v[..len]
}

/// `t = g` where the layer's output `y` > 0, else 0 (ReLU's backward), element by element.
#[inline(always)]
fn mask(t: &mut [f32], g: &[f32], y: &[f32]) {
    for ((t, &gi), &y) in t.iter_mut().zip(g).zip(y) {
        *t = if y > 0.0 { gi } else { 0.0 };
    }
}

/// `acc += row` element by element: one row's share of ∂b = column sums of g, rows added in order from +0.
#[inline(always)]
fn column_sums(acc: &mut [f32], row: &[f32]) {
    for (a, &v) in acc.iter_mut().zip(row) {
        *a += v;
    }
}

/// `v` as `len` zeros (+0), its allocation reused.
fn zeroed(v: &mut Vec<f32>, len: usize) -> &mut [f32] {
    v.clear();
    v.resize(len, 0.0);
    v
}

/// Scales every gradient by `max_norm / (norm + 1e-6)` when their global L2 norm exceeds `max_norm`, as
/// [`clip_grad_norm`](crate::nn::clip_grad_norm) does on candle's gradients. Returns the norm before clipping.
pub(crate) fn clip_host(grads: &mut [&mut [f32]], max_norm: f64) -> f64 {
    let sq: f64 = grads
        .iter()
        .map(|g| g.iter().map(|&x| x * x).sum::<f32>() as f64)
        .sum();
    let norm = sq.sqrt();
    if norm > max_norm && norm.is_finite() {
        let scale = (max_norm / (norm + 1e-6)) as f32;
        for g in grads.iter_mut() {
            g.iter_mut().for_each(|x| *x *= scale);
        }
    }
    norm
}

/// Writes the rows `[a | b]` (`rows × (wa + wb)`) into `dst`: a critic's input [s, a].
pub(crate) fn concat_rows(dst: &mut [f32], a: &[f32], wa: usize, b: &[f32], wb: usize) {
    for ((d, ra), rb) in dst
        .chunks_exact_mut(wa + wb)
        .zip(a.chunks_exact(wa))
        .zip(b.chunks_exact(wb))
    {
        d[..wa].copy_from_slice(ra);
        d[wa..].copy_from_slice(rb);
    }
}

/// The weight of min(q1, q2)'s gradient on each side, as candle's `minimum` backward gives it: 1 to the
/// smaller, 0 to the larger, ½ to each on a tie.
pub(crate) fn min_split(q1: f32, q2: f32) -> (f32, f32) {
    if q1 < q2 {
        (1.0, 0.0)
    } else if q2 < q1 {
        (0.0, 1.0)
    } else {
        (0.5, 0.5)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::nn::Mlp;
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
            let (mut g, mut tmp, mut grads) =
                (c.clone(), BackwardBufs::default(), NetGrads::default());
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
                if n % 16 == 0
                    && is_x86_feature_detected!("avx2")
                    && is_x86_feature_detected!("fma")
                {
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

    /// `n` values drawn uniformly from [−2, 2).
    fn uniform(n: usize, rng: &mut ChaCha8Rng) -> Vec<f32> {
        (0..n).map(|_| rng.random_range(-2.0f32..2.0)).collect()
    }

    fn bits_equal(a: &[f32], b: &[f32]) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
    }

    /// Each host gradient in `got` against candle's gradient of the matching parameter in `store`.
    pub(crate) fn assert_grads_close<'a>(
        vars: impl IntoIterator<Item = candle_core::Var>,
        got: impl Iterator<Item = &'a [f32]>,
        store: &candle_core::backprop::GradStore,
        what: &str,
    ) {
        let mut n = 0;
        for (var, got) in vars.into_iter().zip(got) {
            let want = store
                .get(var.as_tensor())
                .expect("candle has a gradient for it");
            assert_close(got, &want.flatten_all().unwrap().to_vec1().unwrap(), what);
            n += 1;
        }
        assert!(n > 0, "{what}: no gradients compared");
    }

    /// |got − want| ≤ 1e-4 · (1 + max |want|) element by element (f32 products of up to 256 terms summed in
    /// another order).
    pub(crate) fn assert_close(got: &[f32], want: &[f32], what: &str) {
        assert_eq!(got.len(), want.len(), "{what}: lengths");
        let scale = 1.0 + want.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        for (i, (a, b)) in got.iter().zip(want).enumerate() {
            assert!(
                (a - b).abs() <= 1e-4 * scale,
                "{what}[{i}]: host {a} vs candle {b} (scale {scale})"
            );
        }
    }
}
