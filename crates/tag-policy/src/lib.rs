#![doc = include_str!("../README.md")]
//!
//! ## What is here
//!
//! * [`Teacher`]: a state in, an advice action and its confidence out; [`GpTeacher`] (eqs. 13–14 on
//!   demonstrations) and [`EuclideanTeacher`] (TAE, eq. 25);
//! * [`GuidedPolicy`]: eq. 16 — the teacher's action, drawn from the δ-box of eq. 15, when σ²(s) < T_gp,
//!   ξ < β and κ(π_θ) < T_r, the agent's own action otherwise; [`GuidedStats`] counts the guided ratio;
//! * [`RewardShaping`]: eq. 24 for value-based learners;
//! * [`lemma1_holds_diag`]: Lemma 1's premise for Proposition 1;
//! * [`guidelines`]: Appendix A (dataset size) and Appendix C (T_gp calibration), plus [`t_r_from_demos`].
//!

mod error;
mod guided;
pub mod guidelines;
mod rollout;
mod teacher;

pub use error::{PolicyError, Result};
pub use guided::{
    Advice, Decision, GuidedParams, GuidedPolicy, GuidedStats, RewardShaping, RewardThreshold,
    Rule, Source, check_delta, lemma1_delta_bound, lemma1_holds_diag, t_r_from_demos,
};
pub use rollout::{TeacherEpisode, teacher_episode};
pub use teacher::{Advised, EuclideanTeacher, GpTeacher, GpTeacherConfig, KernelConfig, Teacher};
