//! Demonstration files (the JSON Lines format of `tag_envs::Demonstrations`): read into arrays, and written from
//! episodes recorded in Python, with the Rust crate's validation on both sides.

use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use tag_envs::{DemoEpisode, Demonstrations, Provenance};

use crate::{Arr2, array2, matrix, os_error, value_error, vector};

/// Rows of equal length as a 2-D array.
fn rows_2d<'py>(py: Python<'py>, rows: &[Vec<f64>], cols: usize) -> PyResult<Arr2<'py>> {
    array2(
        py,
        rows.iter().flatten().copied().collect(),
        rows.len(),
        cols,
    )
}

/// Reads a demonstrations file: a dict with `states` (n × state_dim) and `actions` (n × action_dim) over every
/// pair in order, `provenance` (env, expert, seed, date, command) and `episodes`, a list of dicts (`states`,
/// `actions`, `rewards`, `seed`, `terminated`, `truncated`, `cut`, `full_return`, `return`).
#[pyfunction]
pub fn load_demonstrations(
    py: Python<'_>,
    path: std::path::PathBuf,
) -> PyResult<Bound<'_, PyDict>> {
    crate::guard(|| {
        if !path.exists() {
            return Err(os_error(format!("{}: no such file", path.display())));
        }
        let demos = Demonstrations::load(&path).map_err(value_error)?;
        let out = PyDict::new(py);
        out.set_item("states", rows_2d(py, &demos.states(), demos.state_dim)?)?;
        out.set_item("actions", rows_2d(py, &demos.actions(), demos.action_dim)?)?;
        let p = &demos.provenance;
        let prov = PyDict::new(py);
        prov.set_item("env", &p.env)?;
        prov.set_item("expert", &p.expert)?;
        prov.set_item("seed", p.seed)?;
        prov.set_item("date", &p.date)?;
        prov.set_item("command", &p.command)?;
        out.set_item("provenance", prov)?;
        let episodes = PyList::empty(py);
        for e in &demos.episodes {
            let d = PyDict::new(py);
            d.set_item("states", rows_2d(py, &e.states, demos.state_dim)?)?;
            d.set_item("actions", rows_2d(py, &e.actions, demos.action_dim)?)?;
            d.set_item("rewards", e.rewards.clone().into_pyarray(py))?;
            d.set_item("seed", e.seed)?;
            d.set_item("terminated", e.terminated)?;
            d.set_item("truncated", e.truncated)?;
            d.set_item("cut", e.cut)?;
            d.set_item("full_return", e.full_return)?;
            d.set_item("return", e.episode_return())?;
            episodes.append(d)?;
        }
        out.set_item("episodes", episodes)?;
        Ok(out)
    })
}

/// Writes a demonstrations file that `load_demonstrations`, the Rust crates and `cargo xtask` read. `episodes`
/// is a list of dicts with `states` (T × state_dim), `actions` (T × action_dim), `rewards` (T,), and optional
/// `seed`, `terminated`, `truncated`, `cut`, `full_return`; `provenance` a dict with `env`, `expert`, `seed`,
/// `date` (YYYY-MM-DD) and `command`. The file is validated as it would be read before it is written.
#[pyfunction]
pub fn save_demonstrations(
    py: Python<'_>,
    path: std::path::PathBuf,
    episodes: &Bound<'_, PyList>,
    provenance: &Bound<'_, PyDict>,
) -> PyResult<()> {
    crate::guard(|| {
        fn get<'py>(d: &Bound<'py, PyDict>, k: &str) -> PyResult<Bound<'py, PyAny>> {
            d.get_item(k)?
                .ok_or_else(|| value_error(format!("provenance: missing key `{k}`")))
        }
        let provenance = Provenance {
            env: get(provenance, "env")?.extract()?,
            expert: get(provenance, "expert")?.extract()?,
            seed: get(provenance, "seed")?.extract()?,
            date: get(provenance, "date")?.extract()?,
            command: get(provenance, "command")?.extract()?,
        };
        let mut eps = Vec::new();
        let (mut state_dim, mut action_dim) = (None, None);
        for (i, e) in episodes.iter().enumerate() {
            let e = e
                .cast_into::<PyDict>()
                .map_err(|_| value_error(format!("episodes[{i}]: expected a dict")))?;
            let item = |k: &str| -> PyResult<Bound<'_, PyAny>> {
                e.get_item(k)?
                    .ok_or_else(|| value_error(format!("episodes[{i}]: missing key `{k}`")))
            };
            let (s, t, d) = matrix(
                py,
                &item("states")?,
                &format!("episodes[{i}].states"),
                state_dim,
            )?;
            let (a, t_a, m) = matrix(
                py,
                &item("actions")?,
                &format!("episodes[{i}].actions"),
                action_dim,
            )?;
            let rewards = vector(
                py,
                &item("rewards")?,
                &format!("episodes[{i}].rewards"),
                Some(t),
            )?;
            if t_a != t {
                return Err(value_error(format!(
                    "episodes[{i}]: {t} states but {t_a} actions; give one action per state"
                )));
            }
            (state_dim, action_dim) = (Some(d), Some(m));
            let opt = |k: &str| -> PyResult<Option<Bound<'_, PyAny>>> {
                Ok(e.get_item(k)?.filter(|v| !v.is_none()))
            };
            eps.push(DemoEpisode {
                seed: opt("seed")?.map(|v| v.extract()).transpose()?,
                states: s.chunks_exact(d.max(1)).map(<[f64]>::to_vec).collect(),
                actions: a.chunks_exact(m.max(1)).map(<[f64]>::to_vec).collect(),
                rewards,
                terminated: opt("terminated")?
                    .map(|v| v.extract())
                    .transpose()?
                    .unwrap_or(false),
                truncated: opt("truncated")?
                    .map(|v| v.extract())
                    .transpose()?
                    .unwrap_or(false),
                cut: opt("cut")?
                    .map(|v| v.extract())
                    .transpose()?
                    .unwrap_or(false),
                full_return: opt("full_return")?.map(|v| v.extract()).transpose()?,
            });
        }
        let (Some(state_dim), Some(action_dim)) = (state_dim, action_dim) else {
            return Err(value_error("episodes: empty; give at least one episode"));
        };
        let demos = Demonstrations {
            provenance,
            state_dim,
            action_dim,
            episodes: eps,
        };
        // The same checks as reading the file back: a file that saves is a file that loads.
        let text = demos.to_jsonl().map_err(value_error)?;
        Demonstrations::parse(&text, &path.display().to_string()).map_err(value_error)?;
        demos.save(&path).map_err(os_error)
    })
}
