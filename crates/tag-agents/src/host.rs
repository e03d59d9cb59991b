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
//! `policy_gradient/host.rs` and `lfd/sacfd.rs` (whole updates, against reference losses on candle that exist only
//! under `#[cfg(test)]`).

use std::ops::Range;

use crate::error::{AgentError, Result};
use crate::kernels::{Epilogue, matmul, matmul_then, simd};
use crate::nn::Mlp;
use candle_core::{CpuStorage, Storage, StorageRef};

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

impl Mlp {
    /// The parameters read in place for the host kernels of `host.rs` (no copy): a read lock on each, held
    /// until the view is dropped. `Err` unless every parameter is contiguous `f32` on the CPU.
    pub(crate) fn host(&self) -> Result<HostNet<'_>> {
        let mut params = Vec::with_capacity(2 * self.layers.len());
        for var in self.layers.iter().flat_map(|l| [&l.weight, &l.bias]) {
            let (st, layout) = var.as_tensor().storage_and_layout();
            let range = match (&*st, layout.contiguous_offsets()) {
                (Storage::Cpu(CpuStorage::F32(_)), Some((a, b))) => a..b,
                _ => {
                    return Err(AgentError::InvalidConfig {
                        name: "network parameters",
                        value: format!("{:?} {:?}", var.dtype(), var.device()),
                        hint: "the host kernels need contiguous f32 parameters on the CPU",
                    });
                }
            };
            params.push((st, range));
        }
        Ok(HostNet {
            sizes: self.sizes(),
            params,
        })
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

/// The input gradient ∇ₓf of a one-output network at each forward row, with the layers' masked gradients
/// that its own backward reads: a gradient penalty on ‖∇ₓf‖ is a loss on it, whose gradient to the weights is a
/// second backward (GAIL's discriminator, `lfd/adversarial/host.rs`).
#[derive(Debug, Default)]
pub(crate) struct InputGrad {
    /// s_l = ∂f/∂(layer l's output) after its ReLU mask, `rows × out_l` (the output layer's: ones).
    s: Vec<Vec<f32>>,
    /// ∇ₓf, `rows × in`.
    pub(crate) g: Vec<f32>,
}

impl HostNet<'_> {
    /// ∇ₓf per row of the forward that filled `acts`, for a network with one output: from s = 1 at the output,
    /// g ← s_l W_l layer by layer down, masked by each hidden layer's output > 0. The ReLU masks are constants of
    /// x almost everywhere, so g is linear in every W_l and constant in every b_l.
    pub(crate) fn input_gradient(&self, acts: &Acts, ig: &mut InputGrad) {
        let (rows, depth) = (acts.rows, self.depth());
        debug_assert_eq!(self.sizes[depth], 1, "one output");
        ig.s.resize_with(depth, Vec::new);
        zeroed(&mut ig.s[depth - 1], rows).fill(1.0);
        for l in (0..depth).rev() {
            let fan_in = self.sizes[l];
            let fan_out = self.sizes[l + 1];
            // t = s_l W_l (`rows × in_l`), W_l(p, j) = w[p·in + j].
            let (below, above) = ig.s.split_at_mut(l);
            let t = if l == 0 { &mut ig.g } else { &mut below[l - 1] };
            t.resize(rows * fan_in, 0.0);
            matmul(
                (rows, fan_in, fan_out),
                t,
                &above[0],
                (fan_out, 1),
                self.w(l),
                (fan_in, 1),
            );
            if l > 0 {
                let y = &acts.h[l];
                simd(
                    #[inline(always)]
                    || {
                        t.iter_mut()
                            .zip(y)
                            .for_each(|(t, &y)| *t = if y > 0.0 { *t } else { 0.0 })
                    },
                );
            }
        }
    }

    /// The gradient of a loss on ∇ₓf to the weights, from `g_bar` = ∂L/∂(∇ₓf) (`rows × in`) and the
    /// [`input_gradient`](Self::input_gradient) `ig` it was taken from: with u_0 = ḡ, ∂W_l = s_lᵀ u_l and
    /// u_{l+1} = (u_l W_lᵀ) masked by layer l's output > 0, layer by layer up. Written into `grads` (not
    /// accumulated); every ∂b is 0.
    pub(crate) fn input_gradient_backward(
        &self,
        acts: &Acts,
        ig: &InputGrad,
        g_bar: &[f32],
        bufs: &mut BackwardBufs,
        grads: &mut NetGrads,
    ) {
        let (rows, depth) = (acts.rows, self.depth());
        grads.w.resize_with(depth, Vec::new);
        grads.b.resize_with(depth, Vec::new);
        let BackwardBufs { pre, post } = bufs;
        let u = sized(pre, g_bar.len());
        u.copy_from_slice(g_bar);
        for l in 0..depth {
            let (fan_in, fan_out) = (self.sizes[l], self.sizes[l + 1]);
            let u: &[f32] = if l % 2 == 0 {
                &pre[..rows * fan_in]
            } else {
                &post[..rows * fan_in]
            };
            // ∂W_l = s_lᵀ u_l: s_lᵀ(i, p) = s_l[p·out + i].
            let dw = &mut grads.w[l];
            dw.resize(fan_out * fan_in, 0.0);
            matmul(
                (fan_out, fan_in, rows),
                dw,
                &ig.s[l],
                (1, fan_out),
                u,
                (fan_in, 1),
            );
            zeroed(&mut grads.b[l], fan_out);
            if l + 1 == depth {
                break;
            }
            // u_{l+1} = (u_l W_lᵀ) ⊙ 1{h_{l+1} > 0}: W_lᵀ(p, j) = w[j·in + p].
            let (src, dst) = if l % 2 == 0 {
                (&pre[..], &mut *post)
            } else {
                (&post[..], &mut *pre)
            };
            let next = sized(dst, rows * fan_out);
            matmul(
                (rows, fan_out, fan_in),
                next,
                &src[..rows * fan_in],
                (fan_in, 1),
                self.w(l),
                (1, fan_in),
            );
            let y = &acts.h[l + 1];
            simd(
                #[inline(always)]
                || {
                    next.iter_mut()
                        .zip(y)
                        .for_each(|(t, &y)| *t = if y > 0.0 { *t } else { 0.0 })
                },
            );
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

/// ∂ clamp(x, lo, hi)/∂x as candle's `maximum`/`minimum` backward gives it: 1 inside, 0 outside, ½ on a bound
/// (PPO's clipped ratio, SAC's clamped log σ).
#[inline]
pub(crate) fn clamp_slope(x: f32, lo: f32, hi: f32) -> f32 {
    if x > lo && x < hi {
        1.0
    } else if x == lo || x == hi {
        0.5
    } else {
        0.0
    }
}

/// The weight of min(q1, q2)'s gradient on each side, as candle's `minimum` backward gives it: 1 to the
/// smaller, 0 to the larger, ½ to each on a tie.
#[inline]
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
pub(crate) mod tests;
