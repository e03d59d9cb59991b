//! Teachers: a state in, an advice action and its confidence out.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use tag_envs::Demonstrations;
use tag_gp::{
    Family, FitOptions, GpParams, LocalConfig, LocalGp, MultiOutputGp, Noise, OutputMode,
    Sigma2Reading, StationaryKernel, TeacherWorkspace,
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

    /// [`Teacher::advise_into`] for eq. 16's gate σ²(s) < `t_gp`, which a teacher may stop computing once it
    /// is settled against it: `Some(v)` with v = σ²(s) and f(s) in `action` when v < `t_gp`; otherwise v ≥
    /// `t_gp` is a lower bound of σ²(s) and `action` may be partly written. `v < t_gp` is `advise_into`'s
    /// decision on every state. The default is `advise_into`; the GP teacher stops at the first action
    /// component whose variance reaches `t_gp` (eq. 14's σ²(s) is the max over them).
    fn advise_gated(&mut self, s: &[f64], t_gp: f64, action: &mut [f64]) -> Result<Option<f64>> {
        let _ = t_gp;
        self.advise_into(s, action)
    }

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
    /// `None` (the default): the exact GP on every demonstration pair. `Some`: the local GP of
    /// `tag_gp::LocalGp` (a k-d tree of exact GPs sharing one set of hyperparameters), whose advice costs the
    /// same at any number of pairs. Omitted from the serialised config when `None`, so the exact teacher's
    /// config (and every cell id that hashes it) is the same as before the option existed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub local: Option<LocalConfig>,
    /// How σ²(s) is read (eq. 10 on the raw actions by default; scikit-learn's `normalize_y`, the noise in σ²:
    /// [`Sigma2Reading`]). It sets the scale of T_gp. Omitted from the serialised config when it is the
    /// default, so the paper's reading keeps every cell id it had; another reading is part of the id.
    #[serde(skip_serializing_if = "Sigma2Reading::is_default")]
    pub sigma2: Sigma2Reading,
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
            local: None,
            sigma2: Sigma2Reading::default(),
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

/// The GP teacher (Section IV-B): the multi-output model of eqs. 13–14 fitted on demonstrations, exact or
/// local ([`GpTeacherConfig::local`]).
#[derive(Clone, Debug)]
pub struct GpTeacher {
    model: Model,
    ws: TeacherWorkspace,
    variances: Vec<f64>,
}

#[derive(Clone, Debug)]
enum Model {
    Exact(MultiOutputGp<StationaryKernel>),
    Local(LocalGp),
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
        let model = match config.local {
            None => Model::Exact(MultiOutputGp::fit_with(
                &params,
                config.mode,
                config.sigma2,
                &x,
                &y,
            )?),
            Some(_) if !config.sigma2.is_default() => {
                return Err(PolicyError::Unsupported(
                    "the local GP teacher reads σ² as eq. 10 on the raw actions only; drop `local` or the \
                     `sigma2` options (normalize_y, noise_in_sigma2)",
                ));
            }
            Some(local) => Model::Local(LocalGp::fit(&params, config.mode, &x, &y, local)?),
        };
        Ok(Self::with_model(model))
    }

    /// Wraps an already fitted exact model.
    pub fn from_model(model: MultiOutputGp<StationaryKernel>) -> Self {
        Self::with_model(Model::Exact(model))
    }

    fn with_model(model: Model) -> Self {
        let m = match &model {
            Model::Exact(g) => g.n_outputs(),
            Model::Local(g) => g.n_outputs(),
        };
        Self {
            model,
            ws: TeacherWorkspace::default(),
            variances: vec![0.0; m],
        }
    }

    /// The fitted exact model; for a local teacher, the model its shared hyperparameters were fitted with
    /// (on at most `LocalConfig::fit_points` pairs).
    pub fn model(&self) -> &MultiOutputGp<StationaryKernel> {
        match &self.model {
            Model::Exact(g) => g,
            Model::Local(g) => g.hyperparameter_model(),
        }
    }

    /// The local model, when the teacher is local.
    pub fn local(&self) -> Option<&LocalGp> {
        match &self.model {
            Model::Exact(_) => None,
            Model::Local(g) => Some(g),
        }
    }

    /// Saves the fitted exact teacher (hyperparameters and demonstrations) as JSON. A local teacher is not
    /// saved: refit it from its demonstrations (same config, same model).
    pub fn save(&self, path: &std::path::Path) -> Result<()> {
        match &self.model {
            Model::Exact(g) => Ok(g.save(path)?),
            Model::Local(_) => Err(PolicyError::Unsupported(
                "a local GP teacher is not saved to a file; refit it from its demonstrations with the same \
                 GpTeacherConfig (the fit is deterministic)",
            )),
        }
    }

    /// Loads a teacher written by [`GpTeacher::save`].
    pub fn load(path: &std::path::Path) -> Result<Self> {
        Ok(Self::from_model(MultiOutputGp::load(path)?))
    }
}

impl Teacher for GpTeacher {
    fn state_dim(&self) -> usize {
        match &self.model {
            Model::Exact(g) => g.dim(),
            Model::Local(g) => g.dim(),
        }
    }
    fn action_dim(&self) -> usize {
        self.variances.len()
    }
    /// f(s) and σ²(s) = max_i Var_i(s) (eq. 14); a GP teacher always advises.
    fn advise_into(&mut self, s: &[f64], action: &mut [f64]) -> Result<Option<f64>> {
        let (ws, var) = (&mut self.ws, &mut self.variances);
        Ok(Some(match &self.model {
            Model::Exact(g) => g.advise_into(s, ws, action, var)?,
            Model::Local(g) => g.advise_into(s, ws, action, var)?,
        }))
    }
    /// Per action component in order (eq. 13), stopping at the first Var_i(s) ≥ `t_gp`: on the states where the
    /// teacher is not confident (most of them, early in training) one GP's variance instead of m.
    fn advise_gated(&mut self, s: &[f64], t_gp: f64, action: &mut [f64]) -> Result<Option<f64>> {
        let (ws, var) = (&mut self.ws, &mut self.variances);
        Ok(Some(match &self.model {
            Model::Exact(g) => g.advise_gated(s, t_gp, ws, action, var)?,
            Model::Local(g) => g.advise_gated(s, t_gp, ws, action, var)?,
        }))
    }
    fn advise_batch(&mut self, states: &[Vec<f64>]) -> Result<Vec<Advised>> {
        if let Some(s) = states.iter().find(|s| s.len() != self.state_dim()) {
            return Err(PolicyError::DimensionMismatch {
                what: "state",
                expected: self.state_dim(),
                got: s.len(),
            });
        }
        let exact = match &self.model {
            Model::Exact(g) if !states.is_empty() => g,
            // A local teacher advises state by state (each from its own leaf).
            _ => return states.iter().map(|s| self.advise(s)).collect(),
        };
        let x = DMatrix::from_fn(states.len(), self.state_dim(), |i, d| states[i][d]);
        let (mean, sigma2) = exact.advise_batch(&x)?;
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
