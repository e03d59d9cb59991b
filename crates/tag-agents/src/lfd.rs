//! The learning-from-demonstration baselines of the paper's Table II, each a core of the off-policy shell with
//! SAC underneath ([`SacCore`]) and the same demonstrations as TAG:
//!
//! * [`SacFd`]: SAC from demonstrations, after DQfD (Hester et al. 2018) and Nair et al. 2018: a permanent
//!   demonstration buffer, minibatches with a fixed share of demonstration transitions, and a behaviour-cloning
//!   term on the actor gated by the Q-filter;
//! * [`GailSac`]: GAIL (Ho & Ermon 2016) in the off-policy form of DAC (Kostrikov et al. 2019): a discriminator
//!   D(s, a) trained by binary cross-entropy on demonstration pairs against replay samples with a gradient
//!   penalty, and SAC on the discriminator's reward only;
//! * [`VailSac`]: VAIL (Peng et al. 2019): the discriminator encodes (s, a) into a Gaussian latent z and
//!   classifies z, with the KL to N(0, I) held at I_c by a dual variable β; reward and SAC as in GAIL-SAC.
//!
//! `docs/agents.md` lists every choice, its reason and the source's value.

use candle_core::{D, Device, Tensor};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use tag_envs::Demonstrations;

use crate::agent::Losses;
use crate::buffer::{Batch, ReplayBuffer};
use crate::checkpoint::Parts;
use crate::error::{AgentError, Result, check_spaces};
use crate::nn::{Adam, Mlp};
use crate::offpolicy::{OffPolicy, OffPolicyCore, Schedule, batch_tensors, finite_loss};
use crate::sac::{SacConfig, SacCore};

// ---------------------------------------------------------------------------------------------------------
// Demonstrations as transitions.

/// The demonstrations as (s, a, r, s', terminated) transitions in a buffer that is never overwritten
/// (its capacity is their number), actions mapped to [−1, 1]^m like the replay's.
///
/// The files hold per episode its states, actions and rewards and whether the last step terminated. s' of
/// pair t is the state of pair t + 1; the last pair of a terminated episode gets s' = s (never used: there
/// is no bootstrapping from a terminal state); the last pair of an episode that was cut or truncated has no
/// s' and is left out of the transitions.
pub struct DemoBuffer {
    buffer: ReplayBuffer,
    /// FNV-1a over the stored values: a resumed run must see the same demonstrations.
    fingerprint: u64,
}

impl DemoBuffer {
    /// The transitions of `demos` for an env with `obs_dim`-D observations and the action box
    /// [`low`, `high`].
    pub fn new(demos: &Demonstrations, obs_dim: usize, low: &[f64], high: &[f64]) -> Result<Self> {
        if demos.state_dim != obs_dim || demos.action_dim != low.len() {
            return Err(AgentError::InvalidConfig {
                name: "demonstrations",
                value: format!(
                    "state dim {}, action dim {} for an env of {obs_dim} and {}",
                    demos.state_dim,
                    demos.action_dim,
                    low.len()
                ),
                hint: "record the demonstrations on the env the learner trains on",
            });
        }
        let mut rows = Vec::new();
        for ep in &demos.episodes {
            for t in 0..ep.len() {
                let last = t + 1 == ep.len();
                let next = if !last {
                    ep.states[t + 1].clone()
                } else if ep.terminated {
                    ep.states[t].clone()
                } else {
                    continue;
                };
                rows.push((t, ep, next, last && ep.terminated));
            }
        }
        if rows.is_empty() {
            return Err(AgentError::InvalidConfig {
                name: "demonstrations",
                value: "0 transitions".into(),
                hint: "give at least one demonstration step with a known next state",
            });
        }
        let action_box = tag_envs::ActionBox::new(low, high)?;
        let mut buffer = ReplayBuffer::new(obs_dim, low.len(), rows.len())?;
        let mut fingerprint = 0xcbf2_9ce4_8422_2325u64;
        for (t, ep, next, terminated) in rows {
            let a = action_box.to_unit(&ep.actions[t]);
            for x in ep.states[t]
                .iter()
                .chain(&a)
                .chain(&next)
                .chain([&ep.rewards[t]])
            {
                for byte in x.to_bits().to_le_bytes() {
                    fingerprint = (fingerprint ^ byte as u64).wrapping_mul(0x0100_0000_01b3);
                }
            }
            buffer.push(&ep.states[t], &a, ep.rewards[t], &next, terminated)?;
        }
        Ok(Self {
            buffer,
            fingerprint,
        })
    }

    /// Transitions stored.
    pub fn len(&self) -> usize {
        self.buffer.len()
    }

    /// Whether none are stored (never, once built).
    pub fn is_empty(&self) -> bool {
        self.buffer.is_empty()
    }

    /// `n` transitions drawn uniformly with replacement.
    pub fn sample(&self, n: usize, rng: &mut ChaCha8Rng) -> Result<Batch> {
        // With replacement: n may exceed the number of pairs (50 in the paper's setting).
        let mut out = Batch {
            len: 0,
            obs: Vec::new(),
            action: Vec::new(),
            reward: Vec::new(),
            next_obs: Vec::new(),
            terminated: Vec::new(),
        };
        let mut left = n;
        while left > 0 {
            let k = left.min(self.buffer.len());
            append(&mut out, &self.buffer.sample(k, rng)?);
            left -= k;
        }
        Ok(out)
    }

    fn check_fingerprint(&self, v: &serde_json::Value) -> Result<()> {
        let saved = v
            .get("demo_fingerprint")
            .and_then(serde_json::Value::as_str);
        if saved != Some(self.fingerprint.to_string().as_str()) {
            return Err(AgentError::Checkpoint(
                "the checkpoint was written with other demonstrations; resume with the same ones or start in a \
                 fresh directory"
                    .into(),
            ));
        }
        Ok(())
    }
}

/// Appends the rows of `b` to `out`.
fn append(out: &mut Batch, b: &Batch) {
    out.len += b.len;
    out.obs.extend_from_slice(&b.obs);
    out.action.extend_from_slice(&b.action);
    out.reward.extend_from_slice(&b.reward);
    out.next_obs.extend_from_slice(&b.next_obs);
    out.terminated.extend_from_slice(&b.terminated);
}

fn bad(name: &'static str, value: f64, hint: &'static str) -> AgentError {
    AgentError::InvalidConfig {
        name,
        value: value.to_string(),
        hint,
    }
}

// ---------------------------------------------------------------------------------------------------------
// SACfD.

/// SACfD's hyperparameters: SAC's, and the demonstration share and behaviour-cloning weight.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SacFdConfig {
    /// SAC underneath.
    #[serde(flatten)]
    pub sac: SacConfig,
    /// Share of each minibatch drawn from the demonstrations (Nair et al.: 128 of 1024 = 0.125).
    pub demo_share: f64,
    /// λ_BC, the weight of the behaviour-cloning term mean_i 1{Q-filter} ‖π(s_i) − a_i‖² over the
    /// demonstration rows of the minibatch, added to SAC's actor loss.
    pub bc_weight: f64,
    /// Nair et al.'s Q-filter: clone a demonstration action only where Q(s, a_demo) > Q(s, π(s)).
    pub q_filter: bool,
}

impl Default for SacFdConfig {
    fn default() -> Self {
        Self {
            sac: SacConfig::default(),
            demo_share: 0.125,
            bc_weight: 1.0,
            q_filter: true,
        }
    }
}

impl SacFdConfig {
    fn validate(&self) -> Result<()> {
        self.sac.validate()?;
        if !(self.demo_share > 0.0 && self.demo_share < 1.0) {
            return Err(bad(
                "demo_share",
                self.demo_share,
                "the demonstration share of a minibatch must lie in (0, 1)",
            ));
        }
        let n_demo = self.demo_rows();
        if n_demo == 0 || n_demo >= self.sac.batch_size {
            return Err(bad(
                "demo_share",
                self.demo_share,
                "demo_share × batch_size must round to at least 1 and leave at least 1 replay row",
            ));
        }
        if !(self.bc_weight.is_finite() && self.bc_weight >= 0.0) {
            return Err(bad(
                "bc_weight",
                self.bc_weight,
                "the behaviour-cloning weight must be finite and >= 0",
            ));
        }
        Ok(())
    }

    /// Demonstration rows per minibatch: round(demo_share × batch_size).
    pub fn demo_rows(&self) -> usize {
        (self.demo_share * self.sac.batch_size as f64).round() as usize
    }
}

/// SACfD inside the off-policy shell.
pub type SacFd = OffPolicy<SacFdCore>;

/// SACfD's SAC, demonstrations and minibatch mix.
pub struct SacFdCore {
    cfg: SacFdConfig,
    sac: SacCore,
    demos: DemoBuffer,
}

impl SacFd {
    /// SACfD for `obs_dim`-D observations, the action box [`low`, `high`] and the demonstrations `demos`.
    pub fn new(
        obs_dim: usize,
        low: &[f64],
        high: &[f64],
        cfg: SacFdConfig,
        demos: &Demonstrations,
    ) -> Result<Self> {
        cfg.validate()?;
        let act_dim = check_spaces("SACfD", obs_dim, low, high)?;
        let demos = DemoBuffer::new(demos, obs_dim, low, high)?;
        let (seed, capacity) = (cfg.sac.seed, cfg.sac.buffer_capacity);
        OffPolicy::build(obs_dim, low, high, seed, capacity, |rng, dev| {
            Ok(SacFdCore {
                sac: SacCore::new(obs_dim, act_dim, cfg.sac.clone(), rng, dev)?,
                cfg,
                demos,
            })
        })
    }
}

impl SacFdCore {
    /// The minibatch of a gradient step: the replay rows, then `demo_rows` demonstration rows.
    pub fn mix(&self, replay: &Batch, rng: &mut ChaCha8Rng) -> Result<Batch> {
        let mut b = replay.clone();
        append(&mut b, &self.demos.sample(self.cfg.demo_rows(), rng)?);
        Ok(b)
    }

    /// The behaviour-cloning term on the demonstration rows `obs`, `act` (the last rows of a minibatch):
    /// λ_BC · mean_i m_i ‖π(s_i) − a_i‖², m_i = 1{Q(s_i, a_i) > Q(s_i, π(s_i))} under the Q-filter, else 1;
    /// π(s) = tanh(μ(s)), the actor's deterministic action. On candle's autograd: the reference of the host
    /// form `SacCore::bc_term` (tests only).
    #[cfg(test)]
    pub(crate) fn bc_term(&self, obs: &Tensor, act: &Tensor) -> Result<Tensor> {
        let pi = self.sac.mean_action(obs)?;
        let sq = (&pi - act)?.sqr()?.sum_keepdim(D::Minus1)?;
        let masked = if self.cfg.q_filter {
            let q_demo = self.sac.q_min_frozen(obs, act)?;
            let q_pi = self.sac.q_min_frozen(obs, &pi.detach())?;
            let mask = q_demo
                .gt(&q_pi)?
                .to_dtype(candle_core::DType::F32)?
                .detach();
            (sq * mask)?
        } else {
            sq
        };
        Ok((masked.mean_all()? * self.cfg.bc_weight)?)
    }
}

impl OffPolicyCore for SacFdCore {
    type Config = SacFdConfig;

    fn name(&self) -> &'static str {
        "SACfD"
    }

    fn config(&self) -> &SacFdConfig {
        &self.cfg
    }

    fn schedule(&self) -> Schedule {
        Schedule {
            replay_batch: self.cfg.sac.batch_size - self.cfg.demo_rows(),
            ..self.sac.schedule()
        }
    }

    fn random_action(&self, act_dim: usize, rng: &mut ChaCha8Rng) -> Vec<f64> {
        SacCore::random_action(act_dim, rng)
    }

    fn explore(&self, obs: &Tensor, rng: &mut ChaCha8Rng) -> Result<Vec<f64>> {
        self.sac.explore(obs, rng)
    }

    fn deterministic(&self, obs: &Tensor) -> Result<Vec<f64>> {
        self.sac.deterministic(obs)
    }

    /// SAC's host step on the mixed minibatch with the behaviour-cloning term added to the actor's loss
    /// (`SacCore::bc_term`, the host form of [`SacFdCore::bc_term`]). The term reads the critics at the
    /// start of the step (before SAC's critic update) for its Q-filter; its gradient reaches the actor through
    /// SAC's actor step.
    fn gradient_step(&mut self, replay: &Batch, rng: &mut ChaCha8Rng) -> Result<Losses> {
        let batch = self.mix(replay, rng)?;
        let from = batch.len - self.cfg.demo_rows();
        let bc = self
            .sac
            .bc_term(&batch, from, self.cfg.bc_weight, self.cfg.q_filter)?;
        self.sac.step_host_with("SACfD", &batch, rng, Some(bc))
    }

    fn parts(&mut self) -> Parts<'_> {
        self.sac.parts()
    }

    fn extra_state(&self) -> serde_json::Value {
        serde_json::json!({ "demo_fingerprint": self.demos.fingerprint.to_string() })
    }

    fn load_extra_state(&mut self, v: &serde_json::Value) -> Result<()> {
        self.demos.check_fingerprint(v)
    }
}

// ---------------------------------------------------------------------------------------------------------
// The adversarial baselines: GAIL-SAC and VAIL-SAC.

/// The discriminator's settings, shared by GAIL-SAC and VAIL-SAC.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DiscriminatorConfig {
    /// Hidden widths (DAC: 100-100; ours: the learner's width, see `docs/agents.md`).
    pub hidden: Vec<usize>,
    /// Adam learning rate (DAC: 1e-3).
    pub lr: f64,
    /// Weight λ of the gradient penalty mean (‖∇_x D(x̂)‖ − 1)² on interpolates x̂ (DAC: 10; 0: none).
    pub grad_penalty: f64,
    /// Demonstration and replay rows per discriminator step (each).
    pub batch_size: usize,
    /// Latent size of VAIL's encoder (unused by GAIL).
    pub latent_dim: usize,
    /// VAIL's information constraint I_c on the mean KL (Peng et al.: 0.5).
    pub i_c: f64,
    /// VAIL's dual step α_β (Peng et al.: 1e-5).
    pub beta_lr: f64,
    /// VAIL's initial β.
    pub beta_init: f64,
}

impl Default for DiscriminatorConfig {
    fn default() -> Self {
        Self {
            hidden: vec![100, 100],
            lr: 1e-3,
            grad_penalty: 10.0,
            batch_size: 256,
            latent_dim: 32,
            i_c: 0.5,
            beta_lr: 1e-5,
            beta_init: 0.0,
        }
    }
}

impl DiscriminatorConfig {
    fn validate(&self) -> Result<()> {
        crate::error::check_network(self.lr, 0.0, &self.hidden, None)?;
        if !(self.grad_penalty.is_finite() && self.grad_penalty >= 0.0) {
            return Err(bad(
                "disc.grad_penalty",
                self.grad_penalty,
                "the gradient-penalty weight must be finite and >= 0",
            ));
        }
        if self.batch_size == 0 {
            return Err(bad("disc.batch_size", 0.0, "give at least 1 row"));
        }
        if self.latent_dim == 0 {
            return Err(bad(
                "disc.latent_dim",
                0.0,
                "give at least 1 latent dimension",
            ));
        }
        for (name, x) in [
            ("disc.i_c", self.i_c),
            ("disc.beta_lr", self.beta_lr),
            ("disc.beta_init", self.beta_init),
        ] {
            if !(x.is_finite() && x >= 0.0) {
                return Err(bad(name, x, "must be finite and >= 0"));
            }
        }
        Ok(())
    }
}

/// GAIL-SAC's and VAIL-SAC's hyperparameters: SAC's and the discriminator's.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct AdversarialConfig {
    /// SAC underneath.
    #[serde(flatten)]
    pub sac: SacConfig,
    /// The discriminator.
    pub disc: DiscriminatorConfig,
}

/// Which discriminator.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Bottleneck {
    /// GAIL: D(s, a) = σ(f(s, a)), f an MLP.
    None,
    /// VAIL: z ~ N(μ(s, a), σ²(s, a)), D = σ(w·z + b), KL(q(z|s, a) ‖ N(0, I)) held at I_c.
    Variational,
}

/// A discriminator between demonstration pairs (label 1) and replay samples (label 0), whose logit is the
/// policy's reward: log D − log(1 − D), DAC's form, which for D = σ(l) is the logit l itself.
pub struct Discriminator {
    cfg: DiscriminatorConfig,
    kind: Bottleneck,
    /// GAIL: (s, a) → logit. VAIL: (s, a) → (μ, log σ) of z.
    net: Mlp,
    /// VAIL's linear classifier z → logit.
    head: Option<Mlp>,
    opt: Adam,
    /// VAIL's dual variable.
    beta: f64,
    dev: Device,
}

/// What one discriminator step measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DiscriminatorStep {
    /// The binary cross-entropy.
    pub bce: f64,
    /// Accuracy on the step's rows (logit > 0 for demonstrations, < 0 for replay).
    pub accuracy: f64,
    /// The gradient penalty (before its weight).
    pub grad_penalty: f64,
    /// VAIL's mean KL (0 for GAIL).
    pub kl: f64,
    /// VAIL's β after the step (0 for GAIL).
    pub beta: f64,
}

impl Discriminator {
    /// A discriminator for (s, a) inputs of `in_dim` = obs + act dimensions.
    pub fn new(
        in_dim: usize,
        cfg: DiscriminatorConfig,
        kind: Bottleneck,
        rng: &mut ChaCha8Rng,
        dev: &Device,
    ) -> Result<Self> {
        cfg.validate()?;
        let out = match kind {
            Bottleneck::None => 1,
            Bottleneck::Variational => 2 * cfg.latent_dim,
        };
        let net = Mlp::layered(in_dim, &cfg.hidden, out, rng, dev)?;
        let head = match kind {
            Bottleneck::None => None,
            Bottleneck::Variational => Some(Mlp::new(&[cfg.latent_dim, 1], rng, dev)?),
        };
        let mut vars = net.vars();
        if let Some(h) = &head {
            vars.extend(h.vars());
        }
        Ok(Self {
            opt: Adam::new(vars, cfg.lr)?,
            beta: cfg.beta_init,
            cfg,
            kind,
            net,
            head,
            dev: dev.clone(),
        })
    }

    /// VAIL's current β.
    pub fn beta(&self) -> f64 {
        self.beta
    }

    /// (μ, log σ) of VAIL's latent.
    fn encode(&self, x: &Tensor, frozen: bool) -> Result<(Tensor, Tensor)> {
        let out = self.net.forward_fused(x, frozen)?;
        let k = self.cfg.latent_dim;
        Ok((
            out.narrow(1, 0, k)?,
            out.narrow(1, k, k)?.clamp(-10f32, 5f32)?,
        ))
    }

    /// The logits of rows `x` = [s, a]; VAIL samples z (training) or takes z = μ (`rng` = None).
    fn logits(
        &self,
        x: &Tensor,
        frozen: bool,
        rng: Option<&mut ChaCha8Rng>,
    ) -> Result<(Tensor, Option<Tensor>)> {
        match (self.kind, &self.head) {
            (Bottleneck::Variational, Some(head)) => {
                let (mu, log_std) = self.encode(x, frozen)?;
                let z = match rng {
                    Some(rng) => {
                        let n = mu.elem_count();
                        let eps: Vec<f32> = (0..n)
                            .map(|_| rng.sample::<f32, _>(StandardNormal))
                            .collect();
                        let eps = Tensor::from_vec(eps, mu.shape(), &self.dev)?;
                        (&mu + (log_std.exp()? * eps)?)?
                    }
                    None => mu.clone(),
                };
                // KL(N(μ, σ²) ‖ N(0, I)) per row = ½ Σ (μ² + σ² − 1 − 2 log σ).
                let kl = ((mu.sqr()? + (log_std.affine(2.0, 0.0)?.exp()?))?
                    - log_std.affine(2.0, 1.0)?)?
                .sum_keepdim(D::Minus1)?
                .affine(0.5, 0.0)?;
                let l = head.forward_fused(&z, frozen)?;
                Ok((l, Some(kl)))
            }
            _ => {
                let l = self.net.forward_fused(x, frozen)?;
                Ok((l, None))
            }
        }
    }

    /// The policy's reward for rows `x` = [s, a]: the logit (VAIL at z = μ), no gradient.
    pub fn reward(&self, x: &Tensor) -> Result<Tensor> {
        Ok(self.logits(x, true, None)?.0.detach())
    }

    /// One step on demonstration rows `expert` against replay rows `policy` (both [s, a], the same number
    /// of rows): BCE + λ · gradient penalty (+ β (KL − I_c) for VAIL), then VAIL's dual step
    /// β ← max(0, β + α_β (KL − I_c)).
    pub fn step(
        &mut self,
        expert: &Tensor,
        policy: &Tensor,
        rng: &mut ChaCha8Rng,
    ) -> Result<DiscriminatorStep> {
        let n = expert.dims()[0];
        let x = Tensor::cat(&[expert, policy], 0)?;
        let (l, kl) = self.logits(&x, false, Some(&mut *rng))?;
        let l_e = l.narrow(0, 0, n)?;
        let l_p = l.narrow(0, n, policy.dims()[0])?;
        // BCE with logits: −log σ(l_e) − log(1 − σ(l_p)) = softplus(−l_e) + softplus(l_p).
        let bce = (softplus(&l_e.neg()?)?.mean_all()? + softplus(&l_p)?.mean_all()?)?;
        let mut loss = bce.clone();
        let mut gp_value = 0.0;
        if self.cfg.grad_penalty > 0.0 && self.kind == Bottleneck::None {
            let eps: Vec<f32> = (0..n).map(|_| rng.random_range(0.0f32..1.0)).collect();
            let eps = Tensor::from_vec(eps, (n, 1), &self.dev)?;
            let mix =
                (expert.broadcast_mul(&eps)? + policy.broadcast_mul(&eps.affine(-1.0, 1.0)?)?)?;
            let g = self.net.input_gradient(&mix)?;
            let norm = (g.sqr()?.sum_keepdim(D::Minus1)? + 1e-12)?.sqrt()?;
            let gp = (norm - 1.0)?.sqr()?.mean_all()?;
            gp_value = finite_loss("discriminator", "grad_penalty", &gp)?;
            loss = (loss + (gp * self.cfg.grad_penalty)?)?;
        }
        let mut kl_value = 0.0;
        if let Some(kl) = kl {
            let kl_mean = kl.mean_all()?;
            kl_value = finite_loss("discriminator", "kl", &kl_mean)?;
            loss = (loss + kl_mean.affine(self.beta, -self.beta * self.cfg.i_c)?)?;
        }
        let bce_value = finite_loss("discriminator", "bce", &bce)?;
        finite_loss("discriminator", "loss", &loss)?;
        self.opt.minimize(&loss, None)?;
        if self.kind == Bottleneck::Variational {
            self.beta = dual_step(self.beta, self.cfg.beta_lr, kl_value, self.cfg.i_c);
        }
        let correct = |t: &Tensor, sign: f32| -> Result<f64> {
            let v = t.flatten_all()?.to_vec1::<f32>()?;
            Ok(v.iter().filter(|&&x| x * sign > 0.0).count() as f64)
        };
        let accuracy = (correct(&l_e, 1.0)? + correct(&l_p, -1.0)?) / (n + policy.dims()[0]) as f64;
        Ok(DiscriminatorStep {
            bce: bce_value,
            accuracy,
            grad_penalty: gp_value,
            kl: kl_value,
            beta: self.beta,
        })
    }

    fn parts<'a>(&'a mut self, p: Parts<'a>) -> Parts<'a> {
        let p = p.net("disc", &self.net);
        let p = match &self.head {
            Some(h) => p.net("disc_head", h),
            None => p,
        };
        p.adam("adam_disc", &mut self.opt)
    }
}

/// VAIL's dual update β ← max(0, β + α_β (KL − I_c)).
pub fn dual_step(beta: f64, beta_lr: f64, kl: f64, i_c: f64) -> f64 {
    (beta + beta_lr * (kl - i_c)).max(0.0)
}

/// softplus(x) = log(1 + eˣ), computed as max(x, 0) + log(1 + e^{−|x|}).
fn softplus(x: &Tensor) -> Result<Tensor> {
    Ok((x.relu()? + (x.abs()?.neg()?.exp()? + 1.0)?.log()?)?)
}

/// GAIL-SAC inside the off-policy shell.
pub type GailSac = OffPolicy<AdversarialCore>;
/// VAIL-SAC inside the off-policy shell.
pub type VailSac = OffPolicy<AdversarialCore>;

/// SAC on a discriminator's reward.
pub struct AdversarialCore {
    name: &'static str,
    cfg: AdversarialConfig,
    sac: SacCore,
    disc: Discriminator,
    demos: DemoBuffer,
}

impl AdversarialCore {
    /// GAIL-SAC (`Bottleneck::None`) or VAIL-SAC (`Bottleneck::Variational`) for `obs_dim`-D observations,
    /// the action box [`low`, `high`] and the demonstrations `demos`.
    pub fn learner(
        kind: Bottleneck,
        obs_dim: usize,
        low: &[f64],
        high: &[f64],
        cfg: AdversarialConfig,
        demos: &Demonstrations,
    ) -> Result<OffPolicy<Self>> {
        let name = match kind {
            Bottleneck::None => "GAIL-SAC",
            Bottleneck::Variational => "VAIL-SAC",
        };
        cfg.sac.validate()?;
        cfg.disc.validate()?;
        let act_dim = check_spaces(name, obs_dim, low, high)?;
        let demos = DemoBuffer::new(demos, obs_dim, low, high)?;
        let (seed, capacity) = (cfg.sac.seed, cfg.sac.buffer_capacity);
        OffPolicy::build(obs_dim, low, high, seed, capacity, |rng, dev| {
            let sac = SacCore::new(obs_dim, act_dim, cfg.sac.clone(), rng, dev)?;
            let disc = Discriminator::new(obs_dim + act_dim, cfg.disc.clone(), kind, rng, dev)?;
            Ok(AdversarialCore {
                name,
                cfg,
                sac,
                disc,
                demos,
            })
        })
    }

    /// The discriminator.
    pub fn discriminator(&self) -> &Discriminator {
        &self.disc
    }
}

impl OffPolicyCore for AdversarialCore {
    type Config = AdversarialConfig;

    fn name(&self) -> &'static str {
        self.name
    }

    fn config(&self) -> &AdversarialConfig {
        &self.cfg
    }

    fn schedule(&self) -> Schedule {
        self.sac.schedule()
    }

    fn random_action(&self, act_dim: usize, rng: &mut ChaCha8Rng) -> Vec<f64> {
        SacCore::random_action(act_dim, rng)
    }

    fn explore(&self, obs: &Tensor, rng: &mut ChaCha8Rng) -> Result<Vec<f64>> {
        self.sac.explore(obs, rng)
    }

    fn deterministic(&self, obs: &Tensor) -> Result<Vec<f64>> {
        self.sac.deterministic(obs)
    }

    /// A discriminator step on demonstration pairs against the replay minibatch's first rows, then SAC's
    /// step on the minibatch with its rewards replaced by the discriminator's (the env's reward is not used).
    fn gradient_step(&mut self, replay: &Batch, rng: &mut ChaCha8Rng) -> Result<Losses> {
        let [obs, act, ..] = batch_tensors(replay, self.sac.device())?;
        let k = self.cfg.disc.batch_size.min(replay.len);
        let expert = self.demos.sample(k, rng)?;
        let [e_obs, e_act, ..] = batch_tensors(&expert, self.sac.device())?;
        let e = Tensor::cat(&[e_obs, e_act], 1)?;
        let p = Tensor::cat(&[obs.narrow(0, 0, k)?, act.narrow(0, 0, k)?], 1)?;
        let d = self.disc.step(&e, &p, rng)?;
        let reward = self.disc.reward(&Tensor::cat(&[&obs, &act], 1)?)?;
        let batch = Batch {
            reward: reward.flatten_all()?.to_vec1::<f32>()?,
            ..replay.clone()
        };
        let mut losses = self.sac.step_host(self.name, &batch, rng)?;
        losses.extend([
            ("disc_bce", d.bce),
            ("disc_accuracy", d.accuracy),
            ("disc_grad_penalty", d.grad_penalty),
        ]);
        if self.disc.kind == Bottleneck::Variational {
            losses.extend([("disc_kl", d.kl), ("beta", d.beta)]);
        }
        Ok(losses)
    }

    fn parts(&mut self) -> Parts<'_> {
        let p = self.sac.parts();
        self.disc.parts(p)
    }

    fn extra_state(&self) -> serde_json::Value {
        serde_json::json!({
            "demo_fingerprint": self.demos.fingerprint.to_string(),
            "beta_bits": self.disc.beta.to_bits(),
        })
    }

    fn load_extra_state(&mut self, v: &serde_json::Value) -> Result<()> {
        self.demos.check_fingerprint(v)?;
        let bits = v
            .get("beta_bits")
            .and_then(serde_json::Value::as_u64)
            .ok_or_else(|| AgentError::Checkpoint("the checkpoint lacks β".into()))?;
        self.disc.beta = f64::from_bits(bits);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;

    use super::*;

    fn toy_demos(n: usize) -> Demonstrations {
        // One terminated episode of n pairs on a 2-D state, the expert's action a = s (inside the box).
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let states: Vec<Vec<f64>> = (0..n)
            .map(|_| vec![rng.random_range(-0.9..0.9), rng.random_range(-0.9..0.9)])
            .collect();
        let ep = tag_envs::DemoEpisode {
            seed: None,
            actions: states.clone(),
            rewards: vec![1.0; n],
            states,
            terminated: true,
            truncated: false,
            cut: false,
            full_return: None,
        };
        Demonstrations {
            provenance: tag_envs::Provenance {
                env: "toy".into(),
                expert: "a = s".into(),
                seed: 0,
                date: "2026-12-15".into(),
                command: "unit test".into(),
            },
            state_dim: 2,
            action_dim: 2,
            episodes: vec![ep],
        }
    }

    fn small_sac() -> SacConfig {
        SacConfig {
            hidden: vec![16, 16],
            batch_size: 16,
            warmup_steps: 16,
            ..SacConfig::default()
        }
    }

    #[test]
    fn demonstrations_become_transitions_with_next_states() {
        let d = toy_demos(5);
        let b = DemoBuffer::new(&d, 2, &[-1.0; 2], &[1.0; 2]).unwrap();
        assert_eq!(b.len(), 5, "a terminated episode keeps its last pair");
        let mut cut = d.clone();
        cut.episodes[0].terminated = false;
        cut.episodes[0].cut = true;
        let b = DemoBuffer::new(&cut, 2, &[-1.0; 2], &[1.0; 2]).unwrap();
        assert_eq!(
            b.len(),
            4,
            "the last pair of a cut episode has no next state"
        );
        let e = DemoBuffer::new(&d, 3, &[-1.0; 2], &[1.0; 2])
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("demonstrations"), "{e}");
    }

    #[test]
    fn a_sacfd_minibatch_has_the_configured_demonstration_share() {
        let cfg = SacFdConfig {
            sac: small_sac(),
            demo_share: 0.25,
            ..SacFdConfig::default()
        };
        let agent = SacFd::new(2, &[-1.0; 2], &[1.0; 2], cfg, &toy_demos(10)).unwrap();
        let core = agent.core();
        let s = core.schedule();
        assert_eq!((s.batch_size, s.replay_batch), (16, 12));
        // Replay rows are marked by an impossible state (5, 5); the demonstration rows are the demos'.
        let replay = Batch {
            len: 12,
            obs: vec![5.0; 24],
            action: vec![0.0; 24],
            reward: vec![0.0; 12],
            next_obs: vec![5.0; 24],
            terminated: vec![0.0; 12],
        };
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let b = core.mix(&replay, &mut rng).unwrap();
        assert_eq!(b.len, 16);
        let demo_rows = b.obs.chunks(2).filter(|r| r[0] != 5.0).count();
        assert_eq!(demo_rows, 4, "round(0.25 × 16) demonstration rows");
        assert!(b.obs[..24].iter().all(|&x| x == 5.0), "replay rows first");
        // Bad shares are errors naming the field.
        for share in [0.0, 1.0, 0.01, f64::NAN] {
            let cfg = SacFdConfig {
                sac: small_sac(),
                demo_share: share,
                ..SacFdConfig::default()
            };
            let e = SacFd::new(2, &[-1.0; 2], &[1.0; 2], cfg, &toy_demos(10))
                .err()
                .unwrap()
                .to_string();
            assert!(e.contains("demo_share"), "{share}: {e}");
        }
    }

    /// SACfD's host step (behaviour cloning on the host) against the reference on candle's autograd (the BC term as
    /// a candle tensor added to SAC's actor loss on candle's autograd): the same losses, step after step, with
    /// and without the Q-filter.
    #[test]
    fn the_host_sacfd_step_matches_the_candle_step() {
        for q_filter in [true, false] {
            let cfg = SacFdConfig {
                sac: small_sac(),
                q_filter,
                bc_weight: 2.0,
                ..SacFdConfig::default()
            };
            let mk = || SacFd::new(2, &[-1.0; 2], &[1.0; 2], cfg.clone(), &toy_demos(10)).unwrap();
            let (mut host, mut cand) = (mk(), mk());
            let mut data = ChaCha8Rng::seed_from_u64(8);
            let mut v = |n: usize| -> Vec<f32> {
                (0..n).map(|_| data.random_range(-1.0f32..1.0)).collect()
            };
            let replay = Batch {
                len: 12,
                obs: v(24),
                action: v(24),
                reward: v(12),
                next_obs: v(24),
                terminated: vec![0.0; 12],
            };
            let (mut rng_h, mut rng_c) =
                (ChaCha8Rng::seed_from_u64(1), ChaCha8Rng::seed_from_u64(1));
            let dev = Device::Cpu;
            for step in 0..3 {
                let h = host.core.gradient_step(&replay, &mut rng_h).unwrap();
                let core = &mut cand.core;
                let batch = core.mix(&replay, &mut rng_c).unwrap();
                let t = batch_tensors(&batch, &dev).unwrap();
                let (n, k) = (batch.len, core.cfg.demo_rows());
                let bc = core
                    .bc_term(
                        &t[0].narrow(0, n - k, k).unwrap(),
                        &t[1].narrow(0, n - k, k).unwrap(),
                    )
                    .unwrap();
                let c = core
                    .sac
                    .step_reference("SACfD", t, &mut rng_c, Some(("bc", bc)))
                    .unwrap();
                assert_eq!(h.len(), c.len());
                for ((name, a), (name_c, b)) in h.iter().zip(&c) {
                    assert_eq!(name, name_c);
                    assert!(
                        (a - b).abs() <= 1e-3 * (1.0 + b.abs()),
                        "q_filter {q_filter}, step {step}, {name}: host {a} vs candle {b}"
                    );
                }
            }
        }
    }

    #[test]
    fn the_bc_term_is_zero_where_the_q_filter_rejects() {
        let mk = |q_filter| {
            let cfg = SacFdConfig {
                sac: small_sac(),
                q_filter,
                bc_weight: 2.0,
                ..SacFdConfig::default()
            };
            SacFd::new(2, &[-1.0; 2], &[1.0; 2], cfg, &toy_demos(10)).unwrap()
        };
        let (on, off) = (mk(true), mk(false));
        let core = on.core();
        let dev = Device::Cpu;
        // For each state, the worse of two candidate actions under the (random) critics, and one worse than
        // the policy's own action: every row is rejected by the Q-filter.
        let mut obs = Vec::new();
        let mut act = Vec::new();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        while obs.len() < 2 * 8 {
            let s = [
                rng.random_range(-1.0f32..1.0),
                rng.random_range(-1.0f32..1.0),
            ];
            let a = [
                rng.random_range(-1.0f32..1.0),
                rng.random_range(-1.0f32..1.0),
            ];
            let st = Tensor::from_slice(&s, (1, 2), &dev).unwrap();
            let at = Tensor::from_slice(&a, (1, 2), &dev).unwrap();
            let pi = core.sac.mean_action(&st).unwrap().detach();
            let q = |t: &Tensor| {
                core.sac
                    .q_min_frozen(&st, t)
                    .unwrap()
                    .to_vec2::<f32>()
                    .unwrap()[0][0]
            };
            if q(&at) < q(&pi) {
                obs.extend(s);
                act.extend(a);
            }
        }
        let o = Tensor::from_slice(&obs, (8, 2), &dev).unwrap();
        let a = Tensor::from_slice(&act, (8, 2), &dev).unwrap();
        let filtered = on
            .core()
            .bc_term(&o, &a)
            .unwrap()
            .to_scalar::<f32>()
            .unwrap();
        assert_eq!(filtered, 0.0);
        // Without the filter the same rows are cloned (the two learners share their seed, so their nets).
        let plain = off
            .core()
            .bc_term(&o, &a)
            .unwrap()
            .to_scalar::<f32>()
            .unwrap();
        assert!(plain > 0.0, "{plain}");
    }

    fn toy_pairs(n: usize, expert: bool, rng: &mut ChaCha8Rng) -> Tensor {
        // Expert: a = s; random: a uniform on the box.
        let mut v = Vec::with_capacity(4 * n);
        for _ in 0..n {
            let s = [
                rng.random_range(-0.9f32..0.9),
                rng.random_range(-0.9f32..0.9),
            ];
            let a = if expert {
                s
            } else {
                [
                    rng.random_range(-1.0f32..1.0),
                    rng.random_range(-1.0f32..1.0),
                ]
            };
            v.extend(s);
            v.extend(a);
        }
        Tensor::from_vec(v, (n, 4), &Device::Cpu).unwrap()
    }

    fn held_out_accuracy(d: &Discriminator, rng: &mut ChaCha8Rng) -> f64 {
        let e = d
            .reward(&toy_pairs(500, true, rng))
            .unwrap()
            .flatten_all()
            .unwrap();
        let p = d
            .reward(&toy_pairs(500, false, rng))
            .unwrap()
            .flatten_all()
            .unwrap();
        let e = e.to_vec1::<f32>().unwrap();
        let p = p.to_vec1::<f32>().unwrap();
        (e.iter().filter(|&&x| x > 0.0).count() + p.iter().filter(|&&x| x < 0.0).count()) as f64
            / 1000.0
    }

    #[test]
    fn the_discriminators_separate_expert_from_random_pairs() {
        for kind in [Bottleneck::None, Bottleneck::Variational] {
            let mut rng = ChaCha8Rng::seed_from_u64(4);
            let cfg = DiscriminatorConfig {
                hidden: vec![32, 32],
                ..DiscriminatorConfig::default()
            };
            let mut d = Discriminator::new(4, cfg, kind, &mut rng, &Device::Cpu).unwrap();
            let before = held_out_accuracy(&d, &mut rng);
            // GAIL's gradient penalty (λ = 10) holds its slope near 1, so it separates more slowly than
            // VAIL's: 2000 steps of 64 + 64 rows (measured: 0.89 held-out after 2000, 0.99 for VAIL).
            for _ in 0..2000 {
                let e = toy_pairs(64, true, &mut rng);
                let p = toy_pairs(64, false, &mut rng);
                d.step(&e, &p, &mut rng).unwrap();
            }
            let after = held_out_accuracy(&d, &mut rng);
            assert!(
                after >= 0.85,
                "{kind:?}: held-out accuracy {before} → {after}"
            );
        }
    }

    #[test]
    fn the_gradient_penalty_uses_the_exact_input_gradient() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let net = Mlp::new(&[3, 8, 8, 1], &mut rng, &Device::Cpu).unwrap();
        let x = [0.3f32, -0.2, 0.7];
        let g = net
            .input_gradient(&Tensor::from_slice(&x, (1, 3), &Device::Cpu).unwrap())
            .unwrap()
            .to_vec2::<f32>()
            .unwrap();
        let f = |x: &[f32]| {
            let t = Tensor::from_slice(x, (1, 3), &Device::Cpu).unwrap();
            net.forward(&t).unwrap().to_vec2::<f32>().unwrap()[0][0] as f64
        };
        for i in 0..3 {
            let h = 1e-2f32;
            let (mut up, mut dn) = (x, x);
            up[i] += h;
            dn[i] -= h;
            let fd = (f(&up) - f(&dn)) / (2.0 * h as f64);
            assert!(
                (fd - g[0][i] as f64).abs() < 1e-3,
                "dim {i}: {fd} vs {}",
                g[0][i]
            );
        }
    }

    #[test]
    fn beta_rises_while_the_kl_exceeds_i_c_and_falls_back_to_zero_below_it() {
        let (lr, i_c) = (1e-5, 0.5);
        let mut beta = 0.0;
        let mut last = beta;
        for _ in 0..100 {
            beta = dual_step(beta, lr, 1.5, i_c);
            assert!(beta > last);
            last = beta;
        }
        assert!((beta - 100.0 * lr).abs() < 1e-12, "{beta}");
        for _ in 0..300 {
            beta = dual_step(beta, lr, 0.1, i_c);
            assert!(beta <= last);
            last = beta;
        }
        assert_eq!(beta, 0.0, "held at 0 once the constraint is slack");
        // The discriminator applies it to its own KL: a fresh encoder's KL is far above 0.5 at first.
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let cfg = DiscriminatorConfig {
            hidden: vec![16],
            beta_lr: 1e-2,
            ..DiscriminatorConfig::default()
        };
        let mut d =
            Discriminator::new(4, cfg, Bottleneck::Variational, &mut rng, &Device::Cpu).unwrap();
        let e = toy_pairs(32, true, &mut rng);
        let p = toy_pairs(32, false, &mut rng);
        let s = d.step(&e, &p, &mut rng).unwrap();
        assert_eq!(s.beta, dual_step(0.0, 1e-2, s.kl, 0.5));
        assert_eq!(s.beta > 0.0, s.kl > 0.5, "kl {}", s.kl);
    }
}
