//! SAC's gradient step on the host (`crate::host`): the losses of `reference.rs` (candle's autograd, tests only), in its order,
//! with their gradients written out. The actor's loss reaches its parameters through three pieces:
//! ∂Q_j/∂a from each critic's backward (input gradient only, as the reference's frozen critics), the tanh
//! squash, and log π's direct dependence on log σ and on a (its tanh correction).

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::SacCore;
use crate::agent::Losses;
use crate::buffer::Batch;
use crate::error::Result;
use crate::host::{Acts, BackwardBufs, HostNet, NetGrads, clamp_slope, concat_rows, min_split};
use crate::offpolicy::finite_value;

/// The host step's buffers, reused from one step to the next.
#[derive(Debug, Default)]
pub(crate) struct Scratch {
    actor_acts: Acts,
    q_acts: [Acts; 2],
    actor_grads: NetGrads,
    q_grads: [NetGrads; 2],
    sample: Squashed,
    y: Vec<f32>,
    g: Vec<f32>,
    g_a: Vec<f32>,
    tmp: BackwardBufs,
    /// The minibatch rows a critic's backward runs on.
    rows: Vec<usize>,
}

/// A term added to the actor's loss whose gradient reaches the actor through the mean head μ only (SACfD's
/// behaviour cloning): its value and ∂term/∂μ for the minibatch rows `from..`, `(rows − from) × m`.
#[derive(Debug)]
pub(crate) struct ActorTerm {
    pub(crate) name: &'static str,
    pub(crate) value: f32,
    pub(crate) from: usize,
    pub(crate) g_mu: Vec<f32>,
}

/// A batch of squashed-Gaussian samples a = tanh(μ + σ ε), log π(a|s), and what their backward needs.
#[derive(Debug, Default)]
struct Squashed {
    a: Vec<f32>,
    logp: Vec<f32>,
    eps: Vec<f32>,
    std: Vec<f32>,
    /// ∂(clamped log σ)/∂(raw log σ): 1 inside the bounds, 0 outside, ½ on a bound (candle's
    /// `maximum`/`minimum` backward).
    clamp_w: Vec<f32>,
}

impl Squashed {
    /// Samples from the actor's output `out` (rows × 2m: μ, then log σ before its clamp to `bounds`),
    /// drawing ε row-major from `rng` as `SacCore::sample_squashed` does, with
    /// log π(a|s) = Σ_i [log N(u_i; μ_i, σ_i) − log(1 − tanh²(u_i) + 1e-6)].
    fn draw(
        &mut self,
        out: &[f32],
        (rows, m): (usize, usize),
        (lo, hi): (f32, f32),
        rng: &mut ChaCha8Rng,
    ) {
        let n = rows * m;
        self.eps.clear();
        self.eps
            .extend((0..n).map(|_| rng.sample::<f32, _>(StandardNormal)));
        for v in [&mut self.a, &mut self.std, &mut self.clamp_w] {
            v.resize(n, 0.0);
        }
        self.logp.resize(rows, 0.0);
        let half_log_2pi = (0.5 * (2.0 * std::f64::consts::PI).ln()) as f32;
        let one = (1.0f64 + 1e-6) as f32;
        for (i, row) in out.chunks_exact(2 * m).enumerate() {
            let mut logp = 0.0f32;
            for j in 0..m {
                let k = i * m + j;
                let raw = row[m + j];
                let log_std = raw.max(lo).min(hi);
                self.clamp_w[k] = clamp_slope(raw, lo, hi);
                let (std, eps) = (log_std.exp(), self.eps[k]);
                self.std[k] = std;
                let a = (row[j] + std * eps).tanh();
                self.a[k] = a;
                let log_n = (eps * eps * -0.5 - log_std) - half_log_2pi;
                logp += log_n - (one - a * a).ln();
            }
            self.logp[i] = logp;
        }
    }

    /// ∂L/∂(actor output) (rows × 2m, into `out`) from ∂L/∂a (`g_a`, rows × m) and ∂L/∂log π (`g_logp`, the
    /// same for every row). With u = μ + σ ε: ∂a/∂u = 1 − a², ∂u/∂μ = 1, ∂u/∂log σ = σ ε; log π depends on
    /// a through −log(1 − a² + 1e-6) and on log σ directly (−1).
    fn backward(&self, g_a: &[f32], g_logp: f32, m: usize, out: &mut Vec<f32>) {
        let rows = self.logp.len();
        let one = (1.0f64 + 1e-6) as f32;
        out.resize(rows * 2 * m, 0.0);
        for (i, row) in out.chunks_exact_mut(2 * m).enumerate() {
            for j in 0..m {
                let k = i * m + j;
                let a = self.a[k];
                let ga = g_a[k] + g_logp * (2.0 * a / (one - a * a));
                let gu = ga * (1.0 - a * a);
                row[j] = gu;
                row[m + j] = (gu * self.std[k] * self.eps[k] - g_logp) * self.clamp_w[k];
            }
        }
    }
}

impl SacCore {
    /// One gradient step on the host: the reference step of `reference.rs` without an actor term, same order (critics,
    /// then the actor against the updated critics, then α, then Polyak, here fused into the critics' Adam pass),
    /// same random draws.
    pub(crate) fn step_host(
        &mut self,
        name: &'static str,
        b: &Batch,
        rng: &mut ChaCha8Rng,
    ) -> Result<Losses> {
        self.step_host_with(name, b, rng, None)
    }

    /// [`SacCore::step_host`] with `extra` added to the actor's loss (reported under its name, and inside
    /// the actor's loss, as the reference step reports its `actor_extra`).
    pub(crate) fn step_host_with(
        &mut self,
        name: &'static str,
        b: &Batch,
        rng: &mut ChaCha8Rng,
        extra: Option<ActorTerm>,
    ) -> Result<Losses> {
        if let Some(t) = &extra {
            finite_value(name, t.name, t.value as f64)?;
        }
        let mut s = std::mem::take(&mut self.scratch);
        let out = self.step_host_in(&mut s, name, b, rng, extra.as_ref());
        self.scratch = s;
        let mut losses = out?;
        if let Some(t) = extra {
            losses.push((t.name, t.value as f64));
        }
        Ok(losses)
    }

    fn step_host_in(
        &mut self,
        s: &mut Scratch,
        name: &'static str,
        b: &Batch,
        rng: &mut ChaCha8Rng,
        extra: Option<&ActorTerm>,
    ) -> Result<Losses> {
        let clip = self.cfg.max_grad_norm;
        let critic = finite_value(name, "critic", self.critic_grads(s, b, rng)? as f64)?;
        // The critics' Adam step, with the targets' Polyak averaging in the same pass (nothing reads the
        // targets again in this step).
        let [g1, g2] = &mut s.q_grads;
        let targets: Vec<_> = (self.q1_target.vars().into_iter())
            .chain(self.q2_target.vars())
            .collect();
        self.opt_critic.step_clipped_polyak(
            g1.slices_mut().chain(g2.slices_mut()).collect(),
            clip,
            &targets,
            self.cfg.tau,
        )?;

        let actor = finite_value(name, "actor", self.actor_grads(s, b, rng, extra)? as f64)?;
        self.opt_actor
            .step_clipped(s.actor_grads.slices_mut().collect(), clip)?;

        // Temperature: L_α = −mean(log α · (log π + H̄)), so ∂L_α/∂log α = −mean(log π + H̄).
        let log_alpha = self.log_alpha.as_tensor().to_vec1::<f32>()?[0];
        let h = self.target_entropy as f32;
        let mean_gap = s.sample.logp.iter().map(|&lp| lp + h).sum::<f32>() / b.len as f32;
        let alpha_l = finite_value(name, "alpha", -(mean_gap * log_alpha) as f64)?;
        if self.cfg.fixed_alpha.is_none() {
            self.opt_alpha
                .step_clipped(vec![&mut [-mean_gap][..]], clip)?;
        }

        Ok(vec![
            ("critic", critic),
            ("actor", actor),
            ("alpha_loss", alpha_l),
            ("alpha", self.alpha()?),
        ])
    }

    /// α = exp(log α) in `f32`.
    fn alpha_f32(&self) -> Result<f32> {
        Ok(self.log_alpha.as_tensor().to_vec1::<f32>()?[0].exp())
    }

    /// The actor on the `rows` states `obs`, ã ~ π(·|s) drawn from `rng` into `s.sample`, then the critic pair
    /// `q` (the targets Q̄_j or the online Q_j) on [s, ã] into `s.q_acts`.
    fn sample_and_score(
        &self,
        s: &mut Scratch,
        obs: &[f32],
        rows: usize,
        (actor, q): (&HostNet, &[HostNet; 2]),
        rng: &mut ChaCha8Rng,
    ) {
        let (o, m) = (obs.len() / rows, self.act_dim);
        let bounds = (self.cfg.log_std_min as f32, self.cfg.log_std_max as f32);
        s.actor_acts.input_mut(rows, o).copy_from_slice(obs);
        actor.forward(&mut s.actor_acts);
        s.sample.draw(s.actor_acts.output(), (rows, m), bounds, rng);
        for (net, acts) in q.iter().zip(&mut s.q_acts) {
            concat_rows(acts.input_mut(rows, o + m), obs, o, &s.sample.a, m);
            net.forward(acts);
        }
    }

    /// The critics' loss L_Q = ½ Σ_j mean (Q_j(s, a) − y)² with
    /// y = r + γ (1 − terminated) (min_j Q̄_j(s', a') − α log π(a'|s')), a' ~ π(·|s'); its gradients to
    /// Q_1's and Q_2's parameters go to `s.q_grads`. Draws a' from `rng`.
    pub(super) fn critic_grads(
        &self,
        s: &mut Scratch,
        b: &Batch,
        rng: &mut ChaCha8Rng,
    ) -> Result<f32> {
        let (n, m) = (b.len, self.act_dim);
        let o = b.obs.len() / n;
        let alpha = self.alpha_f32()?;
        let actor = self.actor.host()?;
        let targets = [self.q1_target.host()?, self.q2_target.host()?];

        // The target (no gradient).
        self.sample_and_score(s, &b.next_obs, n, (&actor, &targets), rng);
        let (q1, q2) = (s.q_acts[0].output(), s.q_acts[1].output());
        let gamma = self.cfg.gamma as f32;
        s.y.clear();
        s.y.extend((0..n).map(|i| {
            let soft = q1[i].min(q2[i]) - s.sample.logp[i] * alpha;
            b.reward[i] + soft * (1.0 - b.terminated[i]) * gamma
        }));

        // ∂L_Q/∂Q_j(s_i, a_i) = (Q_j − y_i) / n.
        let q = [self.q1.host()?, self.q2.host()?];
        let inv_n = 1.0 / n as f32;
        let mut loss = 0.0f32;
        for ((net, acts), grads) in q.iter().zip(&mut s.q_acts).zip(&mut s.q_grads) {
            concat_rows(acts.input_mut(n, o + m), &b.obs, o, &b.action, m);
            net.forward(acts);
            s.g.clear();
            let mut sq = 0.0f32;
            for (&q, &y) in acts.output().iter().zip(&s.y) {
                let d = q - y;
                sq += d * d;
                s.g.push(d * inv_n);
            }
            loss += sq * inv_n;
            net.backward(acts, &mut s.g, &mut s.tmp, Some(grads), None);
        }
        Ok(loss * 0.5)
    }

    /// The actor's loss L_π = mean(α log π(ã|s) − min_j Q_j(s, ã)), ã ~ π(·|s) drawn from `rng`, against the
    /// critics as they are now; its gradient to the actor's parameters goes to `s.actor_grads` and log π(ã|s)
    /// stays in `s.sample` (the temperature's loss uses it).
    pub(super) fn actor_grads(
        &self,
        s: &mut Scratch,
        b: &Batch,
        rng: &mut ChaCha8Rng,
        extra: Option<&ActorTerm>,
    ) -> Result<f32> {
        let (n, m) = (b.len, self.act_dim);
        let o = b.obs.len() / n;
        let alpha = self.alpha_f32()?;
        let actor = self.actor.host()?;
        let q = [self.q1.host()?, self.q2.host()?];
        self.sample_and_score(s, &b.obs, n, (&actor, &q), rng);
        let inv_n = 1.0 / n as f32;
        let (q1, q2) = (s.q_acts[0].output(), s.q_acts[1].output());
        let mut loss = 0.0f32;
        for i in 0..n {
            loss += s.sample.logp[i] * alpha - q1[i].min(q2[i]);
        }
        let weights: Vec<(f32, f32)> = (0..n).map(|i| min_split(q1[i], q2[i])).collect();

        // ∂L_π/∂ã through each critic: ∂L/∂Q_j = −w_j / n, then the action columns of ∂Q_j/∂[s, a]. A row
        // whose min is the other critic's has w_j = 0 and adds exactly nothing, so each critic's backward runs
        // on its own rows (about half), unless fewer than two are left (`input_grad_rows` says why).
        s.g_a.clear();
        s.g_a.resize(n * m, 0.0);
        for (j, (net, acts)) in q.iter().zip(&s.q_acts).enumerate() {
            let w = |i: usize| [weights[i].0, weights[i].1][j];
            s.rows.clear();
            s.rows.extend((0..n).filter(|&i| w(i) != 0.0));
            if s.rows.len() < 2 {
                s.rows.clear();
                s.rows.extend(0..n);
            }
            s.g.clear();
            s.g.extend(s.rows.iter().map(|&i| -w(i) * inv_n));
            net.input_grad_rows(acts, &s.rows, &mut s.g, &mut s.tmp, o..o + m);
            for (&i, d) in s.rows.iter().zip(s.g.chunks_exact(m)) {
                for (x, &d) in s.g_a[i * m..(i + 1) * m].iter_mut().zip(d) {
                    *x += d;
                }
            }
        }
        s.sample.backward(&s.g_a, alpha * inv_n, m, &mut s.g);
        let mut loss = loss * inv_n;
        if let Some(t) = extra {
            let rows = s.g.chunks_exact_mut(2 * m).skip(t.from);
            for (row, g) in rows.zip(t.g_mu.chunks_exact(m)) {
                for (x, &d) in row[..m].iter_mut().zip(g) {
                    *x += d;
                }
            }
            loss += t.value;
        }
        actor.backward(
            &s.actor_acts,
            &mut s.g,
            &mut s.tmp,
            Some(&mut s.actor_grads),
            None,
        );
        Ok(loss)
    }

    /// SACfD's behaviour-cloning term on the minibatch rows `from..` (the demonstration rows), on the host:
    /// λ · mean_i m_i ‖π(s_i) − a_i‖² with π(s) = tanh(μ(s)) and, under the Q-filter,
    /// m_i = 1{min_j Q_j(s_i, a_i) > min_j Q_j(s_i, π(s_i))} (else 1), read from the networks as they are now;
    /// ∂/∂μ_ij = λ / k · m_i · 2 (π_ij − a_ij) (1 − π_ij²) for the k rows.
    pub(crate) fn bc_term(
        &mut self,
        b: &Batch,
        from: usize,
        weight: f64,
        q_filter: bool,
    ) -> Result<ActorTerm> {
        let (n, m) = (b.len, self.act_dim);
        let o = b.obs.len() / n;
        let k = n - from;
        let s = &mut self.scratch;
        let (obs, act) = (&b.obs[from * o..], &b.action[from * m..]);
        s.actor_acts.input_mut(k, o).copy_from_slice(obs);
        self.actor.host()?.forward(&mut s.actor_acts);
        let pi: Vec<f32> = s
            .actor_acts
            .output()
            .chunks_exact(2 * m)
            .flat_map(|row| row[..m].iter().map(|u| u.tanh()))
            .collect();
        let mask: Vec<f32> = if q_filter {
            let q = [self.q1.host()?, self.q2.host()?];
            let mut q_min = |a: &[f32]| -> Vec<f32> {
                for (net, acts) in q.iter().zip(s.q_acts.iter_mut()) {
                    concat_rows(acts.input_mut(k, o + m), obs, o, a, m);
                    net.forward(acts);
                }
                let (q1, q2) = (s.q_acts[0].output(), s.q_acts[1].output());
                q1.iter().zip(q2).map(|(a, b)| a.min(*b)).collect()
            };
            let q_demo = q_min(act);
            let q_pi = q_min(&pi);
            q_demo
                .iter()
                .zip(&q_pi)
                .map(|(d, p)| if d > p { 1.0 } else { 0.0 })
                .collect()
        } else {
            vec![1.0; k]
        };
        let w = weight as f32;
        let scale = w / k as f32;
        let mut sum = 0.0f32;
        let mut g_mu = Vec::with_capacity(k * m);
        for ((p, a), &mi) in pi.chunks_exact(m).zip(act.chunks_exact(m)).zip(&mask) {
            let mut sq = 0.0f32;
            for (&p, &a) in p.iter().zip(a) {
                let d = p - a;
                sq += d * d;
                g_mu.push(scale * mi * 2.0 * d * (1.0 - p * p));
            }
            sum += sq * mi;
        }
        Ok(ActorTerm {
            name: "bc",
            value: sum / k as f32 * w,
            from,
            g_mu,
        })
    }
}

#[cfg(test)]
mod tests {
    use candle_core::{Device, Tensor};
    use rand::SeedableRng;

    use super::*;
    use crate::offpolicy::batch_tensors;
    use crate::sac::SacConfig;
    use crate::testing::{assert_close, assert_grads_close};

    fn batch(rows: usize, o: usize, m: usize, rng: &mut ChaCha8Rng) -> Batch {
        Batch::random(rows, o, m, 5, rng)
    }

    /// The host step's critic and actor gradients equal candle's autograd on the reference losses (`reference.rs`),
    /// at the sparse-reach and the paper's sizes, from the same parameters and the same random draws.
    #[test]
    fn host_gradients_equal_candle_autograd() {
        let dev = Device::Cpu;
        for (o, m, hidden, rows, alpha) in [
            (4, 2, 64, 64, 1.0),
            (17, 6, 256, 32, 0.2),
            (3, 1, 16, 5, 0.05),
        ] {
            let cfg = SacConfig {
                hidden: vec![hidden, hidden],
                init_alpha: alpha,
                ..SacConfig::default()
            };
            let mut init = ChaCha8Rng::seed_from_u64(3);
            let core = SacCore::new(o, m, cfg, &mut init, &dev).unwrap();
            let b = batch(rows, o, m, &mut init);
            let t = batch_tensors(&b, &dev).unwrap();

            let mut rng_c = ChaCha8Rng::seed_from_u64(9);
            let critic_loss = core.critic_loss(&t, &mut rng_c).unwrap();
            let critic_store = critic_loss.backward().unwrap();
            let alpha_t = core.log_alpha.as_tensor().exp().unwrap().detach();
            let (actor_loss, _) = core.actor_loss(&t[0], &alpha_t, &mut rng_c).unwrap();
            let actor_store = actor_loss.backward().unwrap();

            let mut rng_h = ChaCha8Rng::seed_from_u64(9);
            let mut s = Scratch::default();
            let critic = core.critic_grads(&mut s, &b, &mut rng_h).unwrap();
            let actor = core.actor_grads(&mut s, &b, &mut rng_h, None).unwrap();

            let scalar = |t: &Tensor| t.to_scalar::<f32>().unwrap();
            assert_close(&[critic], &[scalar(&critic_loss)], "critic loss");
            assert_close(&[actor], &[scalar(&actor_loss)], "actor loss");
            let q_vars = core.q1.vars().into_iter().chain(core.q2.vars());
            let q_grads = s.q_grads[0].slices().chain(s.q_grads[1].slices());
            assert_grads_close(q_vars, q_grads, &critic_store, "critic grad");
            let actor_grads = s.actor_grads.slices();
            assert_grads_close(core.actor.vars(), actor_grads, &actor_store, "actor grad");
            // Both paths drew the same numbers.
            assert_eq!(rng_c.random::<u64>(), rng_h.random::<u64>());
        }
    }

    /// A whole host step and a whole reference step (candle's autograd) from the same state agree on their
    /// losses, step after step.
    #[test]
    fn host_step_matches_the_candle_step() {
        let dev = Device::Cpu;
        let (o, m) = (4, 2);
        let cfg = SacConfig {
            hidden: vec![64, 64],
            max_grad_norm: Some(0.5),
            ..SacConfig::default()
        };
        let build = || {
            let mut init = ChaCha8Rng::seed_from_u64(3);
            SacCore::new(o, m, cfg.clone(), &mut init, &dev).unwrap()
        };
        let (mut a, mut c) = (build(), build());
        let mut data = ChaCha8Rng::seed_from_u64(4);
        let b = batch(64, o, m, &mut data);
        let (mut rng_a, mut rng_c) = (ChaCha8Rng::seed_from_u64(9), ChaCha8Rng::seed_from_u64(9));
        for _ in 0..3 {
            let host = a.step_host("SAC", &b, &mut rng_a).unwrap();
            let t = batch_tensors(&b, &dev).unwrap();
            let cand = c.step_reference("SAC", t, &mut rng_c, None).unwrap();
            for ((name, h), (name_c, v)) in host.iter().zip(&cand) {
                assert_eq!(name, name_c);
                assert!(
                    (h - v).abs() <= 1e-3 * (1.0 + v.abs()),
                    "{name}: host {h} vs candle {v}"
                );
            }
        }
    }
}
