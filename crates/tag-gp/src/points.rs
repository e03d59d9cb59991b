//! A set of input points in the two layouts the GP needs: row-major (one point per row) for pairwise work and
//! column-major (one input dimension per column) for vectorised cross-covariances.

use std::sync::OnceLock;

use nalgebra::DMatrix;

/// n points of dimension `dim`.
#[derive(Debug, Clone, Default)]
pub struct Points {
    n: usize,
    dim: usize,
    /// Row-major: point i is `rows[i*dim..(i+1)*dim]`.
    rows: Vec<f64>,
    /// Column-major: dimension d of every point is `cols[d*n..(d+1)*n]`.
    cols: Vec<f64>,
    /// Packed lower triangle (with diagonal) of squared Euclidean distances, computed on first use.
    sq_dist: OnceLock<Vec<f64>>,
}

impl Points {
    /// Points from a row-major buffer of `n * dim` values.
    pub fn from_rows(rows: Vec<f64>, dim: usize) -> Self {
        let n = rows.len().checked_div(dim).unwrap_or(0);
        let mut cols = vec![0.0; n * dim];
        for i in 0..n {
            for d in 0..dim {
                cols[d * n + i] = rows[i * dim + d];
            }
        }
        Self {
            n,
            dim,
            rows,
            cols,
            sq_dist: OnceLock::new(),
        }
    }

    /// Points from the rows of a matrix (n × dim).
    pub fn from_matrix(x: &DMatrix<f64>) -> Self {
        let (n, dim) = x.shape();
        let mut rows = Vec::with_capacity(n * dim);
        for i in 0..n {
            rows.extend(x.row(i).iter());
        }
        Self::from_rows(rows, dim)
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.n
    }
    /// Whether there are no points.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }
    /// Input dimension.
    pub fn dim(&self) -> usize {
        self.dim
    }
    /// Point i.
    #[inline(always)]
    pub fn row(&self, i: usize) -> &[f64] {
        &self.rows[i * self.dim..(i + 1) * self.dim]
    }
    /// All points, row-major.
    pub fn rows(&self) -> &[f64] {
        &self.rows
    }
    /// Dimension d of every point (length n).
    #[inline(always)]
    pub fn col(&self, d: usize) -> &[f64] {
        &self.cols[d * self.n..(d + 1) * self.n]
    }

    /// Squared Euclidean distances d²(x_i, x_j) for j ≤ i, packed row by row (entry i(i+1)/2 + j).
    ///
    /// Computed directly from differences (not from |x|² + |y|² − 2x·y), so close points keep full precision.
    pub fn sq_dist_packed(&self) -> &[f64] {
        self.sq_dist.get_or_init(|| {
            let mut out = Vec::with_capacity(self.n * (self.n + 1) / 2);
            for i in 0..self.n {
                let xi = self.row(i);
                for j in 0..=i {
                    out.push(
                        xi.iter()
                            .zip(self.row(j))
                            .map(|(a, b)| (a - b) * (a - b))
                            .sum(),
                    );
                }
            }
            out
        })
    }
}
