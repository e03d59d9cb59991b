//! The one error type of `tag-policy`.

use thiserror::Error;

/// Everything that can go wrong in `tag-policy`.
#[derive(Debug, Error)]
pub enum PolicyError {
    /// A guided-policy or teacher parameter is out of range.
    #[error("invalid parameter `{name}` = {value}: {hint}")]
    InvalidParameter {
        /// The paper's symbol (`beta`, `t_gp`, `t_r`, `delta`, `t_eu`, ...).
        name: &'static str,
        /// The offending value.
        value: f64,
        /// What would be valid.
        hint: &'static str,
    },
    /// δ_i is too small for eq. 15's box to hold more than one number at the action bound.
    #[error(
        "delta[{component}] = {delta:e} is below the spacing of f64 at the action bound {bound} ({min:e}): \
         U(f - delta, f + delta) of eq. 15 would hold a single number there; use delta >= {min:e}"
    )]
    DeltaBelowResolution {
        /// Which action component.
        component: usize,
        /// The δ_i given.
        delta: f64,
        /// max(|low_i|, |high_i|).
        bound: f64,
        /// The smallest δ_i accepted: the spacing of f64 at `bound`.
        min: f64,
    },
    /// Sizes that must agree do not.
    #[error("dimension mismatch in {what}: expected {expected}, got {got}")]
    DimensionMismatch {
        /// Which argument.
        what: &'static str,
        /// Expected size.
        expected: usize,
        /// Actual size.
        got: usize,
    },
    /// A state or action contains NaN or inf.
    #[error(
        "non-finite value in {what} at index {index}: check the environment or the agent for NaN/inf"
    )]
    NonFinite {
        /// Which argument.
        what: &'static str,
        /// Index of the bad component.
        index: usize,
    },
    /// The demonstrations cannot build a teacher.
    #[error("unusable demonstrations: {0}")]
    Demonstrations(String),
    /// An operation this kind of teacher does not support.
    #[error("unsupported: {0}")]
    Unsupported(&'static str),
    /// The GP failed.
    #[error(transparent)]
    Gp(#[from] tag_gp::GpError),
    /// The environment failed.
    #[error(transparent)]
    Env(#[from] tag_envs::EnvError),
    /// The agent's action callback failed.
    #[error("the agent's action callback failed: {0}")]
    Agent(String),
}

/// `Result` with [`PolicyError`].
pub type Result<T> = std::result::Result<T, PolicyError>;

pub(crate) fn check_finite(what: &'static str, x: &[f64]) -> Result<()> {
    match x.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(index) => Err(PolicyError::NonFinite { what, index }),
    }
}
