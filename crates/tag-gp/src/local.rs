//! A local teacher model (the paper's future work, Section VI: "it may be necessary to introduce the local
//! Gaussian process"): the demonstrations are partitioned by a k-d tree into leaves of at most `leaf_size`
//! points (neighbouring leaves overlap), each leaf holds an exact multi-output GP (eqs. 9–14) on its own points, and the advice for s comes
//! from the leaf that contains s. One advice then costs a tree descent plus one exact prediction on ≤
//! `leaf_size` points, whatever the number n of demonstrations; the exact model costs O(n²) per advice.
//!
//! Decisions, and why:
//! * **One set of hyperparameters for every leaf**, fitted by eq. 12 on at most `fit_points` points (all of
//!   them when n ≤ `fit_points`, otherwise a seeded uniform subsample): a leaf's few points would fit
//!   length-scales poorly, and the teacher's σ²(s) must mean the same thing everywhere, since eq. 16 compares
//!   it with one T_gp.
//! * **Splits in the kernel's own metric**: each split is at the median of the dimension with the widest spread
//!   divided by its length-scale (the smallest over the action components), so leaves are compact where the
//!   kernel is sensitive.
//! * **A state is advised by its leaf only**, and a leaf's GP also holds the `overlap` points nearest to each of
//!   its splits on the other side, so the points just across a border still count. Beyond them the points are
//!   ignored, so σ²(s) is never below the exact GP's (the teacher is less confident, never more: a GP's
//!   variance can only fall when points are added), and f(s) may jump at a border. When n ≤ `leaf_size` there is one leaf and
//!   the model is the exact model, bit for bit.

use nalgebra::DMatrix;
use rand::SeedableRng;
use rand::seq::index::sample;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{GpError, Result};
use crate::gp::{ExactGp, GpParams};
use crate::kernel::StationaryKernel;
use crate::multi::{MultiOutputGp, OutputMode, TeacherWorkspace};
use crate::options::Noise;
use crate::points::Points;

/// How a [`LocalGp`] partitions the demonstrations and fits its hyperparameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LocalConfig {
    /// The most points in one leaf (one exact GP each); ≥ 2.
    pub leaf_size: usize,
    /// Points each side of a split lends the other (the nearest to the split in its dimension), so that a leaf's
    /// GP also sees the points just across each of its borders; < `leaf_size / 2`.
    pub overlap: usize,
    /// The most points the hyperparameters are fitted on (a seeded subsample of a larger set); ≥ 2.
    pub fit_points: usize,
    /// Seed of the subsample.
    pub seed: u64,
}

impl Default for LocalConfig {
    fn default() -> Self {
        Self {
            leaf_size: 128,
            overlap: 32,
            fit_points: 1000,
            seed: 0,
        }
    }
}

impl LocalConfig {
    /// Checks the fields (`leaf_size` ≥ 2, `fit_points` ≥ 2, `overlap` < `leaf_size / 2`): what a fit would
    /// refuse, for a caller that wants to refuse it before any work starts.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("leaf_size", self.leaf_size),
            ("fit_points", self.fit_points),
        ] {
            if v < 2 {
                return Err(GpError::InvalidHyperparameter {
                    name: name.into(),
                    value: v as f64,
                    hint: "a local GP needs at least 2 points per leaf and per hyperparameter fit",
                });
            }
            // Each leaf and the hyperparameter fit are exact GPs.
            if v > crate::options::MAX_EXACT_POINTS {
                return Err(GpError::InvalidHyperparameter {
                    name: name.into(),
                    value: v as f64,
                    hint: "at most 4096 (MAX_EXACT_POINTS): each leaf and the hyperparameter fit are exact GPs",
                });
            }
        }
        if 2 * self.overlap >= self.leaf_size {
            return Err(GpError::InvalidHyperparameter {
                name: "overlap".into(),
                value: self.overlap as f64,
                hint: "the points lent across a split must be fewer than half of leaf_size",
            });
        }
        Ok(())
    }
}

#[derive(Clone, Debug)]
enum Node {
    /// Go to `left` when s[dim] < threshold, else to `right`.
    Split {
        dim: usize,
        threshold: f64,
        left: usize,
        right: usize,
    },
    /// The index of a leaf model.
    Leaf(usize),
}

/// The local teacher model: a k-d tree over the demonstrations with one exact multi-output GP per leaf, all
/// sharing one set of fitted hyperparameters.
#[derive(Clone, Debug)]
pub struct LocalGp {
    config: LocalConfig,
    /// The model the hyperparameters were fitted with (on ≤ `fit_points` points).
    hyper: MultiOutputGp<StationaryKernel>,
    nodes: Vec<Node>,
    leaves: Vec<MultiOutputGp<StationaryKernel>>,
}

impl LocalGp {
    /// Fits the hyperparameters on ≤ `config.fit_points` of the states `x` (n × dim) and actions `y` (n × m),
    /// then builds the tree and one exact GP per leaf at those hyperparameters.
    pub fn fit(
        params: &GpParams<StationaryKernel>,
        mode: OutputMode,
        x: &DMatrix<f64>,
        y: &DMatrix<f64>,
        config: LocalConfig,
    ) -> Result<Self> {
        config.validate()?;
        let n = x.nrows();
        if y.nrows() != n {
            return Err(GpError::DimensionMismatch {
                what: "rows of actions vs rows of states",
                expected: n,
                got: y.nrows(),
            });
        }
        if n == 0 {
            return Err(GpError::EmptyData);
        }
        // Step 1: the hyperparameters, on all points or a seeded subsample.
        let hyper = if n <= config.fit_points {
            MultiOutputGp::fit(params, mode, x, y)?
        } else {
            let mut rows = sample(
                &mut ChaCha8Rng::seed_from_u64(config.seed),
                n,
                config.fit_points,
            )
            .into_vec();
            rows.sort_unstable();
            MultiOutputGp::fit(params, mode, &x.select_rows(&rows), &y.select_rows(&rows))?
        };
        // One leaf holding every point used for the fit: the exact model itself.
        if n <= config.leaf_size && n <= config.fit_points {
            return Ok(Self {
                config,
                nodes: vec![Node::Leaf(0)],
                leaves: vec![hyper.clone()],
                hyper,
            });
        }
        // Step 2: the tree, splitting in the kernel's metric.
        let dim = x.ncols();
        let inv_scale = inverse_scales(&hyper, dim);
        let mut model = Self {
            config,
            hyper,
            nodes: Vec::new(),
            leaves: Vec::new(),
        };
        let mut idx: Vec<usize> = (0..n).collect();
        model.build(x, y, &inv_scale, &mut idx)?;
        Ok(model)
    }

    /// Builds the subtree of the points `idx`; returns its node index.
    fn build(
        &mut self,
        x: &DMatrix<f64>,
        y: &DMatrix<f64>,
        inv_scale: &[f64],
        idx: &mut [usize],
    ) -> Result<usize> {
        let at = self.nodes.len();
        if idx.len() <= self.config.leaf_size {
            self.nodes.push(Node::Leaf(self.leaves.len()));
            let leaf = self.leaf(x, y, idx)?;
            self.leaves.push(leaf);
            return Ok(at);
        }
        // The dimension of widest scaled spread; its median splits the points in two halves.
        let spread = |d: usize| {
            let (lo, hi) = idx
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &i| {
                    (lo.min(x[(i, d)]), hi.max(x[(i, d)]))
                });
            (hi - lo) * inv_scale[d]
        };
        let dim = (0..x.ncols())
            .max_by(|&a, &b| spread(a).total_cmp(&spread(b)))
            .unwrap_or(0);
        idx.sort_by(|&a, &b| x[(a, dim)].total_cmp(&x[(b, dim)]).then(a.cmp(&b)));
        let mid = idx.len() / 2;
        let threshold = x[(idx[mid], dim)];
        self.nodes.push(Node::Leaf(usize::MAX)); // replaced below, once the children exist
        // Each side with the `overlap` points of the other side nearest to the split (fewer than half of a
        // node larger than leaf_size, so each child is smaller than its parent).
        let k = self.config.overlap;
        let mut lo = idx[..mid + k].to_vec();
        let mut hi = idx[mid - k..].to_vec();
        let left = self.build(x, y, inv_scale, &mut lo)?;
        let right = self.build(x, y, inv_scale, &mut hi)?;
        self.nodes[at] = Node::Split {
            dim,
            threshold,
            left,
            right,
        };
        Ok(at)
    }

    /// The exact model of one leaf at the shared hyperparameters (no optimisation).
    fn leaf(
        &self,
        x: &DMatrix<f64>,
        y: &DMatrix<f64>,
        idx: &[usize],
    ) -> Result<MultiOutputGp<StationaryKernel>> {
        let pts = Points::from_matrix(&x.select_rows(idx));
        let ys = y.select_rows(idx);
        let gps = self
            .hyper
            .gps()
            .iter()
            .enumerate()
            .map(|(c, g)| {
                // Per-output mode: component c's GP on column c; shared mode: one GP on every column.
                let cols: Vec<usize> = match self.hyper.mode() {
                    OutputMode::PerOutput => vec![c],
                    OutputMode::Shared => (0..ys.ncols()).collect(),
                };
                let targets: Vec<f64> = cols
                    .iter()
                    .flat_map(|&k| ys.column(k).iter().copied().collect::<Vec<_>>())
                    .collect();
                ExactGp::from_parts(
                    g.kernel().clone(),
                    g.noise(),
                    Noise::Fixed(g.noise()),
                    pts.clone(),
                    targets,
                    cols.len(),
                )
            })
            .collect::<Result<Vec<_>>>()?;
        MultiOutputGp::from_gps(self.hyper.mode(), gps)
    }

    /// The leaf model whose region holds `s`.
    pub fn leaf_of(&self, s: &[f64]) -> Result<&MultiOutputGp<StationaryKernel>> {
        if s.len() != self.dim() {
            return Err(GpError::DimensionMismatch {
                what: "state",
                expected: self.dim(),
                got: s.len(),
            });
        }
        let mut at = 0;
        loop {
            match self.nodes[at] {
                Node::Split {
                    dim,
                    threshold,
                    left,
                    right,
                } => at = if s[dim] < threshold { left } else { right },
                Node::Leaf(l) => return Ok(&self.leaves[l]),
            }
        }
    }

    /// Advice for one state from its leaf: f(s) into `mean`, every Var_i(s) into `variances`; returns σ²(s)
    /// (eq. 14).
    pub fn advise_into(
        &self,
        s: &[f64],
        ws: &mut TeacherWorkspace,
        mean: &mut [f64],
        variances: &mut [f64],
    ) -> Result<f64> {
        self.leaf_of(s)?.advise_into(s, ws, mean, variances)
    }

    /// [`MultiOutputGp::advise_gated`] on the leaf of `s`.
    pub fn advise_gated(
        &self,
        s: &[f64],
        t_gp: f64,
        ws: &mut TeacherWorkspace,
        mean: &mut [f64],
        variances: &mut [f64],
    ) -> Result<f64> {
        self.leaf_of(s)?.advise_gated(s, t_gp, ws, mean, variances)
    }

    /// The model the shared hyperparameters were fitted with.
    pub fn hyperparameter_model(&self) -> &MultiOutputGp<StationaryKernel> {
        &self.hyper
    }

    /// The partition's configuration.
    pub fn config(&self) -> LocalConfig {
        self.config
    }

    /// The number of leaves.
    pub fn n_leaves(&self) -> usize {
        self.leaves.len()
    }

    /// State dimension.
    pub fn dim(&self) -> usize {
        self.hyper.dim()
    }

    /// Action dimension m.
    pub fn n_outputs(&self) -> usize {
        self.hyper.n_outputs()
    }
}

/// 1 / l_d per state dimension, l_d the smallest length-scale of dimension d over the component GPs.
fn inverse_scales(model: &MultiOutputGp<StationaryKernel>, dim: usize) -> Vec<f64> {
    let mut l = vec![f64::INFINITY; dim];
    for g in model.gps() {
        let ls = g.kernel().length_scales();
        for (d, v) in l.iter_mut().enumerate() {
            *v = v.min(if ls.len() == 1 { ls[0] } else { ls[d] });
        }
    }
    l.into_iter().map(|v| 1.0 / v).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::options::FitOptions;

    fn data(n: usize, seed: u64) -> (DMatrix<f64>, DMatrix<f64>) {
        use rand::Rng;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let x = DMatrix::from_fn(n, 2, |_, _| rng.random_range(-1.0..1.0));
        let y = DMatrix::from_fn(n, 2, |i, c| {
            (2.0 * x[(i, 0)] + c as f64).sin() * (1.5 * x[(i, 1)]).cos()
        });
        (x, y)
    }

    fn params() -> GpParams<StationaryKernel> {
        GpParams::new(StationaryKernel::squared_exponential(0.5).unwrap())
            .noise(Noise::Fixed(1e-4))
            .fit_options(FitOptions {
                optimize: false,
                ..FitOptions::default()
            })
    }

    /// With n ≤ leaf_size the local model is the exact model, bit for bit.
    #[test]
    fn one_leaf_is_the_exact_model() {
        let (x, y) = data(60, 1);
        let exact = MultiOutputGp::fit(&params(), OutputMode::PerOutput, &x, &y).unwrap();
        let local = LocalGp::fit(
            &params(),
            OutputMode::PerOutput,
            &x,
            &y,
            LocalConfig::default(),
        )
        .unwrap();
        assert_eq!(local.n_leaves(), 1);
        let (mut ws, mut m1, mut v1, mut m2, mut v2) = (
            TeacherWorkspace::default(),
            [0.0; 2],
            [0.0; 2],
            [0.0; 2],
            [0.0; 2],
        );
        for q in [[0.1, -0.3], [0.9, 0.9], [3.0, -2.0]] {
            let a = exact.advise_into(&q, &mut ws, &mut m1, &mut v1).unwrap();
            let b = local.advise_into(&q, &mut ws, &mut m2, &mut v2).unwrap();
            assert_eq!((a.to_bits(), m1, v1), (b.to_bits(), m2, v2));
        }
    }

    /// Without overlap, leaves hold at most leaf_size points and every point exactly once; with it, leaves
    /// still hold at most leaf_size points and every point at least once. Inside the data the local mean is
    /// close to the exact one and its σ² is never below the exact σ² (fewer points, never more confidence).
    #[test]
    fn leaves_partition_the_points_and_advice_tracks_the_exact_model() {
        let (x, y) = data(1200, 2);
        let cfg = LocalConfig {
            leaf_size: 100,
            overlap: 0,
            fit_points: 2000,
            seed: 0,
        };
        for mode in [OutputMode::PerOutput, OutputMode::Shared] {
            let local = LocalGp::fit(&params(), mode, &x, &y, cfg).unwrap();
            let sizes: Vec<usize> = local.leaves.iter().map(|l| l.gps()[0].n_train()).collect();
            assert!(sizes.iter().all(|&s| (50..=100).contains(&s)), "{sizes:?}");
            assert_eq!(sizes.iter().sum::<usize>(), 1200);
            let lapped =
                LocalGp::fit(&params(), mode, &x, &y, LocalConfig { overlap: 25, ..cfg }).unwrap();
            let sizes: Vec<usize> = lapped.leaves.iter().map(|l| l.gps()[0].n_train()).collect();
            assert!(sizes.iter().all(|&s| s <= 100), "{sizes:?}");
            assert!(sizes.iter().sum::<usize>() > 1200);
            let exact = MultiOutputGp::fit(&params(), mode, &x, &y).unwrap();
            let (q, _) = data(300, 3);
            let mut worst_mean: f64 = 0.0;
            for i in 0..q.nrows() {
                let s = [q[(i, 0)] * 0.9, q[(i, 1)] * 0.9];
                let a = exact.advise(&s).unwrap();
                let b = local.leaf_of(&s).unwrap().advise(&s).unwrap();
                assert!(b.sigma2 >= a.sigma2 - 1e-12, "{} < {}", b.sigma2, a.sigma2);
                for (u, v) in a.mean.iter().zip(&b.mean) {
                    worst_mean = worst_mean.max((u - v).abs());
                }
            }
            assert!(worst_mean < 0.05, "{mode:?}: worst |Δf| = {worst_mean}");
        }
    }

    /// A larger set than `fit_points` is fitted on a seeded subsample: same seed, same model; bad configs are
    /// errors naming the field.
    #[test]
    fn subsample_is_seeded_and_config_is_checked() {
        let (x, y) = data(400, 4);
        let fitted = GpParams::new(StationaryKernel::squared_exponential(0.5).unwrap())
            .noise(Noise::Fixed(1e-4))
            .fit_options(FitOptions {
                max_iters: 20,
                ..FitOptions::default()
            });
        let cfg = LocalConfig {
            leaf_size: 64,
            overlap: 16,
            fit_points: 100,
            seed: 7,
        };
        let a = LocalGp::fit(&fitted, OutputMode::Shared, &x, &y, cfg).unwrap();
        let b = LocalGp::fit(&fitted, OutputMode::Shared, &x, &y, cfg).unwrap();
        assert_eq!(a.hyperparameter_model().gps()[0].n_train(), 100);
        assert_eq!(
            a.hyperparameter_model().gps()[0].theta(),
            b.hyperparameter_model().gps()[0].theta()
        );
        let s = [0.2, 0.4];
        assert_eq!(
            a.leaf_of(&s).unwrap().advise(&s).unwrap(),
            b.leaf_of(&s).unwrap().advise(&s).unwrap()
        );
        for bad in [
            LocalConfig {
                leaf_size: 1,
                ..cfg
            },
            LocalConfig {
                fit_points: 0,
                ..cfg
            },
            LocalConfig { overlap: 32, ..cfg },
        ] {
            let e = LocalGp::fit(&fitted, OutputMode::Shared, &x, &y, bad).unwrap_err();
            assert!(matches!(e, GpError::InvalidHyperparameter { .. }), "{e}");
        }
        assert!(a.leaf_of(&[0.0]).is_err());
    }
}
