//! # tag-policy
//!
//! The TAG paper's contribution (Section IV-B to IV-E, Appendix A and C), usable around any agent:
//!
//! * [`Teacher`]: a state in, an advice action and its confidence out; [`GpTeacher`] (eqs. 13–14 on
//!   demonstrations) and [`EuclideanTeacher`] (TAE, eq. 25);
//! * [`GuidedPolicy`]: eq. 16 — the teacher's action, drawn from the δ-box of eq. 15, when σ²(s) < T_gp,
//!   ξ < β and κ(π_θ) < T_r, the agent's own action otherwise; [`GuidedStats`] counts the guided ratio;
//! * [`RewardShaping`]: eq. 24 for value-based learners;
//! * [`lemma1_holds_diag`]: Lemma 1's premise for Proposition 1;
//! * [`guidelines`]: Appendix A (dataset size) and Appendix C (T_gp calibration), plus [`t_r_from_demos`].
//!
//! Around your own agent (the guided policy never sees it; it calls your closure only when needed):
//!
//! ```
//! use tag_envs::{Demonstrations, Env, SparseReachExpert, sparse_reach};
//! use tag_policy::{GpTeacher, GpTeacherConfig, GuidedParams, GuidedPolicy, RewardShaping};
//!
//! let mut env = sparse_reach(10)?;
//! let demos = Demonstrations::record(&mut env, &mut SparseReachExpert, 50, 1_000_000, "", "doc example")?;
//! let teacher = GpTeacher::fit(&demos, &GpTeacherConfig::default())?;
//! let space = env.action_space().clone();
//! let mut guided = GuidedPolicy::new(
//!     teacher,
//!     &GuidedParams::paper_sparse_reach(0.05), // β = 0.5, T_gp = 0.04, T_r = 80, δ = 0.05
//!     space.low().to_vec(),
//!     space.high().to_vec(),
//!     7,
//! )?;
//! let shaping = RewardShaping { c: 0.1 };
//! let kappa = 0.0; // the average test return of your agent's last evaluation
//! let mut s = env.reset(Some(0))?;
//! for _ in 0..20 {
//!     let d = guided.decide(&s, kappa, |_s| Ok::<_, String>(vec![0.0, 0.0]))?; // your agent here
//!     let step = env.step(&d.action)?;
//!     let _r_plus = shaping.shape(step.reward, d.guided()); // eq. 24, for value-based learners
//!     s = if step.done() { env.reset(None)? } else { step.obs };
//! }
//! assert_eq!(guided.stats().steps, 20);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod error;
mod guided;
pub mod guidelines;
mod rollout;
mod teacher;

pub use error::{PolicyError, Result};
pub use guided::{
    Advice, Decision, GuidedParams, GuidedPolicy, GuidedStats, RewardShaping, RewardThreshold,
    Rule, Source, lemma1_delta_bound, lemma1_holds_diag, t_r_from_demos,
};
pub use rollout::{TeacherEpisode, teacher_episode};
pub use teacher::{Advised, EuclideanTeacher, GpTeacher, GpTeacherConfig, KernelConfig, Teacher};
