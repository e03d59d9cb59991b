//! One training loop for every learner, with or without TAG (Algorithms 1 and 2).

use std::time::Instant;

use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tag_envs::Env;
use tag_policy::{Decision, GuidedPolicy, GuidedStats, RewardShaping, Teacher};

use crate::agent::{Agent, LearnerKind, Transition};
use crate::checkpoint::{self, CheckpointConfig, LoopState};
use crate::error::{AgentError, Result};

/// The guided policy π_θ^h of eq. 16 as the loop sees it: object-safe, so the loop need not name the teacher.
pub trait Guide {
    /// The action at `s` given κ(π_θ); `agent` is called only when the teacher is not followed.
    fn decide(
        &mut self,
        s: &[f64],
        kappa: f64,
        agent: &mut dyn FnMut(&[f64]) -> Result<Vec<f64>>,
    ) -> Result<Decision>;
    /// The guided-decision counts since the last call.
    fn take_stats(&mut self) -> GuidedStats;
    /// The state of the RNG that draws ξ (eq. 16), for checkpoints.
    fn rng_state(&self) -> ChaCha8Rng;
    /// Restores the ξ RNG from a checkpoint.
    fn set_rng_state(&mut self, rng: ChaCha8Rng);
}

impl<T: Teacher> Guide for GuidedPolicy<T> {
    fn decide(
        &mut self,
        s: &[f64],
        kappa: f64,
        agent: &mut dyn FnMut(&[f64]) -> Result<Vec<f64>>,
    ) -> Result<Decision> {
        Ok(GuidedPolicy::decide(self, s, kappa, |x| agent(x))?)
    }
    fn take_stats(&mut self) -> GuidedStats {
        GuidedPolicy::take_stats(self)
    }
    fn rng_state(&self) -> ChaCha8Rng {
        self.rng().clone()
    }
    fn set_rng_state(&mut self, rng: ChaCha8Rng) {
        self.set_rng(rng);
    }
}

/// Loop settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Epochs to run.
    pub epochs: usize,
    /// Env steps per epoch N (paper: 10 × the max episode length on sparse-reach; 5000 on MuJoCo).
    pub steps_per_epoch: usize,
    /// Evaluation episodes after each epoch (paper protocol, Fig. 5: 10).
    pub eval_episodes: usize,
    /// Seed of the training env's first reset (later resets continue its stream).
    pub train_seed: u64,
    /// Evaluation episode i of every epoch is reset with `eval_seed + i` (the same starts every epoch).
    pub eval_seed: u64,
    /// Guard against test envs without a time limit.
    pub max_eval_episode_steps: usize,
    /// Eq. 24 bonus c, applied only for value-based learners and only when a guide is given.
    pub shaping: Option<RewardShaping>,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            epochs: 10,
            steps_per_epoch: 1000,
            eval_episodes: 10,
            train_seed: 0,
            eval_seed: 1_000_000_000,
            max_eval_episode_steps: 100_000,
            shaping: None,
        }
    }
}

/// What one epoch did.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpochRecord {
    /// 0-based epoch.
    pub epoch: usize,
    /// Env steps taken since the start of the run.
    pub env_steps: usize,
    /// Undelayed returns of the evaluation episodes (deterministic policy, test env).
    pub eval_returns: Vec<f64>,
    /// Their mean: κ(π_θ) for the T_r gate of the next epoch.
    pub eval_mean: f64,
    /// Their population standard deviation.
    pub eval_std: f64,
    /// Undelayed, unshaped returns of the training episodes that ended in this epoch.
    pub train_returns: Vec<f64>,
    /// Share of this epoch's steps whose action came from the teacher (0 without a guide).
    pub guided_ratio: f64,
    /// Mean of each loss over this epoch's updates (empty when none ran).
    pub losses: Vec<(String, f64)>,
    /// Seconds this epoch took (training and evaluation).
    pub wall_time_s: f64,
}

/// Where epoch records go.
pub trait RecordSink {
    /// Takes one record.
    fn record(&mut self, r: &EpochRecord) -> Result<()>;
}

impl RecordSink for Vec<EpochRecord> {
    fn record(&mut self, r: &EpochRecord) -> Result<()> {
        self.push(r.clone());
        Ok(())
    }
}

/// Mean and population standard deviation (0, 0 for an empty slice).
pub fn mean_std(xs: &[f64]) -> (f64, f64) {
    if xs.is_empty() {
        return (0.0, 0.0);
    }
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    let v = xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n;
    (m, v.sqrt())
}

/// Runs `episodes` deterministic episodes of `agent` on `env` (episode i reset with `seed + i`) and returns
/// their undelayed returns.
pub fn evaluate<A: Agent + ?Sized, E: Env + ?Sized>(
    agent: &A,
    env: &mut E,
    episodes: usize,
    seed: u64,
    max_steps: usize,
) -> Result<Vec<f64>> {
    let mut out = Vec::with_capacity(episodes);
    for i in 0..episodes {
        let mut obs = env.reset(Some(seed.wrapping_add(i as u64)))?;
        let mut ret = 0.0;
        let mut steps = 0;
        loop {
            let step = env.step(&agent.act_deterministic(&obs)?)?;
            ret += step.dense_reward();
            steps += 1;
            if step.done() {
                break;
            }
            if steps >= max_steps {
                return Err(AgentError::EvalEpisodeTooLong {
                    env: env.id().to_string(),
                    limit: max_steps,
                });
            }
            obs = step.obs;
        }
        out.push(ret);
    }
    Ok(out)
}

/// Trains `agent` on `env` for `cfg.epochs` epochs of `cfg.steps_per_epoch` steps, evaluating on `test_env`
/// after each epoch and handing one [`EpochRecord`] per epoch to `sink`.
///
/// With a `guide` (TAG), each step's action is the guided policy's (eq. 16; the agent is asked only when the
/// teacher is not followed), with κ = the last evaluation's mean (−∞ before the first evaluation, so the
/// T_r gate is open). For value-based learners the reward the agent sees is r⁺ of eq. 24 when
/// `cfg.shaping` is set; policy-based learners see r (eq. 22 needs no shaping). An error stops the run and
/// names the epoch.
pub fn train<A, E, F>(
    agent: &mut A,
    env: &mut E,
    test_env: &mut F,
    guide: Option<&mut dyn Guide>,
    cfg: &TrainConfig,
    sink: &mut dyn RecordSink,
) -> Result<()>
where
    A: Agent + ?Sized,
    E: Env + ?Sized,
    F: Env + ?Sized,
{
    run(agent, env, test_env, guide, cfg, sink, None).map(|_| ())
}

/// [`train`] with checkpoints in `ckpt.dir`: when the directory holds a checkpoint, the learner, the training
/// env, the guide's RNG and the loop's position are restored from it and training continues with the next
/// epoch; a checkpoint is written atomically after every `ckpt.every_epochs` epochs and after the last.
/// Returns the epoch the run started from (0 for a fresh run). Records of epochs before it are not re-emitted
/// (see [`CsvSink::resume`]).
///
/// A resumed run produces exactly the records an uninterrupted run with the same seeds would have, provided
/// the test env's episodes are fixed by `reset(Some(seed))` (true of every env in `tag-envs`). The checkpoint
/// must come from the same learner config and the same [`TrainConfig`] except `epochs`, which may grow.
/// When a loss turns non-finite, the run stops with the error and the last checkpoint stays.
pub fn train_with_checkpoints<A, E, F>(
    agent: &mut A,
    env: &mut E,
    test_env: &mut F,
    guide: Option<&mut dyn Guide>,
    cfg: &TrainConfig,
    sink: &mut dyn RecordSink,
    ckpt: &CheckpointConfig,
) -> Result<usize>
where
    A: Agent + ?Sized,
    E: Env + ?Sized,
    F: Env + ?Sized,
{
    if ckpt.every_epochs == 0 {
        return Err(AgentError::InvalidConfig {
            name: "checkpoint every_epochs",
            value: "0".into(),
            hint: "write a checkpoint every >= 1 epochs",
        });
    }
    run(agent, env, test_env, guide, cfg, sink, Some(ckpt))
}

fn run<A, E, F>(
    agent: &mut A,
    env: &mut E,
    test_env: &mut F,
    mut guide: Option<&mut dyn Guide>,
    cfg: &TrainConfig,
    sink: &mut dyn RecordSink,
    ckpt: Option<&CheckpointConfig>,
) -> Result<usize>
where
    A: Agent + ?Sized,
    E: Env + ?Sized,
    F: Env + ?Sized,
{
    if cfg.steps_per_epoch == 0 || cfg.eval_episodes == 0 || cfg.max_eval_episode_steps == 0 {
        return Err(AgentError::InvalidConfig {
            name: "train config",
            value: format!(
                "steps_per_epoch {}, eval_episodes {}, max_eval_episode_steps {}",
                cfg.steps_per_epoch, cfg.eval_episodes, cfg.max_eval_episode_steps
            ),
            hint: "steps_per_epoch, eval_episodes and max_eval_episode_steps must be >= 1",
        });
    }
    let shaping = match (agent.kind(), &guide) {
        (LearnerKind::ValueBased, Some(_)) => cfg.shaping,
        _ => None,
    };
    let span = tracing::info_span!("train", learner = agent.name(), env = env.id());
    let _entered = span.enter();
    let resumed = match ckpt {
        Some(c) => checkpoint::read(&c.dir)?,
        None => None,
    };
    let (start_epoch, mut kappa, mut obs, mut episode_return, mut env_steps) = match resumed {
        Some((m, state)) => {
            if m.learner != agent.name() {
                return Err(AgentError::Checkpoint(format!(
                    "{} holds a {} checkpoint, not {}; use another directory",
                    ckpt.map_or(String::new(), |c| c.dir.display().to_string()),
                    m.learner,
                    agent.name()
                )));
            }
            let same = TrainConfig {
                epochs: cfg.epochs,
                ..m.train_config.clone()
            };
            if same != *cfg {
                return Err(AgentError::Checkpoint(format!(
                    "the checkpoint was written with train config {:?}, this run has {:?}; only `epochs` may \
                     differ on resume",
                    m.train_config, cfg
                )));
            }
            agent.load_state(&state)?;
            env.restore(&m.loop_state.env)?;
            match (guide.as_deref_mut(), m.loop_state.guide_rng.clone()) {
                (Some(g), Some(rng)) => g.set_rng_state(rng),
                (None, None) => {}
                (g, _) => {
                    return Err(AgentError::Checkpoint(format!(
                        "the checkpoint was written {} a guide but this run has {}; resume the same way",
                        if g.is_some() { "without" } else { "with" },
                        if g.is_some() { "one" } else { "none" },
                    )));
                }
            }
            tracing::info!(epochs_done = m.epochs_done, "resumed from checkpoint");
            let l = m.loop_state;
            (
                m.epochs_done,
                f64::from_bits(l.kappa_bits),
                l.obs,
                l.episode_return,
                l.env_steps,
            )
        }
        None => (
            0,
            f64::NEG_INFINITY,
            env.reset(Some(cfg.train_seed))?,
            0.0,
            0usize,
        ),
    };
    if let Some(g) = guide.as_deref_mut() {
        g.take_stats();
    }
    for epoch in start_epoch..cfg.epochs {
        let in_epoch = |e: AgentError| AgentError::InEpoch {
            epoch,
            source: Box::new(e),
        };
        let start = Instant::now();
        let mut train_returns = Vec::new();
        let mut loss_sums: Vec<(&'static str, f64, usize)> = Vec::new();
        for _ in 0..cfg.steps_per_epoch {
            let (action, guided) = match guide.as_deref_mut() {
                Some(g) => {
                    let mut ask = |s: &[f64]| agent.select_action(s);
                    let d = g.decide(&obs, kappa, &mut ask).map_err(in_epoch)?;
                    let guided = d.guided();
                    (d.action, guided)
                }
                None => (agent.select_action(&obs).map_err(in_epoch)?, false),
            };
            let step = env.step(&action).map_err(|e| in_epoch(e.into()))?;
            env_steps += 1;
            episode_return += step.dense_reward();
            let reward = match shaping {
                Some(s) => s.shape(step.reward, guided),
                None => step.reward,
            };
            let done = step.done();
            agent
                .observe(&Transition {
                    obs: std::mem::take(&mut obs),
                    action,
                    reward,
                    next_obs: step.obs.clone(),
                    terminated: step.terminated,
                    truncated: step.truncated,
                    guided,
                })
                .map_err(in_epoch)?;
            if let Some(losses) = agent.update().map_err(in_epoch)? {
                for (name, v) in losses {
                    match loss_sums.iter_mut().find(|(n, _, _)| *n == name) {
                        Some(e) => {
                            e.1 += v;
                            e.2 += 1;
                        }
                        None => loss_sums.push((name, v, 1)),
                    }
                }
            }
            if done {
                train_returns.push(episode_return);
                episode_return = 0.0;
                obs = env.reset(None).map_err(|e| in_epoch(e.into()))?;
            } else {
                obs = step.obs;
            }
        }
        let eval_returns = evaluate(
            &*agent,
            test_env,
            cfg.eval_episodes,
            cfg.eval_seed,
            cfg.max_eval_episode_steps,
        )
        .map_err(in_epoch)?;
        let (eval_mean, eval_std) = mean_std(&eval_returns);
        kappa = eval_mean;
        let guided_ratio = guide.as_deref_mut().map_or(0.0, |g| g.take_stats().ratio());
        let record = EpochRecord {
            epoch,
            env_steps,
            eval_returns,
            eval_mean,
            eval_std,
            train_returns,
            guided_ratio,
            losses: loss_sums
                .into_iter()
                .map(|(n, s, c)| (n.to_string(), s / c as f64))
                .collect(),
            wall_time_s: start.elapsed().as_secs_f64(),
        };
        tracing::info!(
            epoch,
            env_steps,
            eval_mean = record.eval_mean,
            guided_ratio = record.guided_ratio,
            wall_time_s = record.wall_time_s,
            "epoch done"
        );
        sink.record(&record).map_err(in_epoch)?;
        if let Some(c) = ckpt
            && ((epoch + 1) % c.every_epochs == 0 || epoch + 1 == cfg.epochs)
        {
            let state = agent.save_state().map_err(in_epoch)?;
            let loop_state = LoopState {
                env_steps,
                obs: obs.clone(),
                episode_return,
                kappa_bits: kappa.to_bits(),
                env: env.snapshot().map_err(|e| in_epoch(e.into()))?,
                guide_rng: guide.as_deref().map(|g| g.rng_state()),
            };
            checkpoint::write(&c.dir, agent.name(), epoch + 1, &state, cfg, loop_state)
                .map_err(in_epoch)?;
        }
    }
    Ok(start_epoch)
}
