//! Deep deterministic policy gradient (Lillicrap et al. 2016), the second value-based learner TAG wraps
//! (Section IV-E, Algorithm 2).

use candle_core::{Device, Tensor, Var};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::agent::{Agent, LearnerKind, Losses, Transition};
use crate::checkpoint::AgentState;
use crate::error::{AgentError, Result, check_network, check_spaces};
use crate::nn::{Adam, Mlp, clip_grad_norm};
use crate::offpolicy::{OffPolicyMemory, finite_loss};

/// DDPG hyperparameters. The paper fixes Adam lr 1e-3 and γ = 0.99; the rest are ours (`docs/agents.md`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DdpgConfig {
    /// Hidden widths of the actor and of the critic.
    pub hidden: Vec<usize>,
    /// Adam learning rate for actor and critic (paper: 1e-3).
    pub lr: f64,
    /// Discount γ (paper: 0.99).
    pub gamma: f64,
    /// Polyak coefficient τ of the target actor and critic.
    pub tau: f64,
    /// Minibatch size.
    pub batch_size: usize,
    /// Replay capacity.
    pub buffer_capacity: usize,
    /// Transitions observed before learning starts; `select_action` is uniform over the box until then.
    pub warmup_steps: usize,
    /// Gradient steps per observed transition once learning has started.
    pub updates_per_step: usize,
    /// Standard deviation of the Gaussian exploration noise, in units of half the action range.
    pub exploration_std: f64,
    /// Global gradient-norm clip; `None`: no clipping.
    pub max_grad_norm: Option<f64>,
    /// Seed of the initialisation, the noise and the minibatch sampling.
    pub seed: u64,
}

impl Default for DdpgConfig {
    fn default() -> Self {
        Self {
            hidden: vec![256, 256],
            lr: 1e-3,
            gamma: 0.99,
            tau: 0.005,
            batch_size: 256,
            buffer_capacity: 1_000_000,
            warmup_steps: 1_000,
            updates_per_step: 1,
            exploration_std: 0.1,
            max_grad_norm: None,
            seed: 0,
        }
    }
}

/// DDPG: a deterministic tanh actor μ_θ with Gaussian exploration noise, a critic Q_φ, and Polyak-averaged
/// target networks μ̄, Q̄. Actions are learned in [−1, 1]^m and mapped affinely to the env's box.
pub struct Ddpg {
    cfg: DdpgConfig,
    dev: Device,
    obs_dim: usize,
    act_dim: usize,
    actor: Mlp,
    critic: Mlp,
    actor_target: Mlp,
    critic_target: Mlp,
    actor_vars: Vec<Var>,
    critic_vars: Vec<Var>,
    opt_actor: Adam,
    opt_critic: Adam,
    mem: OffPolicyMemory,
    rng: ChaCha8Rng,
}

impl Ddpg {
    /// A fresh DDPG learner for `obs_dim`-D observations and the action box [`low`, `high`].
    pub fn new(obs_dim: usize, low: &[f64], high: &[f64], cfg: DdpgConfig) -> Result<Self> {
        let bad = |name, value: f64, hint| AgentError::InvalidConfig {
            name,
            value: value.to_string(),
            hint,
        };
        check_network(cfg.lr, cfg.gamma, &cfg.hidden, cfg.max_grad_norm)?;
        if !(cfg.tau > 0.0 && cfg.tau <= 1.0) {
            return Err(bad("tau", cfg.tau, "tau must lie in (0, 1]"));
        }
        if !(cfg.exploration_std.is_finite() && cfg.exploration_std >= 0.0) {
            return Err(bad(
                "exploration_std",
                cfg.exploration_std,
                "the noise std must be finite and >= 0",
            ));
        }
        if cfg.batch_size == 0 || cfg.buffer_capacity < cfg.batch_size {
            return Err(bad(
                "batch_size",
                cfg.batch_size as f64,
                "batch_size must be >= 1 and <= buffer_capacity",
            ));
        }
        let act_dim = check_spaces("DDPG", obs_dim, low, high)?;
        let dev = Device::Cpu;
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        let sizes = |i: usize, o: usize| {
            let mut s = vec![i];
            s.extend(&cfg.hidden);
            s.push(o);
            s
        };
        let actor = Mlp::new(&sizes(obs_dim, act_dim), &mut rng, &dev)?;
        let critic = Mlp::new(&sizes(obs_dim + act_dim, 1), &mut rng, &dev)?;
        let (actor_vars, critic_vars) = (actor.vars(), critic.vars());
        Ok(Self {
            opt_actor: Adam::new(actor_vars.clone(), cfg.lr)?,
            opt_critic: Adam::new(critic_vars.clone(), cfg.lr)?,
            actor_target: actor.deep_clone()?,
            critic_target: critic.deep_clone()?,
            mem: OffPolicyMemory::new(obs_dim, low, high, cfg.buffer_capacity)?,
            cfg,
            dev,
            obs_dim,
            act_dim,
            actor,
            critic,
            actor_vars,
            critic_vars,
            rng,
        })
    }

    fn obs_tensor(&self, obs: &[f64]) -> Result<Tensor> {
        self.mem.obs_tensor(obs, &self.dev)
    }

    fn to_env(&self, a: &[f64]) -> Vec<f64> {
        self.mem.to_env(a.iter().copied())
    }

    fn mu(net: &Mlp, obs: &Tensor) -> Result<Tensor> {
        Ok(net.forward(obs)?.tanh()?)
    }

    /// μ(s) with the parameters detached (targets, acting).
    fn mu_frozen(net: &Mlp, obs: &Tensor) -> Result<Tensor> {
        Ok(net.forward_frozen(obs)?.tanh()?)
    }

    fn q(net: &Mlp, obs: &Tensor, act: &Tensor) -> Result<Tensor> {
        net.forward(&Tensor::cat(&[obs, act], 1)?)
    }

    /// Q(s, a) with the parameters detached: the gradient flows to `act` only (targets, and the actor's loss,
    /// whose critic-parameter gradients would be discarded).
    fn q_frozen(net: &Mlp, obs: &Tensor, act: &Tensor) -> Result<Tensor> {
        net.forward_frozen(&Tensor::cat(&[obs, act], 1)?)
    }

    fn finite(loss: &'static str, t: &Tensor) -> Result<f64> {
        finite_loss("DDPG", loss, t)
    }

    /// One gradient step: critic on y = r + γ (1 − terminated) Q̄(s′, μ̄(s′)) with L_Q = mean (Q(s, a) − y)²,
    /// actor on L_μ = −mean Q(s, μ(s)) (eq. 23), then Polyak on both targets.
    pub fn gradient_step(&mut self) -> Result<Losses> {
        let b = self.mem.sample(self.cfg.batch_size, &mut self.rng)?;
        let (n, o, a) = (b.len, self.obs_dim, self.act_dim);
        let obs = Tensor::from_slice(&b.obs, (n, o), &self.dev)?;
        let act = Tensor::from_slice(&b.action, (n, a), &self.dev)?;
        let rew = Tensor::from_slice(&b.reward, (n, 1), &self.dev)?;
        let next = Tensor::from_slice(&b.next_obs, (n, o), &self.dev)?;
        let term = Tensor::from_slice(&b.terminated, (n, 1), &self.dev)?;
        let q_next = Self::q_frozen(
            &self.critic_target,
            &next,
            &Self::mu_frozen(&self.actor_target, &next)?,
        )?;
        let y = (rew + (q_next * term.affine(-1.0, 1.0)?)?.affine(self.cfg.gamma, 0.0)?)?.detach();
        let critic_loss = (Self::q(&self.critic, &obs, &act)? - y)?
            .sqr()?
            .mean_all()?;
        let critic = Self::finite("critic", &critic_loss)?;
        let mut grads = critic_loss.backward()?;
        if let Some(c) = self.cfg.max_grad_norm {
            clip_grad_norm(&mut grads, &self.critic_vars, c)?;
        }
        self.opt_critic.step(&grads)?;

        let actor_loss = (Self::q_frozen(&self.critic, &obs, &Self::mu(&self.actor, &obs)?)?
            .mean_all()?
            * -1.0)?;
        let actor = Self::finite("actor", &actor_loss)?;
        let mut grads = actor_loss.backward()?;
        if let Some(c) = self.cfg.max_grad_norm {
            clip_grad_norm(&mut grads, &self.actor_vars, c)?;
        }
        self.opt_actor.step(&grads)?;

        self.actor_target.polyak_from(&self.actor, self.cfg.tau)?;
        self.critic_target.polyak_from(&self.critic, self.cfg.tau)?;
        Ok(vec![("critic", critic), ("actor", actor)])
    }
}

impl Agent for Ddpg {
    fn name(&self) -> &'static str {
        "DDPG"
    }

    fn kind(&self) -> LearnerKind {
        LearnerKind::ValueBased
    }

    fn select_action(&mut self, obs: &[f64]) -> Result<Vec<f64>> {
        let x = self.obs_tensor(obs)?;
        if self.mem.warming_up(self.cfg.warmup_steps) {
            let a: Vec<f64> = (0..self.act_dim)
                .map(|_| self.rng.random_range(-1.0..1.0))
                .collect();
            return Ok(self.to_env(&a));
        }
        let mu = Self::mu_frozen(&self.actor, &x)?
            .flatten_all()?
            .to_vec1::<f32>()?;
        let a: Vec<f64> = mu
            .iter()
            .map(|&m| {
                let e: f64 = self.rng.sample(StandardNormal);
                (m as f64 + self.cfg.exploration_std * e).clamp(-1.0, 1.0)
            })
            .collect();
        Ok(self.to_env(&a))
    }

    fn act_deterministic(&self, obs: &[f64]) -> Result<Vec<f64>> {
        let x = self.obs_tensor(obs)?;
        let mu = Self::mu_frozen(&self.actor, &x)?
            .flatten_all()?
            .to_vec1::<f32>()?;
        Ok(self.to_env(&mu.iter().map(|&m| m as f64).collect::<Vec<_>>()))
    }

    fn observe(&mut self, t: &Transition) -> Result<()> {
        self.mem.observe(t)
    }

    fn save_state(&self) -> Result<AgentState> {
        let mut w = Vec::new();
        self.actor.named_tensors("actor", &mut w);
        self.critic.named_tensors("critic", &mut w);
        self.actor_target.named_tensors("actor_target", &mut w);
        self.critic_target.named_tensors("critic_target", &mut w);
        let mut t = Vec::new();
        self.opt_actor.named_moments("adam_actor", &mut t);
        self.opt_critic.named_moments("adam_critic", &mut t);
        let memory = self.mem.save(&mut t)?;
        let meta = serde_json::json!({
            "config": self.cfg,
            "rng": self.rng,
            "adam_steps": [self.opt_actor.steps(), self.opt_critic.steps()],
            "memory": memory,
        });
        Ok(AgentState::new(w, t, meta))
    }

    fn load_state(&mut self, s: &AgentState) -> Result<()> {
        s.check_config("DDPG", &self.cfg)?;
        self.actor.load_named("actor", &s.weights)?;
        self.critic.load_named("critic", &s.weights)?;
        self.actor_target.load_named("actor_target", &s.weights)?;
        self.critic_target.load_named("critic_target", &s.weights)?;
        let [a, c]: [u64; 2] = s.meta_field("adam_steps")?;
        self.opt_actor.load_moments("adam_actor", &s.tensors, a)?;
        self.opt_critic.load_moments("adam_critic", &s.tensors, c)?;
        self.mem.load(&s.tensors, &s.meta_field("memory")?)?;
        self.rng = s.meta_field("rng")?;
        Ok(())
    }

    fn update(&mut self) -> Result<Option<Losses>> {
        if !self.mem.ready(self.cfg.warmup_steps, self.cfg.batch_size) {
            return Ok(None);
        }
        let mut last = None;
        for _ in 0..self.cfg.updates_per_step {
            last = Some(self.gradient_step()?);
        }
        Ok(last)
    }
}
