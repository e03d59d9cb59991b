//! Teachers: a state in, an advice action and its confidence out.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use tag_envs::Demonstrations;
use tag_gp::{
    Family, FitOptions, GpParams, MultiOutputGp, Noise, OutputMode, StationaryKernel,
    TeacherWorkspace,
};

use crate::error::{PolicyError, Result, check_finite};

/// One advice: `Some((f(s), σ²(s)))`, or `None` when the teacher has none for s.
pub type Advised = Option<(Vec<f64>, f64)>;

/// A teacher: for a state s, an advice action f(s) and its confidence σ²(s) (small = confident), or no advice.
pub trait Teacher {
    /// State dimension.
    fn state_dim(&self) -> usize;
    /// Action dimension m.
    fn action_dim(&self) -> usize;
    /// Writes f(s) into `action` and returns `Some(σ²(s))`, or `None` when the teacher has no advice for s.
    fn advise_into(&mut self, s: &[f64], action: &mut [f64]) -> Result<Option<f64>>;

    /// Advice for one state: `Some((f(s), σ²(s)))` or `None`.
    fn advise(&mut self, s: &[f64]) -> Result<Advised> {
        let mut a = vec![0.0; self.action_dim()];
        Ok(self.advise_into(s, &mut a)?.map(|v| (a, v)))
    }

    /// Advice for a batch of states.
    fn advise_batch(&mut self, states: &[Vec<f64>]) -> Result<Vec<Advised>> {
        states.iter().map(|s| self.advise(s)).collect()
    }
}

/// The GP kernel of a teacher, as configuration (omitted fields take the defaults).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct KernelConfig {
    /// Squared exponential (eq. 7, the default) or a Matérn ν (eq. 8).
    pub family: Family,
    /// Initial length-scale l (fitted from here).
    pub length_scale: f64,
    /// One length-scale per state dimension instead of one (opt-in).
    pub ard: bool,
    /// A signal variance σ_f² (opt-in; it rescales σ²(s) and so the meaning of T_gp).
    pub amplitude: Option<f64>,
}

impl Default for KernelConfig {
    fn default() -> Self {
        Self {
            family: Family::SquaredExponential,
            length_scale: 1.0,
            ard: false,
            amplitude: None,
        }
    }
}

/// How a [`GpTeacher`] is built: kernel, noise, output mode and fitting options.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GpTeacherConfig {
    /// The kernel.
    pub kernel: KernelConfig,
    /// σ_n²: fixed or fitted (eq. 9).
    pub noise: Noise,
    /// One GP per action component (the paper's eq. 13) or shared hyperparameters.
    pub mode: OutputMode,
    /// The LML optimiser (eq. 12).
    pub fit: FitOptions,
}

impl Default for GpTeacherConfig {
    fn default() -> Self {
        Self {
            kernel: KernelConfig::default(),
            noise: Noise::Fitted {
                init: 1e-3,
                bounds: (1e-6, 1e-1),
            },
            mode: OutputMode::PerOutput,
            fit: FitOptions {
                n_restarts: 2,
                ..FitOptions::default()
            },
        }
    }
}

impl GpTeacherConfig {
    fn kernel(&self, state_dim: usize) -> Result<StationaryKernel> {
        let k = &self.kernel;
        let kernel = if k.ard {
            StationaryKernel::ard(k.family, &vec![k.length_scale; state_dim])?
        } else {
            StationaryKernel::isotropic(k.family, k.length_scale)?
        };
        Ok(match k.amplitude {
            Some(a) => kernel.with_amplitude(a)?,
            None => kernel,
        })
    }
}

/// The GP teacher (Section IV-B): the multi-output model of eqs. 13–14 fitted on demonstrations.
#[derive(Clone, Debug)]
pub struct GpTeacher {
    model: MultiOutputGp<StationaryKernel>,
    ws: TeacherWorkspace,
    variances: Vec<f64>,
}

impl GpTeacher {
    /// Fits the teacher on every state–action pair of `demos`.
    pub fn fit(demos: &Demonstrations, config: &GpTeacherConfig) -> Result<Self> {
        let (states, actions) = (demos.states(), demos.actions());
        if states.is_empty() {
            return Err(PolicyError::Demonstrations(
                "no state-action pairs; record demonstrations first".into(),
            ));
        }
        let x = DMatrix::from_fn(states.len(), demos.state_dim, |i, d| states[i][d]);
        let y = DMatrix::from_fn(actions.len(), demos.action_dim, |i, c| actions[i][c]);
        let params = GpParams::new(config.kernel(demos.state_dim)?)
            .noise(config.noise)
            .fit_options(config.fit);
        Ok(Self::from_model(MultiOutputGp::fit(
            &params,
            config.mode,
            &x,
            &y,
        )?))
    }

    /// Wraps an already fitted model.
    pub fn from_model(model: MultiOutputGp<StationaryKernel>) -> Self {
        let m = model.n_outputs();
        Self {
            model,
            ws: TeacherWorkspace::default(),
            variances: vec![0.0; m],
        }
    }

    /// The fitted model.
    pub fn model(&self) -> &MultiOutputGp<StationaryKernel> {
        &self.model
    }

    /// Saves the fitted teacher (hyperparameters and demonstrations) as JSON.
    pub fn save(&self, path: &std::path::Path) -> Result<()> {
        Ok(self.model.save(path)?)
    }

    /// Loads a teacher written by [`GpTeacher::save`].
    pub fn load(path: &std::path::Path) -> Result<Self> {
        Ok(Self::from_model(MultiOutputGp::load(path)?))
    }
}

impl Teacher for GpTeacher {
    fn state_dim(&self) -> usize {
        self.model.dim()
    }
    fn action_dim(&self) -> usize {
        self.model.n_outputs()
    }
    /// f(s) and σ²(s) = max_i Var_i(s) (eq. 14); a GP teacher always advises.
    fn advise_into(&mut self, s: &[f64], action: &mut [f64]) -> Result<Option<f64>> {
        Ok(Some(self.model.advise_into(
            s,
            &mut self.ws,
            action,
            &mut self.variances,
        )?))
    }
    fn advise_batch(&mut self, states: &[Vec<f64>]) -> Result<Vec<Advised>> {
        if states.is_empty() {
            return Ok(Vec::new());
        }
        let x = DMatrix::from_fn(states.len(), self.state_dim(), |i, d| {
            states[i].get(d).copied().unwrap_or(f64::NAN)
        });
        if let Some(s) = states.iter().find(|s| s.len() != self.state_dim()) {
            return Err(PolicyError::DimensionMismatch {
                what: "state",
                expected: self.state_dim(),
                got: s.len(),
            });
        }
        let (mean, sigma2) = self.model.advise_batch(&x)?;
        Ok((0..states.len())
            .map(|i| Some((mean.row(i).iter().copied().collect(), sigma2[i])))
            .collect())
    }
}

/// The Euclidean teacher of eq. 25 (TAE): the action of the nearest demonstration state when
/// min_i ‖s − s_i^d‖₂ ≤ T_eu, and no advice otherwise. Its σ² is reported as 0 (eq. 25 has no confidence
/// beyond the distance gate).
#[derive(Clone, Debug)]
pub struct EuclideanTeacher {
    states: Vec<Vec<f64>>,
    actions: Vec<Vec<f64>>,
    t_eu: f64,
}

impl EuclideanTeacher {
    /// A teacher over every pair of `demos` with distance threshold `t_eu` > 0.
    pub fn new(demos: &Demonstrations, t_eu: f64) -> Result<Self> {
        if !(t_eu.is_finite() && t_eu > 0.0) {
            return Err(PolicyError::InvalidParameter {
                name: "t_eu",
                value: t_eu,
                hint: "it must be finite and > 0",
            });
        }
        if demos.is_empty() {
            return Err(PolicyError::Demonstrations(
                "no state-action pairs; record demonstrations first".into(),
            ));
        }
        Ok(Self {
            states: demos.states(),
            actions: demos.actions(),
            t_eu,
        })
    }

    /// T_eu.
    pub fn t_eu(&self) -> f64 {
        self.t_eu
    }

    /// Index and distance of the nearest demonstration state.
    pub fn nearest(&self, s: &[f64]) -> (usize, f64) {
        let mut best = (0, f64::INFINITY);
        for (i, d) in self.states.iter().enumerate() {
            let d2: f64 = d.iter().zip(s).map(|(a, b)| (a - b) * (a - b)).sum();
            if d2 < best.1 {
                best = (i, d2);
            }
        }
        (best.0, best.1.sqrt())
    }
}

impl Teacher for EuclideanTeacher {
    fn state_dim(&self) -> usize {
        self.states[0].len()
    }
    fn action_dim(&self) -> usize {
        self.actions[0].len()
    }
    fn advise_into(&mut self, s: &[f64], action: &mut [f64]) -> Result<Option<f64>> {
        if s.len() != self.state_dim() {
            return Err(PolicyError::DimensionMismatch {
                what: "state",
                expected: self.state_dim(),
                got: s.len(),
            });
        }
        if action.len() != self.action_dim() {
            return Err(PolicyError::DimensionMismatch {
                what: "action buffer",
                expected: self.action_dim(),
                got: action.len(),
            });
        }
        check_finite("state", s)?;
        let (i, d) = self.nearest(s);
        if d <= self.t_eu {
            action.copy_from_slice(&self.actions[i]);
            Ok(Some(0.0))
        } else {
            Ok(None)
        }
    }
}
