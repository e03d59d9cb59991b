//! `GpTeacher`: `tag_policy::GpTeacher` (the multi-output GP of eqs. 13–14) fitted on arrays of states and
//! actions, with its configuration given as the same keys as an experiment spec's teacher table.

use nalgebra::DMatrix;
use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use tag_envs::{DemoEpisode, Demonstrations, Provenance};
use tag_policy::{GpTeacherConfig, Teacher};

use crate::{Arr1, Arr2, array2, matrix, os_error, value_error, vector};

/// The GP teacher of Section IV-B: one GP per action component (eq. 13, the default) or one with shared
/// hyperparameters, fitted on demonstration pairs; f(s) is the posterior mean and σ²(s) = max_i Var_i(s)
/// (eq. 14).
#[pyclass(module = "tag_rs")]
#[derive(Clone)]
pub struct GpTeacher {
    pub(crate) inner: tag_policy::GpTeacher,
    config: GpTeacherConfig,
}

/// The configuration from a Python dict (or `None`: the defaults) through JSON, so that its keys, defaults and
/// checks are `GpTeacherConfig`'s own: an unknown or misspelt key is an error that names it.
fn config_from(py: Python<'_>, config: Option<&Bound<'_, PyDict>>) -> PyResult<GpTeacherConfig> {
    let Some(cfg) = config else {
        return Ok(GpTeacherConfig::default());
    };
    let text: String = py
        .import("json")?
        .call_method1("dumps", (cfg,))
        .map_err(|e| value_error(format!("config: not JSON-serialisable ({e})")))?
        .extract()?;
    serde_json::from_str(&text).map_err(|e| value_error(format!("config: {e}")))
}

fn to_py_json<'py>(py: Python<'py>, v: &impl serde::Serialize) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(v).map_err(value_error)?;
    py.import("json")?.call_method1("loads", (text,))
}

/// `advise_batch`'s answer: f(s) per row (n × m) and σ²(s) (n,).
type Advised<'py> = (Arr2<'py>, Arr1<'py>);
/// `predict`'s answer: the mean and the variance of every component (n × m each).
type Predicted<'py> = (Arr2<'py>, Arr2<'py>);

#[pymethods]
impl GpTeacher {
    /// Fits the teacher on `states` (n × state_dim) and `actions` (n × action_dim), any float array-likes.
    /// `config` is a dict with the keys of `GpTeacherConfig` (`kernel` {`family`, `length_scale`, `ard`,
    /// `amplitude`}, `noise` ({"fixed": v} or {"fitted": {"init": v, "bounds": [lo, hi]}}), `mode`
    /// ("per_output" or "shared"), `fit` {`optimize`, `max_iters`, `n_restarts`, `seed`, `tol_grad`},
    /// `local`, `sigma2` {`normalize_y`, `noise_in_sigma2`}); omitted keys take the defaults.
    #[staticmethod]
    #[pyo3(signature = (states, actions, config = None))]
    fn fit(
        py: Python<'_>,
        states: &Bound<'_, PyAny>,
        actions: &Bound<'_, PyAny>,
        config: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        crate::guard(|| {
            let config = config_from(py, config)?;
            let (s, n, d) = matrix(py, states, "states", None)?;
            let (a, n_a, m) = matrix(py, actions, "actions", None)?;
            if n == 0 {
                return Err(value_error(
                    "states: 0 rows; the teacher needs at least one demonstration pair",
                ));
            }
            if n_a != n {
                return Err(value_error(format!(
                    "actions: {n_a} rows for {n} rows of states; give one action per state"
                )));
            }
            if d == 0 || m == 0 {
                return Err(value_error(format!(
                    "states/actions: {d} state and {m} action columns; both must be at least 1"
                )));
            }
            let episode = DemoEpisode {
                seed: None,
                states: s.chunks_exact(d).map(<[f64]>::to_vec).collect(),
                actions: a.chunks_exact(m).map(<[f64]>::to_vec).collect(),
                rewards: vec![0.0; n],
                terminated: false,
                truncated: false,
                cut: false,
                full_return: None,
            };
            let demos = Demonstrations {
                provenance: Provenance {
                    env: "python".into(),
                    expert: "arrays".into(),
                    seed: 0,
                    date: String::new(),
                    command: "tag_rs.GpTeacher.fit".into(),
                },
                state_dim: d,
                action_dim: m,
                episodes: vec![episode],
            };
            // The fit runs without the interpreter lock: other Python threads go on meanwhile.
            let inner = py
                .detach(|| tag_policy::GpTeacher::fit(&demos, &config))
                .map_err(value_error)?;
            Ok(Self { inner, config })
        })
    }

    /// Loads a teacher written by `save` (or by the Rust crate's `GpTeacher::save`).
    #[staticmethod]
    fn load(path: std::path::PathBuf) -> PyResult<Self> {
        crate::guard(|| {
            if !path.exists() {
                return Err(os_error(format!("{}: no such file", path.display())));
            }
            let inner = tag_policy::GpTeacher::load(&path).map_err(value_error)?;
            Ok(Self {
                inner,
                config: GpTeacherConfig::default(),
            })
        })
    }

    /// Saves the fitted exact teacher (hyperparameters and pairs) as JSON, readable by `load` and by the Rust
    /// crate.
    fn save(&self, path: std::path::PathBuf) -> PyResult<()> {
        crate::guard(|| self.inner.save(&path).map_err(value_error))
    }

    /// State dimension.
    #[getter]
    fn state_dim(&self) -> usize {
        self.inner.state_dim()
    }

    /// Action dimension m.
    #[getter]
    fn action_dim(&self) -> usize {
        self.inner.action_dim()
    }

    /// The configuration it was fitted with, every key filled in (the defaults after `load`).
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_py_json(py, &self.config)
    }

    /// f(s) and σ²(s) for one state (eq. 14): `(action, sigma2)`.
    fn advise<'py>(
        &mut self,
        py: Python<'py>,
        obs: &Bound<'py, PyAny>,
    ) -> PyResult<(Arr1<'py>, f64)> {
        crate::guard(|| {
            let s = vector(py, obs, "obs", Some(self.inner.state_dim()))?;
            let mut action = vec![0.0; self.inner.action_dim()];
            let sigma2 = self
                .inner
                .advise_into(&s, &mut action)
                .map_err(value_error)?
                .ok_or_else(|| value_error("the teacher gave no advice"))?;
            Ok((action.into_pyarray(py), sigma2))
        })
    }

    /// f(s) and σ²(s) for every row of `obs` (n × state_dim): `(actions (n × m), sigma2 (n,))`. The exact
    /// teacher solves all rows at once (`MultiOutputGp::advise_batch`: one triangular solve with n right-hand
    /// sides instead of n solves, each streaming the whole Cholesky factor), which equals `advise` row by row to
    /// round-off, not bit for bit; the local teacher advises row by row.
    fn advise_batch<'py>(
        &mut self,
        py: Python<'py>,
        obs: &Bound<'py, PyAny>,
    ) -> PyResult<Advised<'py>> {
        crate::guard(|| {
            let (d, m) = (self.inner.state_dim(), self.inner.action_dim());
            let (s, n, _) = matrix(py, obs, "obs", Some(d))?;
            let inner = &mut self.inner;
            let out = py.detach(|| -> Result<_, String> {
                if inner.local().is_none() {
                    let x = DMatrix::from_row_slice(n, d, &s);
                    let (mean, sigma2) =
                        inner.model().advise_batch(&x).map_err(|e| e.to_string())?;
                    // nalgebra is column-major; NumPy's rows are contiguous.
                    let actions = (0..n * m).map(|k| mean[(k / m, k % m)]).collect();
                    return Ok((actions, sigma2));
                }
                let mut actions = vec![0.0; n * m];
                let mut sigma2 = vec![0.0; n];
                for i in 0..n {
                    let v = inner
                        .advise_into(&s[i * d..(i + 1) * d], &mut actions[i * m..(i + 1) * m])
                        .map_err(|e| e.to_string())?;
                    sigma2[i] = v.unwrap_or(f64::INFINITY);
                }
                Ok((actions, sigma2))
            });
            let (actions, sigma2) = out.map_err(value_error)?;
            Ok((array2(py, actions, n, m)?, sigma2.into_pyarray(py)))
        })
    }

    /// The posterior mean and variance of every action component for every row of `obs` (eq. 13), as
    /// scikit-learn's `predict(X, return_std=True)` gives them (the variance is std²): `(mean (n × m),
    /// var (n × m))`. The exact teacher only.
    fn predict<'py>(&self, py: Python<'py>, obs: &Bound<'py, PyAny>) -> PyResult<Predicted<'py>> {
        crate::guard(|| {
            if self.inner.local().is_some() {
                return Err(value_error(
                    "predict: per-component variances are given by the exact teacher; fit without `local`",
                ));
            }
            let (d, m) = (self.inner.state_dim(), self.inner.action_dim());
            let (s, n, _) = matrix(py, obs, "obs", Some(d))?;
            let model = self.inner.model();
            let x = DMatrix::from_row_slice(n, d, &s);
            let mut mean = Vec::with_capacity(n * m);
            let mut var = Vec::with_capacity(n * m);
            for i in 0..n {
                let row: Vec<f64> = x.row(i).iter().copied().collect();
                let adv = model.advise(&row).map_err(value_error)?;
                mean.extend_from_slice(&adv.mean);
                var.extend_from_slice(&adv.variances);
            }
            Ok((array2(py, mean, n, m)?, array2(py, var, n, m)?))
        })
    }

    /// What the fit found, per GP (one per action component in the per-output mode): `theta` (log-space
    /// hyperparameters, scikit-learn's `kernel_.theta`), `noise` (σ_n²), `lml` (eq. 12 at the optimum), and the
    /// optimiser's `starts`, `iterations` and `evaluations` (absent after `load`).
    #[getter]
    fn fit_report<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let out = PyList::empty(py);
        for gp in self.inner.model().gps() {
            let d = PyDict::new(py);
            d.set_item("theta", gp.theta())?;
            d.set_item("noise", gp.noise())?;
            d.set_item("lml", gp.log_marginal_likelihood())?;
            if let Some(r) = gp.fit_report() {
                d.set_item("starts", r.starts)?;
                d.set_item("iterations", r.iterations)?;
                d.set_item("evaluations", r.evaluations)?;
            }
            out.append(d)?;
        }
        Ok(out)
    }

    /// Pickling (and so `copy.deepcopy`, and saving an object that holds a teacher, such as a Stable-Baselines3
    /// model): the exact teacher as the JSON of `save`, with its configuration. A local teacher is refitted from
    /// its demonstrations instead (the fit is deterministic).
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (String, String))> {
        let me = slf.borrow();
        if me.inner.local().is_some() {
            return Err(value_error(
                "a local GP teacher is not pickled; refit it from its demonstrations with the same config \
                 (the fit is deterministic)",
            ));
        }
        let model = me.inner.model().to_json().map_err(value_error)?;
        let config = serde_json::to_string(&me.config).map_err(value_error)?;
        Ok((slf.get_type().getattr("_from_state")?, (model, config)))
    }

    /// Rebuilds a teacher from `__reduce__`'s state.
    #[staticmethod]
    fn _from_state(model: &str, config: &str) -> PyResult<Self> {
        crate::guard(|| {
            let model = tag_gp::MultiOutputGp::from_json(model).map_err(value_error)?;
            let config = serde_json::from_str(config).map_err(value_error)?;
            Ok(Self {
                inner: tag_policy::GpTeacher::from_model(model),
                config,
            })
        })
    }

    fn __repr__(&self) -> String {
        format!(
            "GpTeacher(state_dim={}, action_dim={}, gps={})",
            self.inner.state_dim(),
            self.inner.action_dim(),
            self.inner.model().gps().len()
        )
    }
}
