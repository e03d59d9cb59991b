#![doc = include_str!("../README.md")]
//!
//! ## What is here
//!
//! * kernels: the squared exponential of eq. 7 and the Matérn family of eq. 8 (ν ∈ {½, 3⁄2, 5⁄2}),
//!   hyperparameters as one log-space vector `theta` with bounds ([`Kernel`], [`StationaryKernel`]);
//! * exact regression: predictive mean (eq. 9), variance and covariance (eqs. 10–11) ([`ExactGp`]);
//! * the log marginal likelihood of eq. 12 with its analytic gradient, maximised by L-BFGS with seeded
//!   restarts ([`GpParams::fit`]);
//! * the multi-output teacher model of eqs. 13–14: f(s) and σ²(s) = max over action components
//!   ([`MultiOutputGp`]);
//! * a local teacher model (Section VI's future work): a k-d tree of leaves, one exact GP each, sharing one set
//!   of hyperparameters, so that advice costs the same at any n ([`LocalGp`]).
//!

mod error;
mod gp;
mod io;
mod kernel;
mod lml;
mod local;
mod multi;
mod optimize;
mod options;
mod points;
pub mod simd;

pub use error::{GpError, Result};
pub use gp::{ExactGp, GpParams, Workspace};
pub use kernel::{DEFAULT_BOUNDS, Family, Kernel, Param, StationaryKernel};
pub use local::{LocalConfig, LocalGp};
pub use multi::{Advice, MultiOutputGp, OutputMode, Sigma2Reading, TeacherWorkspace};
pub use optimize::FitReport;
pub use options::{FitOptions, MAX_EXACT_POINTS, MAX_ITERS, MAX_N_RESTARTS, Noise};
pub use points::Points;
