//! One training loop for every learner, with or without TAG (Algorithms 1 and 2).

use std::time::Instant;

use rand_chacha::ChaCha8Rng;
use tag_envs::Env;
use tag_policy::{Advice, GuidedPolicy, GuidedStats, Teacher};

use crate::agent::{Agent, LearnerKind, Transition};
use crate::checkpoint::{self, CheckpointConfig, LoopState};
use crate::error::{AgentError, Result};
use crate::sink::{EpochRecord, RecordSink, mean_std};
use crate::train_config::TrainConfig;

/// The guided policy π_θ^h of eq. 16 as the loop sees it: object-safe, so the loop need not name the teacher.
pub trait Guide {
    /// The teacher's action at `s` given κ(π_θ), or `None` when the agent is to act (eq. 16; the loop then
    /// asks the agent itself, so an agent's error keeps its type).
    fn advise(&mut self, s: &[f64], kappa: f64) -> Result<Option<Vec<f64>>>;
    /// The guided-decision counts since the last call.
    fn take_stats(&mut self) -> GuidedStats;
    /// The state of the RNG that draws ξ (eq. 16), for checkpoints.
    fn rng_state(&self) -> ChaCha8Rng;
    /// Restores the ξ RNG from a checkpoint.
    fn set_rng_state(&mut self, rng: ChaCha8Rng);
    /// δ of eq. 15 per action component, in env units (for Lemma 1's check).
    fn delta(&self) -> &[f64];
}

impl<T: Teacher> Guide for GuidedPolicy<T> {
    fn advise(&mut self, s: &[f64], kappa: f64) -> Result<Option<Vec<f64>>> {
        Ok(match GuidedPolicy::advise(self, s, kappa)? {
            Advice::Teacher { action, .. } => Some(action),
            Advice::AskAgent { .. } => None,
        })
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
    fn delta(&self) -> &[f64] {
        GuidedPolicy::delta(self)
    }
}

/// Lemma 1's premise for a Gaussian policy (δ ≤ ½√(2π)|Σ|^{1/(2m)}), checked once per epoch under a guide;
/// Proposition 1 (the guided policy favours the teacher's trajectories) rests on it. Returns whether it
/// failed, after a `tracing` warning the first time it does in a run (`warned`).
fn check_lemma1<A: Agent + ?Sized>(
    agent: &A,
    guide: &dyn Guide,
    epoch: usize,
    warned: &mut bool,
) -> Result<bool> {
    let Some(std) = agent.gaussian_std()? else {
        return Ok(false);
    };
    let holds = tag_policy::lemma1_holds_diag(guide.delta(), &std);
    if !holds && !*warned {
        *warned = true;
        tracing::warn!(
            epoch,
            delta = ?guide.delta(),
            policy_std = ?std,
            bound = tag_policy::lemma1_delta_bound(std.iter().map(|s| 2.0 * s.ln()).sum(), std.len()),
            "Lemma 1's premise fails: δ exceeds ½√(2π)|Σ|^(1/2m), so Proposition 1 (π_θ^h ≥ π_θ on guided \
             trajectories) is not guaranteed; a smaller δ restores it"
        );
    }
    Ok(!holds)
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

/// What [`TrainOptions::on_epoch`] calls at the end of every epoch.
pub type EpochHook<'a, A> = dyn FnMut(&A, &EpochRecord) -> Result<()> + 'a;

/// Everything [`train`] takes besides the agent and its training env: the test env, the loop settings, where
/// the records go, and optionally a guide (TAG), checkpoints and a per-epoch callback.
///
/// Built as `TrainOptions::new(test_env, &config, sink).guide(Some(guide)).checkpoint(&ckpt)`; the crate's
/// opening example trains TAG-SAC this way.
pub struct TrainOptions<'a, A: ?Sized> {
    /// Where the deterministic evaluation after each epoch runs (undelayed returns; κ for the T_r gate).
    pub test_env: &'a mut dyn Env,
    /// Epochs, steps per epoch, evaluation and seeds, eq. 24's bonus.
    pub config: &'a TrainConfig,
    /// Takes one [`EpochRecord`] per epoch.
    pub sink: &'a mut dyn RecordSink,
    /// The guided policy π_θ^h of eq. 16; `None`: the agent acts alone (the baseline).
    pub guide: Option<&'a mut dyn Guide>,
    /// Resume from and write checkpoints to `dir`; `None`: no checkpoints.
    pub checkpoint: Option<&'a CheckpointConfig>,
    /// Called as `on_epoch(agent, record)` at the end of every epoch, after the record is written and before
    /// that epoch's checkpoint, if any (so an epoch redone after a resume calls it again with the same agent
    /// and record). It sees the agent read-only, so it cannot change the run; an error it returns stops the
    /// run, naming the epoch. Keeping the best policy so far is its use (`tag_bench::expert`).
    pub on_epoch: Option<&'a mut EpochHook<'a, A>>,
}

impl<'a, A: ?Sized> TrainOptions<'a, A> {
    /// Unguided, without checkpoints or callback.
    pub fn new(
        test_env: &'a mut dyn Env,
        config: &'a TrainConfig,
        sink: &'a mut dyn RecordSink,
    ) -> Self {
        Self {
            test_env,
            config,
            sink,
            guide: None,
            checkpoint: None,
            on_epoch: None,
        }
    }

    /// With the guided policy of eq. 16 (`None`: without).
    pub fn guide(mut self, guide: Option<&'a mut dyn Guide>) -> Self {
        self.guide = guide;
        self
    }

    /// Resumable, with checkpoints as `checkpoint` says.
    pub fn checkpoint(mut self, checkpoint: &'a CheckpointConfig) -> Self {
        self.checkpoint = Some(checkpoint);
        self
    }

    /// With a callback at the end of every epoch ([`TrainOptions::on_epoch`]).
    pub fn on_epoch(mut self, on_epoch: &'a mut EpochHook<'a, A>) -> Self {
        self.on_epoch = Some(on_epoch);
        self
    }
}

/// Trains `agent` on `env` for `config.epochs` epochs of `config.steps_per_epoch` steps, evaluating on the
/// test env after each epoch and handing one [`EpochRecord`] per epoch to the sink (Algorithms 1 and 2).
///
/// With a guide (TAG), each step's action is the guided policy's (eq. 16; the agent is asked only when the
/// teacher is not followed), with κ = the last evaluation's mean (−∞ before the first evaluation, so the
/// T_r gate is open). For value-based learners the reward the agent sees is r⁺ of eq. 24 when
/// `config.shaping` is set; policy-based learners see r (eq. 22 needs no shaping). An error stops the run and
/// names the epoch.
///
/// With a checkpoint config: when its directory holds a checkpoint, the learner, the training env, the guide's
/// RNG and the loop's position are restored from it and training continues with the next epoch; a checkpoint
/// is written atomically after every `every_epochs` epochs, after an epoch that ends `every_seconds` or more
/// after the last write, and after the last epoch. Records of epochs before the resume are not re-emitted (see
/// [`RecordFiles::resume`](crate::RecordFiles::resume)). When `stop` is raised, the run writes a checkpoint at
/// the end of the epoch under way and returns [`AgentError::Stopped`] (unless that epoch was the last).
/// A resumed run produces exactly the records an uninterrupted run with the same seeds would have, provided
/// the test env's episodes are fixed by `reset(Some(seed))` (true of every env in `tag-envs`). The checkpoint
/// must come from the same learner config and the same [`TrainConfig`] except `epochs`, which may grow.
/// When a loss turns non-finite, the run stops with the error and the last checkpoint stays.
///
/// Returns the epoch the run started from (0 for a fresh run).
pub fn train<A, E>(agent: &mut A, env: &mut E, options: TrainOptions<'_, A>) -> Result<usize>
where
    A: Agent + ?Sized,
    E: Env + ?Sized,
{
    let TrainOptions {
        test_env,
        config: cfg,
        sink,
        mut guide,
        checkpoint: ckpt,
        mut on_epoch,
    } = options;
    if let Some(c) = ckpt {
        if c.every_epochs == 0 {
            return Err(AgentError::InvalidConfig {
                name: "checkpoint every_epochs",
                value: "0".into(),
                hint: "write a checkpoint every >= 1 epochs",
            });
        }
        if let Some(s) = c.every_seconds
            && !(s.is_finite() && s >= 0.0)
        {
            return Err(AgentError::InvalidConfig {
                name: "checkpoint every_seconds",
                value: s.to_string(),
                hint: "a finite number of seconds >= 0, or none",
            });
        }
    }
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
    let LoopStart {
        epoch: start_epoch,
        mut kappa,
        mut obs,
        mut episode_return,
        mut env_steps,
        mut records_sha256,
    } = start(agent, env, guide.as_deref_mut(), cfg, ckpt)?;
    // When the last checkpoint was written (or the run started), for `CheckpointConfig::every_seconds`.
    let mut last_write = std::time::Instant::now();
    if let Some(g) = guide.as_deref_mut() {
        g.take_stats();
    }
    let mut lemma1_warned = false;
    for epoch in start_epoch..cfg.epochs {
        let in_epoch = |e: AgentError| AgentError::InEpoch {
            epoch,
            source: Box::new(e),
        };
        let start = Instant::now();
        let mut train_returns = Vec::new();
        let mut losses = LossMeans::default();
        if let Some(g) = guide.as_deref() {
            check_lemma1(&*agent, g, epoch, &mut lemma1_warned).map_err(in_epoch)?;
        }
        for _ in 0..cfg.steps_per_epoch {
            let advice = match guide.as_deref_mut() {
                Some(g) => g.advise(&obs, kappa).map_err(in_epoch)?,
                None => None,
            };
            let (action, guided) = match advice {
                Some(a) => (a, true),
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
            if let Some(l) = agent.update().map_err(in_epoch)? {
                losses.add(l);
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
        let stats = guide.as_deref_mut().map(|g| g.take_stats());
        let guided_ratio = stats.map_or(0.0, |s| s.ratio());
        let record = EpochRecord {
            epoch,
            env_steps,
            eval_returns,
            eval_mean,
            eval_std,
            train_returns,
            guided_ratio,
            teacher_asked: stats.map(|s| s.asked),
            losses: losses.means(),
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
        records_sha256 = crate::sink::chain_records(
            &records_sha256,
            &crate::sink::jsonl_line(&record).map_err(in_epoch)?,
        );
        if let Some(hook) = on_epoch.as_deref_mut() {
            hook(agent, &record).map_err(in_epoch)?;
        }
        // A stop asked for (a scheduler's SIGTERM) is honoured here, between epochs: checkpoint, then return.
        let stop = ckpt.is_some_and(|c| c.stop.is_raised()) && epoch + 1 < cfg.epochs;
        if let Some(c) = ckpt
            && (stop
                || (epoch + 1) % c.every_epochs == 0
                || epoch + 1 == cfg.epochs
                || c.every_seconds
                    .is_some_and(|s| last_write.elapsed().as_secs_f64() >= s))
        {
            let position = LoopStart {
                epoch: epoch + 1,
                kappa,
                obs: obs.clone(),
                episode_return,
                env_steps,
                records_sha256: records_sha256.clone(),
            };
            save(agent, env, guide.as_deref(), cfg, c, position).map_err(in_epoch)?;
            last_write = std::time::Instant::now();
        }
        if stop {
            tracing::info!(
                epochs_done = epoch + 1,
                "stop asked for: checkpoint written, stopping"
            );
            return Err(AgentError::Stopped {
                epochs_done: epoch + 1,
            });
        }
    }
    Ok(start_epoch)
}

/// Where the loop starts: epoch 0 from `reset(train_seed)`, or the epoch after the checkpoint in `ckpt`.
struct LoopStart {
    epoch: usize,
    kappa: f64,
    obs: Vec<f64>,
    episode_return: f64,
    env_steps: usize,
    /// The digest of the records emitted so far ([`crate::sink::chain_records`]; empty before the first).
    records_sha256: String,
}

/// A fresh start, or a resume from the checkpoint in `ckpt`: the learner, the env, the guide's ξ stream and the
/// loop's position restored, after checking that the checkpoint is of this learner and train config.
fn start<'g, A, E>(
    agent: &mut A,
    env: &mut E,
    guide: Option<&mut (dyn Guide + 'g)>,
    cfg: &TrainConfig,
    ckpt: Option<&CheckpointConfig>,
) -> Result<LoopStart>
where
    A: Agent + ?Sized,
    E: Env + ?Sized,
{
    let resumed = match ckpt {
        Some(c) => checkpoint::read(&c.dir, c.owner.as_deref())?,
        None => None,
    };
    Ok(match resumed {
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
            match (guide, m.loop_state.guide_rng.clone()) {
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
            LoopStart {
                epoch: m.epochs_done,
                kappa: f64::from_bits(l.kappa_bits),
                obs: l.obs,
                episode_return: l.episode_return,
                env_steps: l.env_steps,
                records_sha256: m.records_sha256,
            }
        }
        None => LoopStart {
            epoch: 0,
            kappa: f64::NEG_INFINITY,
            obs: env.reset(Some(cfg.train_seed))?,
            episode_return: 0.0,
            env_steps: 0,
            records_sha256: String::new(),
        },
    })
}

/// Writes a checkpoint of the learner, the training env, the guide's ξ stream and the loop's position
/// (`position.epoch` = epochs done).
fn save<A, E>(
    agent: &mut A,
    env: &E,
    guide: Option<&dyn Guide>,
    cfg: &TrainConfig,
    c: &CheckpointConfig,
    position: LoopStart,
) -> Result<()>
where
    A: Agent + ?Sized,
    E: Env + ?Sized,
{
    let state = agent.save_state()?;
    let loop_state = LoopState {
        env_steps: position.env_steps,
        obs: position.obs,
        episode_return: position.episode_return,
        kappa_bits: position.kappa.to_bits(),
        env: env.snapshot()?,
        guide_rng: guide.map(|g| g.rng_state()),
    };
    // One record per epoch: the records emitted so far are the epochs done.
    checkpoint::write(
        &c.dir,
        c.owner.as_deref(),
        agent.name(),
        position.epoch,
        position.epoch,
        &position.records_sha256,
        &state,
        cfg,
        loop_state,
    )
}

/// Each loss's mean over an epoch's updates, in the order the losses first appear.
#[derive(Default)]
struct LossMeans(Vec<(&'static str, f64, usize)>);

impl LossMeans {
    fn add(&mut self, losses: crate::agent::Losses) {
        for (name, v) in losses {
            match self.0.iter_mut().find(|(n, _, _)| *n == name) {
                Some(e) => {
                    e.1 += v;
                    e.2 += 1;
                }
                None => self.0.push((name, v, 1)),
            }
        }
    }

    fn means(self) -> Vec<(String, f64)> {
        self.0
            .into_iter()
            .map(|(n, s, c)| (n.to_string(), s / c as f64))
            .collect()
    }
}

#[cfg(test)]
mod lemma1_tests {
    use super::*;
    use crate::{Vpg, VpgConfig};

    /// A guide that never advises, with a given δ.
    struct Fixed(Vec<f64>);

    impl Guide for Fixed {
        fn advise(&mut self, _: &[f64], _: f64) -> Result<Option<Vec<f64>>> {
            Ok(None)
        }
        fn take_stats(&mut self) -> GuidedStats {
            GuidedStats::default()
        }
        fn rng_state(&self) -> ChaCha8Rng {
            rand::SeedableRng::seed_from_u64(0)
        }
        fn set_rng_state(&mut self, _: ChaCha8Rng) {}
        fn delta(&self) -> &[f64] {
            &self.0
        }
    }

    #[test]
    fn lemma1_fails_for_a_narrow_gaussian_and_warns_once() {
        let vpg = |log_std_init: f64| {
            let cfg = VpgConfig {
                hidden: vec![8],
                log_std_init,
                ..VpgConfig::default()
            };
            Vpg::new(4, &[-2.0; 2], &[2.0; 2], cfg).unwrap()
        };
        // σ = 2 · e^{−3} ≈ 0.0996 in env units (box half-width 2): the bound is ½√(2π) σ ≈ 0.125.
        let narrow = vpg(-3.0);
        let std = narrow.gaussian_std().unwrap().unwrap();
        assert!((std[0] - 2.0 * (-3.0f64).exp()).abs() < 1e-6, "{std:?}");
        let mut warned = false;
        assert!(!check_lemma1(&narrow, &Fixed(vec![0.1; 2]), 0, &mut warned).unwrap());
        assert!(!warned);
        assert!(check_lemma1(&narrow, &Fixed(vec![0.2; 2]), 0, &mut warned).unwrap());
        assert!(warned);
        // A wide Gaussian satisfies it; a learner that is not Gaussian is not checked.
        assert!(!check_lemma1(&vpg(0.0), &Fixed(vec![0.2; 2]), 1, &mut warned).unwrap());
        let sac = crate::Sac::new(4, &[-1.0; 2], &[1.0; 2], crate::SacConfig::default()).unwrap();
        assert!(!check_lemma1(&sac, &Fixed(vec![10.0; 2]), 1, &mut warned).unwrap());
    }
}
