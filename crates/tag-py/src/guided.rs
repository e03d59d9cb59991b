//! `GuidedPolicy` (eq. 16 with the advice box of eq. 15) around a `GpTeacher`, and eq. 24's shaped reward.

use numpy::{IntoPyArray, PyArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use tag_policy::{Advice, GuidedParams, RewardShaping};

use crate::teacher::GpTeacher;
use crate::{Arr1, Arr2, array2, matrix, value_error, vector};

/// The guided policy π_θ^h of eq. 16: at state s it takes the teacher's action, drawn from
/// U(f(s) − δ, f(s) + δ) (eq. 15) and clipped to [low, high], when σ²(s) < T_gp, ξ < β (ξ ~ U(0, 1) drawn from
/// its own RNG seeded with `seed`) and κ < T_r (κ: the agent's average test return of its last evaluation);
/// otherwise the agent acts. It never sees the agent: you pass the agent's action (or a callable that gives
/// it, called only when the agent acts).
#[pyclass(module = "tag_rs")]
pub struct GuidedPolicy {
    inner: tag_policy::GuidedPolicy<tag_policy::GpTeacher>,
}

/// `decide`'s answer: the action, its source, σ²(s) when asked.
type Decided<'py> = (Arr1<'py>, &'static str, Option<f64>);
/// `decide_batch`'s answer: actions, guided flags, σ²(s) (NaN where not asked).
type DecidedBatch<'py> = (Arr2<'py>, Bound<'py, PyArray1<bool>>, Arr1<'py>);

/// The agent's action for `s`: `agent` itself when it is an array-like, or `agent(s)` when it is callable.
fn agent_action(
    py: Python<'_>,
    agent: &Bound<'_, PyAny>,
    s: &[f64],
    m: usize,
) -> PyResult<Vec<f64>> {
    if agent.is_callable() {
        let obs = s.to_vec().into_pyarray(py);
        let a = agent.call1((obs,))?;
        vector(py, &a, "agent(obs)", Some(m))
    } else {
        vector(py, agent, "agent_action", Some(m))
    }
}

#[pymethods]
impl GuidedPolicy {
    /// `teacher`: a fitted `GpTeacher` (copied in); `beta` ∈ [0, 1]; `t_gp` > 0; `t_r` (a number, `inf` to
    /// consult always); `delta`: one half-width in (0, 1) for every component or one per component; `low`,
    /// `high`: the env's action bounds; `seed` (default 0): the RNG of ξ and of eq. 15's draw.
    #[new]
    #[pyo3(signature = (teacher, *, beta, t_gp, t_r, delta, low, high, seed = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        teacher: &GpTeacher,
        beta: f64,
        t_gp: f64,
        t_r: f64,
        delta: &Bound<'_, PyAny>,
        low: &Bound<'_, PyAny>,
        high: &Bound<'_, PyAny>,
        seed: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        crate::guard(|| {
            let seed: u64 = seed
                .map(|s| crate::whole(s, "seed"))
                .transpose()?
                .unwrap_or(0);
            let delta = match delta.extract::<f64>() {
                Ok(d) => vec![d],
                Err(_) => vector(py, delta, "delta", None)?,
            };
            let params = GuidedParams {
                beta,
                t_gp,
                t_r,
                delta,
            };
            let low = vector(py, low, "low", None)?;
            let high = vector(py, high, "high", None)?;
            let inner =
                tag_policy::GuidedPolicy::new(teacher.inner.clone(), &params, low, high, seed)
                    .map_err(value_error)?;
            Ok(Self { inner })
        })
    }

    /// Eq. 16 at one state `obs` given κ = `kappa`: `(action, source, sigma2)` with `source` "teacher" or
    /// "agent" and `sigma2` σ²(s) when the teacher was asked (ξ < β and κ < T_r), else `None`. `agent` is the
    /// agent's action or a callable `agent(obs) -> action`, called only when the agent acts.
    fn decide<'py>(
        &mut self,
        py: Python<'py>,
        obs: &Bound<'py, PyAny>,
        kappa: f64,
        agent: &Bound<'py, PyAny>,
    ) -> PyResult<Decided<'py>> {
        crate::guard(|| {
            let s = vector(py, obs, "obs", Some(self.state_dim()))?;
            let m = self.action_dim();
            let (action, source, sigma2) =
                match self.inner.advise(&s, kappa).map_err(value_error)? {
                    Advice::Teacher { action, sigma2 } => (action, "teacher", Some(sigma2)),
                    Advice::AskAgent { sigma2 } => {
                        (agent_action(py, agent, &s, m)?, "agent", sigma2)
                    }
                };
            Ok((action.into_pyarray(py), source, sigma2))
        })
    }

    /// [`decide`] for every row of `obs` (n × state_dim) with the agent's actions `agent_actions`
    /// (n × action_dim), rows in order (the same draws as n calls of `decide`): `(actions (n × m),
    /// guided (n,) bool, sigma2 (n,), NaN where the teacher was not asked)`.
    fn decide_batch<'py>(
        &mut self,
        py: Python<'py>,
        obs: &Bound<'py, PyAny>,
        kappa: f64,
        agent_actions: &Bound<'py, PyAny>,
    ) -> PyResult<DecidedBatch<'py>> {
        crate::guard(|| {
            let (d, m) = (self.state_dim(), self.action_dim());
            let (s, n, _) = matrix(py, obs, "obs", Some(d))?;
            let (a, n_a, _) = matrix(py, agent_actions, "agent_actions", Some(m))?;
            if n_a != n {
                return Err(value_error(format!(
                    "agent_actions: {n_a} rows for {n} rows of obs; give one action per state"
                )));
            }
            let mut actions = Vec::with_capacity(n * m);
            let mut guided = Vec::with_capacity(n);
            let mut sigma2 = Vec::with_capacity(n);
            for i in 0..n {
                match self
                    .inner
                    .advise(&s[i * d..(i + 1) * d], kappa)
                    .map_err(value_error)?
                {
                    Advice::Teacher { action, sigma2: v } => {
                        actions.extend_from_slice(&action);
                        guided.push(true);
                        sigma2.push(v);
                    }
                    Advice::AskAgent { sigma2: v } => {
                        actions.extend_from_slice(&a[i * m..(i + 1) * m]);
                        guided.push(false);
                        sigma2.push(v.unwrap_or(f64::NAN));
                    }
                }
            }
            Ok((
                array2(py, actions, n, m)?,
                guided.into_pyarray(py),
                sigma2.into_pyarray(py),
            ))
        })
    }

    /// The counts since the last `take_stats`: `steps`, `guided` (the teacher acted), `asked` (ξ < β and
    /// κ < T_r) and `ratio` = guided / steps.
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        stats_dict(py, self.inner.stats())
    }

    /// Returns the counts and starts new ones (once per epoch).
    fn take_stats<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        stats_dict(py, self.inner.take_stats())
    }

    /// δ per action component.
    #[getter]
    fn delta(&self) -> Vec<f64> {
        self.inner.delta().to_vec()
    }

    /// T_r.
    #[getter]
    fn t_r(&self) -> f64 {
        self.inner.t_r()
    }

    /// State dimension.
    #[getter]
    fn state_dim(&self) -> usize {
        use tag_policy::Teacher;
        self.inner.teacher().state_dim()
    }

    /// Action dimension.
    #[getter]
    fn action_dim(&self) -> usize {
        use tag_policy::Teacher;
        self.inner.teacher().action_dim()
    }
}

fn stats_dict(py: Python<'_>, s: tag_policy::GuidedStats) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("steps", s.steps)?;
    d.set_item("guided", s.guided)?;
    d.set_item("asked", s.asked)?;
    d.set_item("ratio", s.ratio())?;
    Ok(d)
}

/// Eq. 24: r⁺ = r + c · 1{guided}, the reward a value-based learner stores for a step whose action came from
/// the teacher (`guided`).
#[pyfunction]
#[pyo3(signature = (reward, guided, c))]
pub fn shaped_reward(reward: f64, guided: bool, c: f64) -> PyResult<f64> {
    if !(reward.is_finite() && c.is_finite()) {
        return Err(value_error(format!(
            "shaped_reward: reward {reward} and c {c} must be finite"
        )));
    }
    Ok(RewardShaping { c }.shape(reward, guided))
}
