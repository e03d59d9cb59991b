//! `RustEnv`: an environment of `tag-envs` driven from Python (`tag_rs.envs` wraps it as a Gymnasium env).
//! Two kinds: sparse-reach (Section V-A) as the tables use it, and the delayed-reward rule of `DelayedReward`
//! around any Gymnasium env, which runs the Rust wrapper over a Python env (`PyEnv`) so that the rule exists
//! once.

use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use tag_envs::{
    BoxSpace, DelayedReward, Env, EnvError, Info, SparseReachFamily, SparseReachOptions, StepResult,
};

use crate::{Arr1, value_error, vector};

/// A Gymnasium env seen from Rust: its `reset` and `step` called with the interpreter attached. The Python
/// observation and info of the last call are kept, so that a wrapper can hand them back unchanged; a Python
/// exception is kept too and raised again once the Rust call returns.
struct PyEnv {
    env: Py<PyAny>,
    id: String,
    observation_space: BoxSpace,
    action_space: BoxSpace,
    last_obs: Option<Py<PyAny>>,
    last_info: Option<Py<PyAny>>,
    /// The `options` of the next `reset`, passed through to the Python env.
    reset_options: Option<Py<PyAny>>,
    error: Option<PyErr>,
}

/// The Box bounds of a Gymnasium space, flattened.
fn box_of(space: &Bound<'_, PyAny>, what: &str) -> PyResult<BoxSpace> {
    // Gymnasium's bounds may be ±inf (MuJoCo observations): read as they are, without a finiteness check.
    let read = |attr: &str| -> PyResult<Vec<f64>> {
        space
            .getattr(attr)?
            .call_method1("astype", ("float64",))?
            .call_method0("flatten")?
            .call_method0("tolist")?
            .extract()
    };
    BoxSpace::new(read("low")?, read("high")?).map_err(|e| value_error(format!("{what}: {e}")))
}

impl PyEnv {
    fn new(env: Bound<'_, PyAny>) -> PyResult<Self> {
        let observation_space = box_of(&env.getattr("observation_space")?, "observation_space")?;
        let action_space = box_of(&env.getattr("action_space")?, "action_space")?;
        let id = match env.getattr("spec") {
            Ok(spec) if !spec.is_none() => spec.getattr("id")?.extract()?,
            _ => env.get_type().name()?.to_string(),
        };
        Ok(Self {
            env: env.unbind(),
            id,
            observation_space,
            action_space,
            last_obs: None,
            last_info: None,
            reset_options: None,
            error: None,
        })
    }

    /// Keeps `e` for the caller and returns the placeholder Rust error that unwinds the wrapper.
    fn fail(&mut self, e: PyErr) -> EnvError {
        self.error = Some(e);
        EnvError::Config(format!("{}: the Python environment raised", self.id))
    }

    fn flat(obs: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
        obs.py()
            .import("numpy")?
            .call_method1("asarray", (obs, "float64"))?
            .call_method0("flatten")?
            .call_method0("tolist")?
            .extract()
    }
}

impl Env for PyEnv {
    fn id(&self) -> &str {
        &self.id
    }
    fn observation_space(&self) -> &BoxSpace {
        &self.observation_space
    }
    fn action_space(&self) -> &BoxSpace {
        &self.action_space
    }
    fn reset(&mut self, seed: Option<u64>) -> tag_envs::Result<Vec<f64>> {
        let out = Python::attach(|py| -> PyResult<Vec<f64>> {
            let kwargs = PyDict::new(py);
            kwargs.set_item("seed", seed)?;
            if let Some(o) = self.reset_options.take() {
                kwargs.set_item("options", o)?;
            }
            let res = self.env.bind(py).call_method("reset", (), Some(&kwargs))?;
            let (obs, info): (Bound<'_, PyAny>, Bound<'_, PyAny>) = res.extract()?;
            let flat = Self::flat(&obs)?;
            self.last_obs = Some(obs.unbind());
            self.last_info = Some(info.unbind());
            Ok(flat)
        });
        out.map_err(|e| self.fail(e))
    }
    fn step(&mut self, action: &[f64]) -> tag_envs::Result<StepResult> {
        let out = Python::attach(|py| -> PyResult<StepResult> {
            let a = action.to_vec().into_pyarray(py);
            let res = self.env.bind(py).call_method1("step", (a,))?;
            let (obs, reward, terminated, truncated, info): (
                Bound<'_, PyAny>,
                f64,
                bool,
                bool,
                Bound<'_, PyAny>,
            ) = res.extract()?;
            let flat = Self::flat(&obs)?;
            self.last_obs = Some(obs.unbind());
            self.last_info = Some(info.unbind());
            Ok(StepResult {
                obs: flat,
                reward,
                terminated,
                truncated,
                info: Info::default(),
            })
        });
        out.map_err(|e| self.fail(e))
    }
}

enum Inner {
    /// An env of this crate family (sparse-reach with its time limit).
    Native(Box<dyn Env + Send + Sync>),
    /// `DelayedReward` over a Python env.
    DelayedPy(Box<DelayedReward<PyEnv>>),
}

/// An environment of `tag-envs` (`sparse_reach`) or the Rust delayed-reward rule around a Python env
/// (`delayed`). `reset` and `step` return what Gymnasium's do.
#[pyclass(module = "tag_rs")]
pub struct RustEnv {
    inner: Inner,
}

/// The paper's delayed MuJoCo tasks (Table IV): each robot's Gymnasium id and its reward delay h (Hopper 25,
/// Walker2d 20, HalfCheetah 10), from `tag_envs::locomotion`.
#[pyfunction]
pub fn delayed_mujoco_tasks() -> Vec<(&'static str, usize)> {
    tag_envs::locomotion::Locomotion::ALL
        .iter()
        .map(|l| {
            let s = l.spec();
            (s.id, s.paper_delay)
        })
        .collect()
}

/// A space's bounds as two arrays.
fn bounds<'py>(py: Python<'py>, s: &BoxSpace) -> (Arr1<'py>, Arr1<'py>) {
    (
        s.low().to_vec().into_pyarray(py),
        s.high().to_vec().into_pyarray(py),
    )
}

fn info_dict<'py>(py: Python<'py>, info: &Info) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in info.reward_components.iter().chain(&info.extras) {
        d.set_item(*k, *v)?;
    }
    d.set_item("success", info.success)?;
    if let Some(r) = info.dense_reward {
        d.set_item("dense_reward", r)?;
    }
    Ok(d)
}

impl RustEnv {
    fn env(&self) -> &dyn Env {
        match &self.inner {
            Inner::Native(e) => e.as_ref(),
            Inner::DelayedPy(e) => e.as_ref(),
        }
    }

    /// A Rust error as a Python exception: the Python env's own exception when it raised one.
    fn raise(&mut self, e: EnvError) -> PyErr {
        if let Inner::DelayedPy(d) = &mut self.inner
            && let Some(err) = d.inner_mut().error.take()
        {
            return err;
        }
        value_error(e)
    }
}

#[pymethods]
impl RustEnv {
    /// Sparse-reach of size L = `size` (time limit 2L steps by default): random target, or the target at
    /// the arena's centre with `fixed_target`. `options`: the keys of `SparseReachOptions` (`observation`
    /// "unit" or "arena", `time_limit_factor`, `reach_radius`).
    #[staticmethod]
    #[pyo3(signature = (size, fixed_target = false, options = None))]
    fn sparse_reach(
        py: Python<'_>,
        size: &Bound<'_, PyAny>,
        fixed_target: bool,
        options: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        crate::guard(|| {
            let size: u32 = crate::whole(size, "size")?;
            let options: SparseReachOptions = match options {
                None => SparseReachOptions::default(),
                Some(o) => {
                    let text: String = py.import("json")?.call_method1("dumps", (o,))?.extract()?;
                    serde_json::from_str(&text).map_err(|e| {
                        value_error(format!(
                            "options (observation, time_limit_factor, reach_radius): {e}"
                        ))
                    })?
                }
            };
            let family = if fixed_target {
                SparseReachFamily::FixedCentre
            } else {
                SparseReachFamily::RandomTarget
            };
            let env = family.make_with(size, &options).map_err(value_error)?;
            Ok(Self {
                inner: Inner::Native(Box::new(env)),
            })
        })
    }

    /// The delayed-reward rule (`DelayedReward`, the delayed-MuJoCo setting): the reward of every step is held
    /// and paid on every `interval`-th step of the episode and on its last; other steps pay 0. `env` is any
    /// Gymnasium env with Box spaces.
    #[staticmethod]
    fn delayed(env: Bound<'_, PyAny>, interval: &Bound<'_, PyAny>) -> PyResult<Self> {
        crate::guard(|| {
            let interval: usize = crate::whole(interval, "interval")?;
            let inner = DelayedReward::new(PyEnv::new(env)?, interval).map_err(value_error)?;
            Ok(Self {
                inner: Inner::DelayedPy(Box::new(inner)),
            })
        })
    }

    /// Starts an episode: `(obs, info)`. With `seed` the env's RNG is re-seeded; without, it continues.
    /// `options` go to a wrapped Python env's `reset`; this crate's own envs take none.
    #[pyo3(signature = (seed = None, options = None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<Bound<'py, PyAny>>,
        options: Option<Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        crate::guard(|| {
            let seed: Option<u64> = seed
                .filter(|s| !s.is_none())
                .map(|s| crate::whole(&s, "seed"))
                .transpose()?;
            let obs = match &mut self.inner {
                Inner::Native(e) => {
                    if let Some(o) = options.filter(|o| o.is_truthy().unwrap_or(true)) {
                        return Err(value_error(format!(
                            "reset options {o}: {} takes none; pass options=None",
                            e.id()
                        )));
                    }
                    e.reset(seed)
                }
                Inner::DelayedPy(e) => {
                    e.inner_mut().reset_options = options.map(Bound::unbind);
                    e.reset(seed)
                }
            };
            let obs = obs.map_err(|e| self.raise(e))?;
            match &self.inner {
                Inner::Native(_) => (obs.into_pyarray(py), PyDict::new(py)).into_pyobject(py),
                Inner::DelayedPy(d) => {
                    let pe = d.inner();
                    (
                        pe.last_obs.as_ref().map(|o| o.bind(py).clone()),
                        pe.last_info.as_ref().map(|o| o.bind(py).clone()),
                    )
                        .into_pyobject(py)
                }
            }
        })
    }

    /// One step: `(obs, reward, terminated, truncated, info)`. Under `delayed`, `info["dense_reward"]` is the
    /// step's undelayed reward.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        crate::guard(|| {
            let m = self.env().action_space().dim();
            let a = vector(py, action, "action", Some(m))?;
            let r = match &mut self.inner {
                Inner::Native(e) => e.step(&a),
                Inner::DelayedPy(e) => e.step(&a),
            };
            let r = r.map_err(|e| self.raise(e))?;
            match &self.inner {
                Inner::Native(_) => (
                    r.obs.into_pyarray(py),
                    r.reward,
                    r.terminated,
                    r.truncated,
                    info_dict(py, &r.info)?,
                )
                    .into_pyobject(py),
                Inner::DelayedPy(d) => {
                    let pe = d.inner();
                    let info = match &pe.last_info {
                        Some(i) => i.bind(py).call_method0("copy")?.cast_into::<PyDict>()?,
                        None => PyDict::new(py),
                    };
                    if let Some(dense) = r.info.dense_reward {
                        info.set_item("dense_reward", dense)?;
                    }
                    (
                        pe.last_obs.as_ref().map(|o| o.bind(py).clone()),
                        r.reward,
                        r.terminated,
                        r.truncated,
                        info,
                    )
                        .into_pyobject(py)
                }
            }
        })
    }

    /// The observation space's bounds, `(low, high)`.
    #[getter]
    fn observation_bounds<'py>(&self, py: Python<'py>) -> (Arr1<'py>, Arr1<'py>) {
        bounds(py, self.env().observation_space())
    }

    /// The action space's bounds, `(low, high)`.
    #[getter]
    fn action_bounds<'py>(&self, py: Python<'py>) -> (Arr1<'py>, Arr1<'py>) {
        bounds(py, self.env().action_space())
    }

    /// The env's id, e.g. `SparseReach-L10`.
    #[getter]
    fn id(&self) -> String {
        self.env().id().to_string()
    }

    /// The time limit in steps, when the env has one.
    #[getter]
    fn max_episode_steps(&self) -> Option<usize> {
        self.env().max_episode_steps()
    }
}
