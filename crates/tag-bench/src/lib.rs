#![doc = include_str!("../README.md")]
//!
//! ## What is here
//!
//! * [`paper`]: the published Tables I–IV (`data/paper/table-N.toml`) and the paper's claims about them;
//! * [`spec`]: experiment specs (`data/experiments/table-N.toml`) with presets `smoke`, `ci`, `quick`, `paper`;
//! * [`grid`]: a spec × preset expands into cells (algorithm × env × seed), each with a stable id (SHA-256
//!   of its fully resolved config, input files by content);
//! * [`learner`]: a learner's config resolved from a spec (hashed into the cell id) and the agent built from it;
//! * [`runner`]: one cell's run; [`cell`]: a cell's files (records, summary) and the check that lets a finished
//!   cell be reused only while its files check out ([`cell::cached`]); [`pool`]: the local worker pool, one
//!   thread per cell, with progress bars; [`lock`]: one local run, or many cluster tasks, per results directory;
//! * [`report`]: Markdown tables "ours (paper)", claims, the combined README; [`plot`]: Figs. 5 and 6;
//! * [`guidelines`]: the appendix guidelines on delayed MuJoCo (how many demonstrations, how large T_gp) as
//!   tables and the rules that read a choice off them;
//! * [`check`]: the CI regression of the `ci` preset against `data/expected/ci.toml`; [`stats`]: interquartile
//!   means, bootstrap intervals over seeds and the probability of improvement (Agarwal et al. 2021);
//! * [`task`]: one cell run by id, as a cluster's array task runs it; [`slurm`]: the grid's unfinished cells as
//!   one Slurm job array, and where each cell stands (`docs/cluster.md`).
//!
//! `cargo xtask reproduce-table` is the command line; `docs/reproduction.md` the budgets and findings.

pub mod cell;
pub mod cell_config;
pub mod cell_env;
pub mod check;
pub mod costs;
pub mod docs;
mod error;
pub mod estimate;
#[cfg(feature = "mujoco")]
pub mod expert;
pub mod grid;
pub mod guidelines;
mod job;
pub mod learner;
pub mod lock;
pub mod method;
pub mod paper;
pub mod plan;
pub mod plot;
pub mod pool;
pub mod provenance;
pub mod reading;
pub mod render;
pub mod report;
pub mod reproduce;
pub mod runner;
pub mod slurm;
pub mod spec;
pub mod stats;
pub mod task;
pub mod task_record;
pub mod verdict;

pub use cell::{Cached, CellSummary};
pub use cell_config::{Cell, CellConfig};
pub use error::{BenchError, Result};
pub use grid::{GridOverrides, expand};
pub use lock::ResultsLock;
pub use method::{Learner, Method};
pub use paper::{Claim, PaperTable};
pub use pool::{CellOutcome, CellStatus, run_grid};
pub use runner::RunOptions;
pub use spec::ExperimentSpec;
pub use verdict::ClaimOutcome;
