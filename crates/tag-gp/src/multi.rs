//! The multi-output teacher model of eqs. 13–14: one GP per action component, f(s) and σ²(s) = max_i Var_i(s).

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::error::{GpError, Result, check_finite};
use crate::gp::{ExactGp, GpParams, Workspace};
use crate::kernel::{Kernel, StationaryKernel};
use crate::points::Points;

/// How the action components share hyperparameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OutputMode {
    /// Eq. 13 as the paper writes it: an independent GP per action component, each with its own
    /// hyperparameters (component c's restarts use seed `seed + c`).
    #[default]
    PerOutput,
    /// One set of hyperparameters and one factorisation for all components (as scikit-learn does with a 2-D
    /// `y`): the LML is summed over components, and every component has the same variance.
    Shared,
}

/// How f(s) and σ²(s) of eqs. 13–14 are read off the fitted GPs. The default is the paper's eq. 10 as written: the
/// latent variance of a GP fitted on the raw actions, which with the default kernel (σ_f² = 1) lies in [0, 1].
/// The options are what a scikit-learn user gets from `GaussianProcessRegressor`, and each changes the scale on
/// which T_gp (eq. 16) is read:
/// - `normalize_y` (scikit-learn's `normalize_y=True`): every action component is fitted standardised, (a − mean)
///   / std over the demonstrations (a std below 10·ε is taken as 1, as scikit-learn does); f(s) is mapped back,
///   and Var_i(s) is the standardised variance times std_i², so σ²(s) is in the actions' squared units and far
///   from the demonstrations tends to std_i² instead of 1;
/// - `noise_in_sigma2`: Var_i(s) includes the noise σ_n² of component i, as scikit-learn's predicted std does when
///   the noise is a `WhiteKernel` (eq. 10 alone leaves it out). With `normalize_y` the noise is in standardised
///   units and is scaled with the rest.
///
/// A fitted signal amplitude σ_f² (the third reading, scikit-learn's `ConstantKernel() * k`) is a property of the
/// kernel: `StationaryKernel::with_amplitude`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Sigma2Reading {
    /// Fit on standardised actions; f(s) and Var_i(s) mapped back to the actions' units.
    pub normalize_y: bool,
    /// Add the component's noise σ_n² to Var_i(s).
    pub noise_in_sigma2: bool,
}

impl Sigma2Reading {
    /// Whether this is the paper's reading (eq. 10 on raw actions), the default.
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }
}

/// The teacher's output for one state (eq. 14).
#[derive(Clone, Debug, PartialEq)]
pub struct Advice {
    /// f(s): the advised action, one entry per action component.
    pub mean: Vec<f64>,
    /// Var_i(s) of every component (eq. 13).
    pub variances: Vec<f64>,
    /// σ²(s) = max_i Var_i(s) (eq. 14): the teacher's confidence (small = confident).
    pub sigma2: f64,
}

/// Scratch space for allocation-free advice.
#[derive(Debug, Default, Clone)]
pub struct TeacherWorkspace {
    gp: Workspace,
    one: Vec<f64>,
}

/// The fitted teacher model of eqs. 13–14.
#[derive(Clone, Debug)]
pub struct MultiOutputGp<K: Kernel = StationaryKernel> {
    mode: OutputMode,
    /// One GP per component (per-output mode) or one GP with every component as an output (shared mode).
    gps: Vec<ExactGp<K>>,
    n_out: usize,
    reading: Sigma2Reading,
    /// Per component (mean, std) of the demonstrations' actions when `reading.normalize_y`, else empty.
    scale: Vec<(f64, f64)>,
}

/// scikit-learn's `_handle_zeros_in_scale`: a std below 10·ε (a constant component) is taken as 1.
fn standardisation(column: impl Iterator<Item = f64> + Clone, n: usize) -> (f64, f64) {
    let mean = column.clone().sum::<f64>() / n as f64;
    // The population std (numpy's default ddof = 0), as scikit-learn.
    let var = column.map(|v| (v - mean) * (v - mean)).sum::<f64>() / n as f64;
    let std = var.sqrt();
    (mean, if std < 10.0 * f64::EPSILON { 1.0 } else { std })
}

impl<K: Kernel> MultiOutputGp<K> {
    /// Fits on states `x` (n × dim) and actions `y` (n × m), σ² read as eq. 10 (the default reading).
    pub fn fit(
        params: &GpParams<K>,
        mode: OutputMode,
        x: &DMatrix<f64>,
        y: &DMatrix<f64>,
    ) -> Result<Self> {
        Self::fit_with(params, mode, Sigma2Reading::default(), x, y)
    }

    /// Fits on states `x` (n × dim) and actions `y` (n × m) with σ²(s) read as `reading` says.
    pub fn fit_with(
        params: &GpParams<K>,
        mode: OutputMode,
        reading: Sigma2Reading,
        x: &DMatrix<f64>,
        y: &DMatrix<f64>,
    ) -> Result<Self> {
        if y.nrows() != x.nrows() {
            return Err(GpError::DimensionMismatch {
                what: "rows of actions vs rows of states",
                expected: x.nrows(),
                got: y.nrows(),
            });
        }
        let m = y.ncols();
        if m == 0 {
            return Err(GpError::DimensionMismatch {
                what: "action dimension",
                expected: 1,
                got: 0,
            });
        }
        if y.nrows() == 0 {
            return Err(GpError::EmptyData);
        }
        // normalize_y: each column standardised before the fit (scikit-learn's `fit`, step 1).
        let scale: Vec<(f64, f64)> = if reading.normalize_y {
            (0..m)
                .map(|c| standardisation(y.column(c).iter().copied(), y.nrows()))
                .collect()
        } else {
            Vec::new()
        };
        let standardised;
        let y = if scale.is_empty() {
            y
        } else {
            standardised =
                DMatrix::from_fn(y.nrows(), m, |i, c| (y[(i, c)] - scale[c].0) / scale[c].1);
            &standardised
        };
        let gps = match mode {
            OutputMode::Shared => vec![params.fit(x, y)?],
            OutputMode::PerOutput => {
                let pts = Points::from_matrix(x);
                (0..m)
                    .map(|c| {
                        let mut p = params.clone();
                        p.fit.seed = params.fit.seed.wrapping_add(c as u64);
                        p.fit_points(pts.clone(), y.column(c).iter().copied().collect(), 1)
                    })
                    .collect::<Result<Vec<_>>>()?
            }
        };
        Ok(Self {
            mode,
            gps,
            n_out: m,
            reading,
            scale,
        })
    }

    /// Builds a model from already fitted GPs (one per component, or one with every component as an output).
    pub fn from_gps(mode: OutputMode, gps: Vec<ExactGp<K>>) -> Result<Self> {
        let n_out = match mode {
            OutputMode::Shared if gps.len() == 1 => gps[0].n_outputs(),
            OutputMode::Shared => {
                return Err(GpError::DimensionMismatch {
                    what: "GPs in shared mode",
                    expected: 1,
                    got: gps.len(),
                });
            }
            OutputMode::PerOutput => {
                if let Some(g) = gps.iter().find(|g| g.n_outputs() != 1) {
                    return Err(GpError::DimensionMismatch {
                        what: "outputs of a per-output GP",
                        expected: 1,
                        got: g.n_outputs(),
                    });
                }
                gps.len()
            }
        };
        if n_out == 0 {
            return Err(GpError::EmptyData);
        }
        let dim = gps[0].dim();
        if let Some(g) = gps.iter().find(|g| g.dim() != dim) {
            return Err(GpError::DimensionMismatch {
                what: "input dimension of component GPs",
                expected: dim,
                got: g.dim(),
            });
        }
        Ok(Self {
            mode,
            gps,
            n_out,
            reading: Sigma2Reading::default(),
            scale: Vec::new(),
        })
    }

    /// The same GPs with σ²(s) read as `reading`; `scale` is each component's (mean, std) of the actions the GPs
    /// were fitted on standardised (required, one per component, when `reading.normalize_y`; else empty).
    pub fn with_reading(mut self, reading: Sigma2Reading, scale: Vec<(f64, f64)>) -> Result<Self> {
        let expected = if reading.normalize_y { self.n_out } else { 0 };
        if scale.len() != expected {
            return Err(GpError::DimensionMismatch {
                what: "(mean, std) pairs of the standardised actions",
                expected,
                got: scale.len(),
            });
        }
        for &(mean, std) in &scale {
            check_finite("action mean", &[mean], 1)?;
            crate::kernel::check_positive("action std", std)?;
        }
        self.reading = reading;
        self.scale = scale;
        Ok(self)
    }

    /// How σ²(s) is read.
    pub fn reading(&self) -> Sigma2Reading {
        self.reading
    }

    /// Per component (mean, std) of the actions when `normalize_y`, else empty.
    pub fn scale(&self) -> &[(f64, f64)] {
        &self.scale
    }

    /// Var_i(s) and f_i(s) of component `c` in the reading's units, from the GP's latent variance `v` and mean
    /// `mean` (standardised when `normalize_y`): scikit-learn's `predict`, the last step.
    #[inline]
    fn read_out(&self, c: usize, gp: &ExactGp<K>, v: f64, mean: &mut f64) -> f64 {
        let v = if self.reading.noise_in_sigma2 {
            v + gp.noise()
        } else {
            v
        };
        match self.scale.get(c) {
            Some(&(m, std)) => {
                *mean = *mean * std + m;
                v * std * std
            }
            None => v,
        }
    }

    /// The output mode.
    pub fn mode(&self) -> OutputMode {
        self.mode
    }
    /// The component GPs.
    pub fn gps(&self) -> &[ExactGp<K>] {
        &self.gps
    }
    /// Action dimension m.
    pub fn n_outputs(&self) -> usize {
        self.n_out
    }
    /// State dimension.
    pub fn dim(&self) -> usize {
        self.gps[0].dim()
    }

    /// Advice for one state, writing f(s) into `mean` and every Var_i(s) into `variances`; returns σ²(s).
    pub fn advise_into(
        &self,
        s: &[f64],
        ws: &mut TeacherWorkspace,
        mean: &mut [f64],
        variances: &mut [f64],
    ) -> Result<f64> {
        self.advise_until(s, ws, mean, variances, None)
    }

    /// [`MultiOutputGp::advise_into`] for eq. 16's gate σ²(s) < `t_gp`, stopped as soon as the gate is
    /// settled against the teacher: σ²(s) = max_i Var_i(s) (eq. 14), so in the per-output mode (eq. 13) the
    /// first Var_i(s) ≥ `t_gp`, the outputs taken in order, settles it whatever the others are. Returns σ²(s)
    /// with `mean` and `variances` exactly as `advise_into` writes them when σ²(s) < `t_gp`; otherwise a
    /// value ≥ `t_gp` that is a lower bound of σ²(s) (the largest Var_i(s) computed), with the buffers partly
    /// written. Comparing the value with `t_gp` gives `advise_into`'s decision on every input, NaNs included.
    pub fn advise_gated(
        &self,
        s: &[f64],
        t_gp: f64,
        ws: &mut TeacherWorkspace,
        mean: &mut [f64],
        variances: &mut [f64],
    ) -> Result<f64> {
        self.advise_until(s, ws, mean, variances, Some(t_gp))
    }

    /// The outputs in order, σ²(s) as the running max of Var_i(s); with `stop`, returned as soon as it is ≥ stop.
    fn advise_until(
        &self,
        s: &[f64],
        ws: &mut TeacherWorkspace,
        mean: &mut [f64],
        variances: &mut [f64],
        stop: Option<f64>,
    ) -> Result<f64> {
        if mean.len() != self.n_out || variances.len() != self.n_out {
            return Err(GpError::DimensionMismatch {
                what: "advice output buffers",
                expected: self.n_out,
                got: mean.len().min(variances.len()),
            });
        }
        match self.mode {
            OutputMode::Shared => {
                let gp = &self.gps[0];
                let v = gp.predict_with(s, &mut ws.gp, mean)?;
                for (c, (var, m)) in variances.iter_mut().zip(mean.iter_mut()).enumerate() {
                    *var = self.read_out(c, gp, v, m);
                }
                Ok(variances.iter().copied().fold(f64::NEG_INFINITY, f64::max))
            }
            OutputMode::PerOutput => {
                ws.one.resize(1, 0.0);
                let mut sigma2 = f64::NEG_INFINITY;
                for (c, gp) in self.gps.iter().enumerate() {
                    let v = gp.predict_with(s, &mut ws.gp, &mut ws.one)?;
                    variances[c] = self.read_out(c, gp, v, &mut ws.one[0]);
                    mean[c] = ws.one[0];
                    // Eq. 14: σ²(s) = max_i Var_i(s), folded in output order.
                    sigma2 = sigma2.max(variances[c]);
                    if stop.is_some_and(|t| sigma2 >= t) {
                        return Ok(sigma2);
                    }
                }
                Ok(sigma2)
            }
        }
    }

    /// Advice for one state (eq. 14).
    pub fn advise(&self, s: &[f64]) -> Result<Advice> {
        let mut mean = vec![0.0; self.n_out];
        let mut variances = vec![0.0; self.n_out];
        let sigma2 = self.advise_into(
            s,
            &mut TeacherWorkspace::default(),
            &mut mean,
            &mut variances,
        )?;
        Ok(Advice {
            mean,
            variances,
            sigma2,
        })
    }

    /// Advice for every row of `states`: f (rows × m) and σ² (rows).
    pub fn advise_batch(&self, states: &DMatrix<f64>) -> Result<(DMatrix<f64>, Vec<f64>)> {
        let rows = states.nrows();
        match self.mode {
            OutputMode::Shared => {
                let gp = &self.gps[0];
                let (mut mean, var) = gp.predict_batch(states)?;
                let sigma2 = (0..rows)
                    .map(|j| {
                        (0..self.n_out)
                            .map(|c| self.read_out(c, gp, var[j], &mut mean[(j, c)]))
                            .fold(f64::NEG_INFINITY, f64::max)
                    })
                    .collect();
                Ok((mean, sigma2))
            }
            OutputMode::PerOutput => {
                let mut mean = DMatrix::zeros(rows, self.n_out);
                let mut sigma2 = vec![f64::NEG_INFINITY; rows];
                for (c, gp) in self.gps.iter().enumerate() {
                    let (m, v) = gp.predict_batch(states)?;
                    for (j, s) in sigma2.iter_mut().enumerate() {
                        let mut mj = m[(j, 0)];
                        let vj = self.read_out(c, gp, v[j], &mut mj);
                        mean[(j, c)] = mj;
                        *s = s.max(vj);
                    }
                }
                Ok((mean, sigma2))
            }
        }
    }
}

#[derive(Serialize, Deserialize)]
struct SavedTeacher {
    format: String,
    mode: OutputMode,
    gps: Vec<serde_json::Value>,
    /// Absent in files of the default reading (and in files written before readings existed).
    #[serde(default, skip_serializing_if = "Sigma2Reading::is_default")]
    reading: Sigma2Reading,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    scale: Vec<(f64, f64)>,
}

const FORMAT: &str = "tag-gp/multi/1";

impl<K: Kernel + Serialize + for<'de> Deserialize<'de>> MultiOutputGp<K> {
    /// Serialises the model (hyperparameters and training data of every component) as JSON.
    pub fn to_json(&self) -> Result<String> {
        let gps = self
            .gps
            .iter()
            .map(|g| {
                g.to_json().and_then(|s| {
                    serde_json::from_str(&s).map_err(|e| GpError::Malformed(e.to_string()))
                })
            })
            .collect::<Result<Vec<_>>>()?;
        serde_json::to_string(&SavedTeacher {
            format: FORMAT.into(),
            mode: self.mode,
            gps,
            reading: self.reading,
            scale: self.scale.clone(),
        })
        .map_err(|e| GpError::Malformed(e.to_string()))
    }

    /// Loads a model written by [`MultiOutputGp::to_json`], re-factorising every component.
    pub fn from_json(s: &str) -> Result<Self> {
        let saved: SavedTeacher =
            serde_json::from_str(s).map_err(|e| GpError::Malformed(e.to_string()))?;
        if saved.format != FORMAT {
            return Err(GpError::Malformed(format!(
                "unknown format {:?}, expected {FORMAT:?}",
                saved.format
            )));
        }
        let gps = saved
            .gps
            .iter()
            .map(|v| ExactGp::from_json(&v.to_string()))
            .collect::<Result<Vec<_>>>()?;
        Self::from_gps(saved.mode, gps)?.with_reading(saved.reading, saved.scale)
    }

    /// Writes the model to a file atomically.
    pub fn save(&self, path: &std::path::Path) -> Result<()> {
        crate::io::write_atomic(path, &self.to_json()?)
    }

    /// Reads a model written by [`MultiOutputGp::save`].
    pub fn load(path: &std::path::Path) -> Result<Self> {
        Self::from_json(&crate::io::read(path)?)
    }
}
