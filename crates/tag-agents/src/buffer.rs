//! A replay buffer with seeded uniform sampling (Algorithm 2's D).

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::error::{AgentError, Result};

/// A sampled minibatch, row-major `f32` arrays ready for tensors.
#[derive(Clone, Debug, PartialEq)]
pub struct Batch {
    /// Rows.
    pub len: usize,
    /// `len × obs_dim`.
    pub obs: Vec<f32>,
    /// `len × act_dim`.
    pub action: Vec<f32>,
    /// `len`.
    pub reward: Vec<f32>,
    /// `len × obs_dim`.
    pub next_obs: Vec<f32>,
    /// `len`: 1 where s_{t+1} is terminal (no bootstrapping), 0 otherwise (truncation included).
    pub terminated: Vec<f32>,
}

#[cfg(test)]
impl Batch {
    /// A batch of uniform draws in [−1, 1) (every `terminal_every`-th row terminal), for the host steps' tests.
    pub(crate) fn random(
        rows: usize,
        o: usize,
        m: usize,
        terminal_every: usize,
        rng: &mut ChaCha8Rng,
    ) -> Self {
        let mut v =
            |n: usize| -> Vec<f32> { (0..n).map(|_| rng.random_range(-1.0f32..1.0)).collect() };
        Batch {
            len: rows,
            obs: v(rows * o),
            action: v(rows * m),
            reward: v(rows),
            next_obs: v(rows * o),
            terminated: (0..rows)
                .map(|i| (i % terminal_every == 0) as u8 as f32)
                .collect(),
        }
    }
}

/// A fixed-capacity ring buffer of transitions; the oldest is overwritten when full.
#[derive(Clone, Debug)]
pub struct ReplayBuffer {
    obs_dim: usize,
    act_dim: usize,
    capacity: usize,
    len: usize,
    next: usize,
    obs: Vec<f32>,
    action: Vec<f32>,
    reward: Vec<f32>,
    next_obs: Vec<f32>,
    terminated: Vec<f32>,
}

impl ReplayBuffer {
    /// An empty buffer for `capacity` transitions.
    pub fn new(obs_dim: usize, act_dim: usize, capacity: usize) -> Result<Self> {
        if capacity == 0 || obs_dim == 0 || act_dim == 0 {
            return Err(AgentError::InvalidConfig {
                name: "replay buffer",
                value: format!("capacity {capacity}, obs_dim {obs_dim}, act_dim {act_dim}"),
                hint: "capacity and both dimensions must be >= 1",
            });
        }
        Ok(Self {
            obs_dim,
            act_dim,
            capacity,
            len: 0,
            next: 0,
            obs: Vec::new(),
            action: Vec::new(),
            reward: Vec::new(),
            next_obs: Vec::new(),
            terminated: Vec::new(),
        })
    }

    /// Transitions stored.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether nothing is stored.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Capacity.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Stores (s, a, r, s', terminated); `action` is in the learner's own units.
    pub fn push(
        &mut self,
        obs: &[f64],
        action: &[f64],
        reward: f64,
        next_obs: &[f64],
        terminated: bool,
    ) -> Result<()> {
        crate::error::check_len("replay obs", obs, self.obs_dim)?;
        crate::error::check_len("replay next_obs", next_obs, self.obs_dim)?;
        crate::error::check_len("replay action", action, self.act_dim)?;
        crate::error::check_finite("replay transition", obs)?;
        crate::error::check_finite("replay transition", next_obs)?;
        crate::error::check_finite("replay transition", action)?;
        crate::error::check_finite("replay transition", &[reward])?;
        let term = if terminated { 1.0 } else { 0.0 };
        if self.len < self.capacity {
            self.obs.extend(obs.iter().map(|&x| x as f32));
            self.action.extend(action.iter().map(|&x| x as f32));
            self.reward.push(reward as f32);
            self.next_obs.extend(next_obs.iter().map(|&x| x as f32));
            self.terminated.push(term);
            self.len += 1;
        } else {
            let (i, o, a) = (self.next, self.obs_dim, self.act_dim);
            for (d, &x) in self.obs[i * o..(i + 1) * o].iter_mut().zip(obs) {
                *d = x as f32;
            }
            for (d, &x) in self.next_obs[i * o..(i + 1) * o].iter_mut().zip(next_obs) {
                *d = x as f32;
            }
            for (d, &x) in self.action[i * a..(i + 1) * a].iter_mut().zip(action) {
                *d = x as f32;
            }
            self.reward[i] = reward as f32;
            self.terminated[i] = term;
        }
        self.next = (self.next + 1) % self.capacity;
        Ok(())
    }

    /// `batch` transitions drawn uniformly with replacement from `rng`.
    pub fn sample(&self, batch: usize, rng: &mut ChaCha8Rng) -> Result<Batch> {
        if batch == 0 || self.len < batch {
            return Err(AgentError::BufferTooSmall {
                len: self.len,
                batch,
            });
        }
        let (o, a) = (self.obs_dim, self.act_dim);
        let mut out = Batch {
            len: batch,
            obs: Vec::with_capacity(batch * o),
            action: Vec::with_capacity(batch * a),
            reward: Vec::with_capacity(batch),
            next_obs: Vec::with_capacity(batch * o),
            terminated: Vec::with_capacity(batch),
        };
        for _ in 0..batch {
            let i = rng.random_range(0..self.len);
            out.obs.extend_from_slice(&self.obs[i * o..(i + 1) * o]);
            out.next_obs
                .extend_from_slice(&self.next_obs[i * o..(i + 1) * o]);
            out.action
                .extend_from_slice(&self.action[i * a..(i + 1) * a]);
            out.reward.push(self.reward[i]);
            out.terminated.push(self.terminated[i]);
        }
        Ok(out)
    }
}

impl ReplayBuffer {
    /// The stored arrays as named 1-D tensors `{prefix}.obs` … (nothing when empty) and the ring position,
    /// for a checkpoint.
    pub(crate) fn save(
        &self,
        prefix: &str,
        out: &mut Vec<(String, candle_core::Tensor)>,
    ) -> Result<(usize, usize)> {
        if self.len > 0 {
            let dev = candle_core::Device::Cpu;
            for (name, v) in [
                ("obs", &self.obs),
                ("action", &self.action),
                ("reward", &self.reward),
                ("next_obs", &self.next_obs),
                ("terminated", &self.terminated),
            ] {
                out.push((
                    format!("{prefix}.{name}"),
                    candle_core::Tensor::from_slice(v, v.len(), &dev)?,
                ));
            }
        }
        Ok((self.len, self.next))
    }

    /// Restores what [`ReplayBuffer::save`] wrote.
    pub(crate) fn load(
        &mut self,
        prefix: &str,
        map: &crate::state::TensorMap,
        (len, next): (usize, usize),
    ) -> Result<()> {
        if len > self.capacity
            || next >= self.capacity.max(1)
            || (len < self.capacity && next != len)
        {
            return Err(AgentError::Checkpoint(format!(
                "replay buffer position (len {len}, next {next}) does not fit capacity {}",
                self.capacity
            )));
        }
        let read = |name: &str, width: usize| -> Result<Vec<f32>> {
            if len == 0 {
                return Ok(Vec::new());
            }
            let v = map.get(&format!("{prefix}.{name}"))?.to_vec1::<f32>()?;
            if v.len() != len * width {
                return Err(AgentError::Checkpoint(format!(
                    "replay {name} holds {} values, expected {} × {width}",
                    v.len(),
                    len
                )));
            }
            Ok(v)
        };
        self.obs = read("obs", self.obs_dim)?;
        self.action = read("action", self.act_dim)?;
        self.reward = read("reward", 1)?;
        self.next_obs = read("next_obs", self.obs_dim)?;
        self.terminated = read("terminated", 1)?;
        self.len = len;
        self.next = next;
        Ok(())
    }
}
