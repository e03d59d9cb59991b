//! Observation and action spaces: Gymnasium's `Box`.

use rand::Rng;

use crate::error::{EnvError, Result, check_vector};

/// A bounded action box and its affine map to [−1, 1]^m, the units the learners act in: env action =
/// bias + scale · a with bias = (high + low) / 2 and scale = (high − low) / 2. The learners, the guided policy
/// (which clips the teacher's actions into it) and the teacher rollouts share this one type.
#[derive(Debug, Clone, PartialEq)]
pub struct ActionBox {
    low: Vec<f64>,
    high: Vec<f64>,
    scale: Vec<f64>,
    bias: Vec<f64>,
}

impl ActionBox {
    /// The box [`low`, `high`]; errors unless both have the same length ≥ 1, are finite and low < high in every
    /// component.
    pub fn new(low: &[f64], high: &[f64]) -> Result<Self> {
        if low.is_empty() || low.len() != high.len() {
            return Err(EnvError::Config(format!(
                "an action box needs as many lows as highs, at least one: {} and {}",
                low.len(),
                high.len()
            )));
        }
        if let Some(i) = (0..low.len())
            .find(|&i| !(low[i].is_finite() && high[i].is_finite() && low[i] < high[i]))
        {
            return Err(EnvError::Config(format!(
                "action box dimension {i} is [{}, {}]; give finite bounds with low < high",
                low[i], high[i]
            )));
        }
        Ok(Self {
            low: low.to_vec(),
            high: high.to_vec(),
            scale: low.iter().zip(high).map(|(l, h)| 0.5 * (h - l)).collect(),
            bias: low.iter().zip(high).map(|(l, h)| 0.5 * (h + l)).collect(),
        })
    }

    /// An env's action space as a box (its bounds must be finite).
    pub fn of(space: &BoxSpace) -> Result<Self> {
        Self::new(space.low(), space.high())
    }

    /// Number of components m.
    pub fn dim(&self) -> usize {
        self.low.len()
    }

    /// Lower bounds.
    pub fn low(&self) -> &[f64] {
        &self.low
    }

    /// Upper bounds.
    pub fn high(&self) -> &[f64] {
        &self.high
    }

    /// (high − low) / 2 per component: the env-unit length of one unit of [−1, 1].
    pub fn scale(&self) -> &[f64] {
        &self.scale
    }

    /// [−1, 1]^m → env units, each component clamped to [−1, 1] first.
    pub fn to_env(&self, a: &[f64]) -> Vec<f64> {
        a.iter()
            .zip(self.scale.iter().zip(&self.bias))
            .map(|(&x, (s, b))| b + s * x.clamp(-1.0, 1.0))
            .collect()
    }

    /// Env units → [−1, 1]^m, clamped.
    pub fn to_unit(&self, a: &[f64]) -> Vec<f64> {
        a.iter()
            .zip(self.scale.iter().zip(&self.bias))
            .map(|(&x, (s, b))| ((x - b) / s).clamp(-1.0, 1.0))
            .collect()
    }

    /// Clips `a` (env units) into the box, in place.
    pub fn clip(&self, a: &mut [f64]) {
        for (x, (l, h)) in a.iter_mut().zip(self.low.iter().zip(&self.high)) {
            *x = x.clamp(*l, *h);
        }
    }
}

/// A box-shaped space: a vector of `shape.iter().product()` reals, each within `[low[i], high[i]]`
/// (bounds may be infinite). Gymnasium's `spaces.Box` with `dtype=float64`.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxSpace {
    low: Vec<f64>,
    high: Vec<f64>,
    shape: Vec<usize>,
}

impl BoxSpace {
    /// A 1-D box with the given bounds. Errors when the lengths differ, a bound is NaN or `low > high`.
    pub fn new(low: Vec<f64>, high: Vec<f64>) -> Result<Self> {
        if low.len() != high.len() {
            return Err(EnvError::Config(format!(
                "BoxSpace bounds have {} lows and {} highs; give one low and one high per dimension",
                low.len(),
                high.len()
            )));
        }
        for (i, (l, h)) in low.iter().zip(&high).enumerate() {
            if l.is_nan() || h.is_nan() || l > h {
                return Err(EnvError::Config(format!(
                    "BoxSpace dimension {i} has bounds [{l}, {h}]; each low must be <= its high and neither NaN"
                )));
            }
        }
        let shape = vec![low.len()];
        Ok(Self { low, high, shape })
    }

    /// A 1-D box of `dim` dimensions, each within `[low, high]`.
    pub fn uniform(dim: usize, low: f64, high: f64) -> Result<Self> {
        Self::new(vec![low; dim], vec![high; dim])
    }

    /// Lower bounds, one per dimension.
    pub fn low(&self) -> &[f64] {
        &self.low
    }

    /// Upper bounds, one per dimension.
    pub fn high(&self) -> &[f64] {
        &self.high
    }

    /// The shape (always 1-D here: `[dim]`).
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    /// Number of components.
    pub fn dim(&self) -> usize {
        self.low.len()
    }

    /// Whether `x` has the right length and every component lies within its bounds.
    pub fn contains(&self, x: &[f64]) -> bool {
        x.len() == self.dim()
            && x.iter()
                .zip(self.low.iter().zip(&self.high))
                .all(|(v, (l, h))| *l <= *v && *v <= *h)
    }

    /// Clips `x` into the box, component by component.
    pub fn clip(&self, x: &[f64]) -> Vec<f64> {
        x.iter()
            .zip(self.low.iter().zip(&self.high))
            .map(|(v, (l, h))| v.clamp(*l, *h))
            .collect()
    }

    /// Checks that `x` has `dim()` finite components (it may lie outside the bounds).
    pub fn check(&self, what: &str, x: &[f64]) -> Result<()> {
        check_vector(&|| what.to_string(), x, self.dim())
    }

    /// A uniform sample from the box. Errors when a bound is infinite (no uniform distribution exists).
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> Result<Vec<f64>> {
        self.low
            .iter()
            .zip(&self.high)
            .enumerate()
            .map(|(i, (l, h))| {
                if !l.is_finite() || !h.is_finite() {
                    Err(EnvError::Config(format!(
                        "cannot sample uniformly from dimension {i} with bounds [{l}, {h}]; sample only from bounded boxes"
                    )))
                } else {
                    Ok(l + (h - l) * rng.random::<f64>())
                }
            })
            .collect()
    }
}
