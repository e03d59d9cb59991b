//! The guided policy π_θ^h of eq. 16, its advice distribution (eq. 15), reward shaping (eq. 24) and the
//! Lemma 1 check.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use tag_envs::ActionBox;

use crate::error::{PolicyError, Result, check_finite};
use crate::teacher::Teacher;

/// T_r: absolute, or a fraction of the demonstrations' mean return (Appendix C: 0.8 ×).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RewardThreshold {
    /// T_r itself.
    Absolute(f64),
    /// T_r = fraction × mean episode return of the demonstrations.
    FractionOfDemos(f64),
}

impl RewardThreshold {
    /// The absolute T_r, given the demonstrations' mean return (needed only for `FractionOfDemos`).
    pub fn resolve(self, demo_mean_return: Option<f64>) -> Result<f64> {
        match self {
            RewardThreshold::Absolute(t) => Ok(t),
            RewardThreshold::FractionOfDemos(f) => {
                let mean = demo_mean_return.ok_or_else(|| {
                    PolicyError::Demonstrations(
                        "T_r as a fraction of the demonstrations' return needs demonstrations"
                            .into(),
                    )
                })?;
                Ok(f * mean)
            }
        }
    }
}

/// T_r helper of Appendix C: `fraction` (0.8 in the paper) × the demonstrations' mean episode return.
pub fn t_r_from_demos(demos: &tag_envs::Demonstrations, fraction: f64) -> Result<f64> {
    if demos.episodes.is_empty() {
        return Err(PolicyError::Demonstrations("no episodes to average".into()));
    }
    let mean = demos
        .episodes
        .iter()
        .map(|e| e.episode_return())
        .sum::<f64>()
        / demos.episodes.len() as f64;
    Ok(fraction * mean)
}

/// The parameters of eq. 16, as given in configuration (unchecked).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GuidedParams {
    /// β ∈ [0, 1]: the probability of following a confident teacher.
    pub beta: f64,
    /// T_gp > 0: the teacher is confident at s when σ²(s) < T_gp.
    pub t_gp: f64,
    /// T_r: the teacher is consulted only while κ(π_θ) < T_r.
    pub t_r: f64,
    /// δ: half-width of the advice box of eq. 15; one entry (scalar, every component) or one per component,
    /// each in (0, 1).
    pub delta: Vec<f64>,
}

impl GuidedParams {
    /// The paper's sparse-reach setting: β = 0.5, T_gp = 0.04, T_r = 80, δ = `delta`.
    pub fn paper_sparse_reach(delta: f64) -> Self {
        Self {
            beta: 0.5,
            t_gp: 0.04,
            t_r: 80.0,
            delta: vec![delta],
        }
    }

    fn validate(&self, action_dim: usize) -> Result<Vec<f64>> {
        if !(0.0..=1.0).contains(&self.beta) {
            return Err(PolicyError::InvalidParameter {
                name: "beta",
                value: self.beta,
                hint: "beta must lie in [0, 1]",
            });
        }
        if !(self.t_gp.is_finite() && self.t_gp > 0.0) {
            return Err(PolicyError::InvalidParameter {
                name: "t_gp",
                value: self.t_gp,
                hint: "T_gp must be finite and > 0",
            });
        }
        if self.t_r.is_nan() {
            return Err(PolicyError::InvalidParameter {
                name: "t_r",
                value: self.t_r,
                hint: "T_r must be a number (+inf: always consult)",
            });
        }
        let delta = match self.delta.len() {
            1 => vec![self.delta[0]; action_dim],
            n if n == action_dim => self.delta.clone(),
            n => {
                return Err(PolicyError::DimensionMismatch {
                    what: "delta (1 or one per action component)",
                    expected: action_dim,
                    got: n,
                });
            }
        };
        Ok(delta)
    }
}

/// Checks one δ_i of eq. 15 against an action bound of magnitude `bound` (max(|low_i|, |high_i|)): δ_i must
/// lie in (0, 1) and be at least the spacing of f64 at `bound`, or U(f − δ_i, f + δ_i) would hold a single
/// number at the bound. Every paper env has bounds ±1, where the smallest δ_i is 2.2e-16.
pub fn check_delta(component: usize, delta: f64, bound: f64) -> Result<()> {
    if !(delta > 0.0 && delta < 1.0) {
        return Err(PolicyError::InvalidParameter {
            name: "delta",
            value: delta,
            hint: "every delta_i must lie in (0, 1) (eq. 15)",
        });
    }
    let bound = bound.abs();
    let min = bound.next_up() - bound;
    if bound.is_finite() && delta < min {
        return Err(PolicyError::DeltaBelowResolution {
            component,
            delta,
            bound,
            min,
        });
    }
    Ok(())
}

/// One component of eq. 15's draw, U(f − δ, f + δ). An advice far outside the action box (the clip then
/// moves it to the bound) can be so large that f ± δ round to f: the interval then holds f alone, and the
/// draw is f (no random number is used).
fn draw_eq15(rng: &mut ChaCha8Rng, f: f64, d: f64) -> f64 {
    let (lo, hi) = (f - d, f + d);
    if lo < hi { rng.random_range(lo..hi) } else { f }
}

/// Where an action came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    /// Drawn from U(f(s) − δ, f(s) + δ) around the teacher's advice (eq. 15).
    Teacher,
    /// The agent's own policy π_θ.
    Agent,
}

/// One decision of the guided policy.
#[derive(Clone, Debug, PartialEq)]
pub struct Decision {
    /// The action to execute.
    pub action: Vec<f64>,
    /// Where it came from.
    pub source: Source,
    /// σ²(s), when the teacher was consulted (it is not when ξ ≥ β or κ ≥ T_r, which are checked first); when
    /// the agent acts, a lower bound ≥ T_gp from a teacher that stops early ([`Teacher::advise_gated`]).
    pub sigma2: Option<f64>,
}

impl Decision {
    /// Whether the action came from the teacher (the indicator of eq. 24).
    pub fn guided(&self) -> bool {
        self.source == Source::Teacher
    }
}

/// Counts of guided decisions (the guided ratio per epoch).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct GuidedStats {
    /// Decisions taken.
    pub steps: u64,
    /// Decisions whose action came from the teacher.
    pub guided: u64,
    /// Decisions on which the teacher was asked for σ²(s): ξ < β and κ < T_r under eq. 16 (every decision
    /// under eq. 25's literal rule). Of these, `guided` had σ²(s) < T_gp: asking is independent of the state,
    /// so `guided / asked` estimates the share of the visited states on which the teacher is confident.
    #[serde(default)]
    pub asked: u64,
}

impl GuidedStats {
    /// The share of steps whose action came from the teacher (0 when there were none).
    pub fn ratio(&self) -> f64 {
        if self.steps == 0 {
            0.0
        } else {
            self.guided as f64 / self.steps as f64
        }
    }

    /// The share of the asked decisions on which the teacher was confident, σ²(s) < T_gp (`None` when it was
    /// never asked).
    pub fn confident_share(&self) -> Option<f64> {
        (self.asked > 0).then(|| self.guided as f64 / self.asked as f64)
    }
}

/// Which rule decides between teacher and agent.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Rule {
    /// Eq. 16: teacher when σ²(s) < T_gp, ξ < β and κ < T_r; the action drawn from the δ-box of eq. 15.
    #[default]
    Eq16,
    /// Eq. 25 as the paper writes it: the teacher's action, exactly, whenever the teacher advises
    /// (no β, no T_r, no δ). For the Euclidean teacher (TAE).
    Eq25Literal,
}

/// The guided policy π_θ^h (eq. 16) around a teacher. It never sees the agent: the caller passes a closure
/// that produces the agent's action, called only when the teacher is not followed (Algorithm 1, lines 8–12).
#[derive(Clone, Debug)]
pub struct GuidedPolicy<T: Teacher> {
    teacher: T,
    rule: Rule,
    beta: f64,
    t_gp: f64,
    t_r: f64,
    delta: Vec<f64>,
    action_box: ActionBox,
    rng: ChaCha8Rng,
    advice: Vec<f64>,
    stats: GuidedStats,
}

impl<T: Teacher> GuidedPolicy<T> {
    /// The guided policy of eq. 16 with validated parameters; actions are clipped to [low, high].
    pub fn new(
        teacher: T,
        params: &GuidedParams,
        low: Vec<f64>,
        high: Vec<f64>,
        seed: u64,
    ) -> Result<Self> {
        let m = teacher.action_dim();
        let delta = params.validate(m)?;
        for (what, b) in [("action space low", &low), ("action space high", &high)] {
            if b.len() != m {
                return Err(PolicyError::DimensionMismatch {
                    what,
                    expected: m,
                    got: b.len(),
                });
            }
        }
        let action_box = ActionBox::new(&low, &high).map_err(|_| {
            let i = (0..m)
                .find(|&i| !(low[i].is_finite() && high[i].is_finite() && low[i] < high[i]))
                .unwrap_or(0);
            PolicyError::InvalidParameter {
                name: "action space",
                value: low[i],
                hint: "need finite bounds with low < high in every component",
            }
        })?;
        for (i, &d) in delta.iter().enumerate() {
            check_delta(i, d, low[i].abs().max(high[i].abs()))?;
        }
        Ok(Self {
            teacher,
            rule: Rule::Eq16,
            beta: params.beta,
            t_gp: params.t_gp,
            t_r: params.t_r,
            delta,
            action_box,
            rng: ChaCha8Rng::seed_from_u64(seed),
            advice: vec![0.0; m],
            stats: GuidedStats::default(),
        })
    }

    /// Eq. 25 taken literally: the teacher's exact action whenever it advises, no β, T_r or δ.
    pub fn literal_eq25(teacher: T, low: Vec<f64>, high: Vec<f64>, seed: u64) -> Result<Self> {
        let params = GuidedParams {
            beta: 1.0,
            t_gp: f64::MAX,
            t_r: f64::INFINITY,
            delta: vec![0.5],
        };
        let mut p = Self::new(teacher, &params, low, high, seed)?;
        p.rule = Rule::Eq25Literal;
        Ok(p)
    }

    /// The rule in use.
    pub fn rule(&self) -> Rule {
        self.rule
    }
    /// The teacher.
    pub fn teacher(&self) -> &T {
        &self.teacher
    }
    /// The teacher, mutably.
    pub fn teacher_mut(&mut self) -> &mut T {
        &mut self.teacher
    }
    /// δ, one entry per action component.
    pub fn delta(&self) -> &[f64] {
        &self.delta
    }
    /// T_r.
    pub fn t_r(&self) -> f64 {
        self.t_r
    }
    /// The counts since the last [`GuidedPolicy::take_stats`].
    pub fn stats(&self) -> GuidedStats {
        self.stats
    }
    /// Returns the counts and starts new ones (call once per epoch).
    pub fn take_stats(&mut self) -> GuidedStats {
        std::mem::take(&mut self.stats)
    }
    /// The RNG (to checkpoint it).
    pub fn rng(&self) -> &ChaCha8Rng {
        &self.rng
    }
    /// Replaces the RNG (to resume from a checkpoint).
    pub fn set_rng(&mut self, rng: ChaCha8Rng) {
        self.rng = rng;
    }

    /// Eq. 16 at state `s`, given κ(π_θ) (the average test return of the last evaluation): the teacher's
    /// action when all three gates pass, `None` when the agent is to act (the caller asks it).
    ///
    /// Draws ξ ~ U(0, 1) every call (so the random stream does not depend on the teacher). The cheap gates
    /// ξ < β and κ < T_r are checked before the teacher is asked for σ²(s). When all three gates pass, the
    /// action is drawn from U(f(s) − δ, f(s) + δ) (eq. 15) and clipped to the action space. A `None` counts
    /// as an agent step in [`GuidedPolicy::take_stats`].
    pub fn advise(&mut self, s: &[f64], kappa: f64) -> Result<Advice> {
        check_finite("state", s)?;
        // A NaN κ would fail κ < T_r and switch the teacher off without a word.
        if kappa.is_nan() {
            return Err(PolicyError::InvalidParameter {
                name: "kappa",
                value: kappa,
                hint: "κ (the last evaluation's mean test return, eq. 16) must be a number; -inf before the \
                       first evaluation keeps the teacher on",
            });
        }
        let xi: f64 = self.rng.random();
        self.stats.steps += 1;
        let mut sigma2 = None;
        let consult = match self.rule {
            Rule::Eq16 => xi < self.beta && kappa < self.t_r,
            Rule::Eq25Literal => true,
        };
        self.stats.asked += u64::from(consult);
        let asked = match self.rule {
            _ if !consult => None,
            Rule::Eq16 => self.teacher.advise_gated(s, self.t_gp, &mut self.advice)?,
            Rule::Eq25Literal => self.teacher.advise_into(s, &mut self.advice)?,
        };
        if let Some(v) = asked {
            sigma2 = Some(v);
            if self.rule == Rule::Eq25Literal || v < self.t_gp {
                let mut action: Vec<f64> = match self.rule {
                    Rule::Eq16 => (0..self.advice.len())
                        .map(|i| draw_eq15(&mut self.rng, self.advice[i], self.delta[i]))
                        .collect(),
                    Rule::Eq25Literal => self.advice.clone(),
                };
                self.action_box.clip(&mut action);
                self.stats.guided += 1;
                return Ok(Advice::Teacher { action, sigma2: v });
            }
        }
        Ok(Advice::AskAgent { sigma2 })
    }

    /// [`GuidedPolicy::advise`], with `agent(s)` called for the action when the teacher is not followed.
    pub fn decide<F, E>(&mut self, s: &[f64], kappa: f64, agent: F) -> Result<Decision>
    where
        F: FnOnce(&[f64]) -> std::result::Result<Vec<f64>, E>,
        E: std::fmt::Display,
    {
        Ok(match self.advise(s, kappa)? {
            Advice::Teacher { action, sigma2 } => Decision {
                action,
                source: Source::Teacher,
                sigma2: Some(sigma2),
            },
            Advice::AskAgent { sigma2 } => Decision {
                action: agent(s).map_err(|e| PolicyError::Agent(e.to_string()))?,
                source: Source::Agent,
                sigma2,
            },
        })
    }
}

/// What eq. 16 says at a state: follow the teacher, or ask the agent.
#[derive(Clone, Debug, PartialEq)]
pub enum Advice {
    /// The teacher's action (eq. 15), with the teacher's σ²(s).
    Teacher {
        /// In the env's action units, inside the box.
        action: Vec<f64>,
        /// σ²(s).
        sigma2: f64,
    },
    /// The agent acts; σ²(s) when the teacher was asked (the ξ and κ gates passed).
    AskAgent {
        /// σ²(s), when asked: ≥ T_gp, and from a teacher that stops once the gate is settled
        /// ([`Teacher::advise_gated`], the GP teacher) a lower bound of σ²(s).
        sigma2: Option<f64>,
    },
}

/// Reward shaping of eq. 24 for value-based learners: r⁺ = r + c · 1{guided}.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RewardShaping {
    /// The bonus c.
    pub c: f64,
}

impl RewardShaping {
    /// r⁺(s, a) = r(s, a) + c · 1{σ²(s) < T_gp, ξ < β, κ < T_r} (eq. 24); `guided` is that indicator.
    pub fn shape(&self, r: f64, guided: bool) -> f64 {
        if guided { r + self.c } else { r }
    }
}

/// Lemma 1's bound on δ for a Gaussian policy with covariance Σ: ½ √(2π) |Σ|^{1/(2m)}, from ln|Σ| and m.
pub fn lemma1_delta_bound(log_det_sigma: f64, m: usize) -> f64 {
    0.5 * (2.0 * std::f64::consts::PI).sqrt() * (log_det_sigma / (2.0 * m as f64)).exp()
}

/// Whether every δ_i satisfies Lemma 1 (δ ≤ ½√(2π)|Σ|^{1/(2m)}) for a diagonal Gaussian policy with standard
/// deviations `std` (|Σ| = Π std_i²). When it fails, Proposition 1's premise is broken; `tag-agents`' training
/// loop checks it every epoch for Gaussian policies and warns (once per run).
pub fn lemma1_holds_diag(delta: &[f64], std: &[f64]) -> bool {
    let log_det: f64 = std.iter().map(|s| 2.0 * s.ln()).sum();
    let bound = lemma1_delta_bound(log_det, std.len());
    delta.iter().all(|&d| d <= bound)
}
