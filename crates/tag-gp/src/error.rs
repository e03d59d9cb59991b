//! The one error type of `tag-gp`.

use thiserror::Error;

/// Everything that can go wrong in `tag-gp`. Each message says what was wrong and how to fix it.
#[derive(Debug, Error)]
pub enum GpError {
    /// The training set has no rows.
    #[error(
        "empty training data: a GP needs at least one (state, action) pair; pass a non-empty data set"
    )]
    EmptyData,
    /// Two things that must agree in size do not.
    #[error("dimension mismatch in {what}: expected {expected}, got {got}")]
    DimensionMismatch {
        /// Which argument.
        what: &'static str,
        /// The size it should have had.
        expected: usize,
        /// The size it had.
        got: usize,
    },
    /// More training points than an exact GP takes ([`crate::options::MAX_EXACT_POINTS`]).
    #[error(
        "{n} training points, but an exact GP takes at most {max}: its n x n matrices would need {} MB and each \
         fit iteration O(n^3) time; use the local GP (a teacher's `local` config, tag_gp::LocalGp; docs/gp.md) \
         or fewer demonstration pairs",
        3 * 8 * (*n as u128) * (*n as u128) / 1_000_000
    )]
    TooManyPoints {
        /// Points given.
        n: usize,
        /// The most it takes.
        max: usize,
    },
    /// A value is NaN or infinite.
    #[error(
        "non-finite value in {what} at row {row}, column {col}: remove or impute NaN/inf before fitting or predicting"
    )]
    NonFinite {
        /// Which argument.
        what: &'static str,
        /// Row of the bad value.
        row: usize,
        /// Column of the bad value.
        col: usize,
    },
    /// A hyperparameter value is impossible (non-positive length-scale or noise, wrong count, ...).
    #[error("invalid hyperparameter `{name}` = {value}: {hint}")]
    InvalidHyperparameter {
        /// The hyperparameter's name.
        name: String,
        /// The offending value.
        value: f64,
        /// What would be valid.
        hint: &'static str,
    },
    /// Bounds with low >= high (or non-finite, or non-positive in linear space).
    #[error(
        "invalid bounds for `{name}`: ({low}, {high}); bounds are in linear space and need 0 < low < high < inf"
    )]
    InvalidBounds {
        /// The hyperparameter's name.
        name: String,
        /// The lower bound (linear space).
        low: f64,
        /// The upper bound (linear space).
        high: f64,
    },
    /// The Cholesky factorisation of K + σ_n²I failed even after adding jitter.
    #[error(
        "K + noise*I is not positive definite (Cholesky failed with noise {noise:e} and jitter up to {max_jitter:e}): \
         increase the noise level sigma_n^2 (e.g. to {suggested:e}) or its lower bound, or remove duplicate inputs"
    )]
    NotPositiveDefinite {
        /// The noise σ_n² in use.
        noise: f64,
        /// The largest jitter tried.
        max_jitter: f64,
        /// A noise level that would likely work.
        suggested: f64,
    },
    /// The hyperparameter optimiser failed at every start.
    #[error(
        "hyperparameter optimisation failed at every start ({starts} starts); last error: {last}"
    )]
    OptimisationFailed {
        /// Number of starts attempted.
        starts: usize,
        /// The last error message.
        last: String,
    },
    /// Reading or writing a saved model failed.
    #[error("could not {action} GP model file {path}: {source}")]
    Io {
        /// "read" or "write".
        action: &'static str,
        /// The path.
        path: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A saved model could not be parsed.
    #[error("malformed GP model file: {0}; re-save the model with this version of tag-gp")]
    Malformed(String),
}

/// `Result` with [`GpError`].
pub type Result<T> = std::result::Result<T, GpError>;

/// Checks that every entry of a row-major `rows × cols` buffer is finite.
pub(crate) fn check_finite(what: &'static str, data: &[f64], cols: usize) -> Result<()> {
    match data.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(GpError::NonFinite {
            what,
            row: i / cols.max(1),
            col: i % cols.max(1),
        }),
    }
}
