//! The MuJoCo experts the demonstrations are recorded with (Section V-A-3: "collected by the best-trained agent
//! in the dense reward setting"): SAC trained on the dense v5 env, resumable across kills, its best epoch's
//! actor written under `data/experts/` with an evaluation of 10 deterministic episodes and provenance.
//!
//! Hyperparameters: those of the SAC authors' benchmark (Haarnoja et al., "Soft Actor-Critic Algorithms and
//! Applications", 2018, Table 1: Adam at 3·10⁻⁴ for every network, batch 256, replay 10⁶, 2 × 256 hidden ReLU
//! layers, γ = 0.99, τ = 0.005, one gradient step per env step, the learned temperature with target entropy
//! −dim(A)), with the 10 000 uniformly random steps before learning that rl-baselines3-zoo's SAC configs for
//! Hopper, Walker2d and HalfCheetah use (`learning_starts: 10000`). α starts at 1 (the SB3 default).
//!
//! Which actor: the one of the epoch with the best test return of the loop's own evaluation (10 deterministic
//! episodes per epoch), the reading of the paper's "best-trained agent" that SAC's oscillating returns call for
//! (measured on Hopper: 3300 at one epoch, 1300 five epochs later). Because that choice is made on the loop's
//! test episodes, the committed evaluation uses 10 other episodes; the final actor's evaluation is reported
//! beside it, and the run's per-epoch test returns are kept (`<env>.records.csv`).

use std::path::{Path, PathBuf};

use serde::Serialize;
use tag_agents::{
    CheckpointConfig, EpochRecord, RecordFiles, Sac, SacConfig, SacPolicy, TrainConfig,
    TrainOptions, evaluate, inspect_checkpoint, mean_std, train,
};
use tag_envs::Env;
use tag_envs::mujoco::{Locomotion, MAX_EPISODE_STEPS, locomotion};

use crate::error::{BenchError, Result, io_err, write_atomic};

/// Env steps per epoch (one evaluation of 10 episodes each), as the paper's MuJoCo epochs (Fig. 7).
pub const STEPS_PER_EPOCH: usize = 5000;

/// What to train.
#[derive(Clone, Debug)]
pub struct ExpertOptions {
    /// The robot (dense reward, 1000-step limit).
    pub env: Locomotion,
    /// Env steps of training, a multiple of [`STEPS_PER_EPOCH`].
    pub steps: usize,
    /// Seed of the learner and of the training env.
    pub seed: u64,
    /// Where the expert goes (`data/experts/`).
    pub out: PathBuf,
    /// Where the run keeps its checkpoint and records while it trains (not committed).
    pub work: PathBuf,
    /// Seconds between checkpoints.
    pub checkpoint_every_s: f64,
    /// The commit recorded in the provenance.
    pub git_commit: String,
    /// The command recorded in the provenance.
    pub command: String,
}

/// The 10-episode evaluation and provenance written as `<env>.eval.json`.
#[derive(Clone, Debug, Serialize)]
pub struct ExpertReport {
    /// e.g. `Hopper-v5`.
    pub env: String,
    /// How it was made.
    pub command: String,
    /// `git rev-parse HEAD` when the run finished.
    pub git_commit: String,
    /// The learner as trained.
    pub sac: SacConfig,
    /// The loop as run.
    pub train: TrainConfig,
    /// Env steps of training.
    pub env_steps: usize,
    /// Training wall time summed over the epochs (over every resume), seconds.
    pub training_wall_time_s: f64,
    /// The last epoch's test return (10 deterministic episodes, the loop's own evaluation).
    pub last_epoch_return: f64,
    /// The epoch whose actor is the expert, and its test return in the loop's evaluation.
    pub selected_epoch: (usize, f64),
    /// The first epoch whose actor could be kept: 0, or the epoch a run of a build that kept none resumed at.
    pub selection_from_epoch: usize,
    /// Seed of the final evaluation's first episode (episode i: seed + i), apart from the loop's.
    pub evaluation_seed: u64,
    /// The expert's returns on 10 deterministic episodes of the dense env.
    pub evaluation_returns: Vec<f64>,
    /// Their mean.
    pub evaluation_mean: f64,
    /// Their population std.
    pub evaluation_std: f64,
    /// The final actor's mean return on the same 10 episodes.
    pub final_actor_evaluation_mean: f64,
    /// The mean dense return this robot's expert should reach ([`target_return`]).
    pub target: f64,
    /// The files written.
    pub files: Vec<String>,
}

/// The lowercase name used in file names and on the command line: `hopper`, `walker2d`, `halfcheetah`.
pub fn env_name(kind: Locomotion) -> &'static str {
    kind.name()
}

/// The robot a command-line name means.
pub fn parse_env(name: &str) -> Result<Locomotion> {
    Locomotion::parse(name).ok_or_else(|| BenchError::Invalid {
        file: "--env".into(),
        message: format!("{name:?} is not an expert env; use hopper, walker2d or halfcheetah"),
    })
}

/// The mean dense return an expert should reach (published SAC runs reach these around 10⁶ steps).
pub fn target_return(kind: Locomotion) -> f64 {
    match kind {
        Locomotion::Hopper => 3000.0,
        Locomotion::Walker2d => 3500.0,
        Locomotion::HalfCheetah => 8000.0,
    }
}

/// The SAC configuration of every expert (see the module docs).
pub fn expert_sac_config(seed: u64) -> SacConfig {
    SacConfig {
        hidden: vec![256, 256],
        lr: 3e-4,
        gamma: 0.99,
        tau: 0.005,
        batch_size: 256,
        buffer_capacity: 1_000_000,
        warmup_steps: 10_000,
        updates_per_step: 1,
        init_alpha: 1.0,
        target_entropy: None,
        log_std_min: -20.0,
        log_std_max: 2.0,
        max_grad_norm: None,
        seed,
        fixed_alpha: None,
        update_after: None,
        update_every: None,
    }
}

/// Trains (or resumes) the expert, then writes `<out>/<env>-v5.safetensors` (+ `.json`), `<env>-v5.eval.json`
/// and `<env>-v5.records.csv`. Checks the options before any work.
pub fn train_expert(o: &ExpertOptions) -> Result<ExpertReport> {
    if o.steps == 0 || !o.steps.is_multiple_of(STEPS_PER_EPOCH) {
        return Err(BenchError::Invalid {
            file: "--steps".into(),
            message: format!(
                "{} is not a positive multiple of the {STEPS_PER_EPOCH}-step epoch",
                o.steps
            ),
        });
    }
    let env_err = |e| BenchError::Env {
        cell: format!("expert {}", env_name(o.env)),
        source: e,
    };
    let agent_err = |e| BenchError::Agent {
        cell: format!("expert {}", env_name(o.env)),
        source: e,
    };
    let mut env = locomotion(o.env).map_err(env_err)?;
    let mut test_env = locomotion(o.env).map_err(env_err)?;
    let space = env.action_space().clone();
    let sac_cfg = expert_sac_config(o.seed);
    let mut sac = Sac::new(
        env.observation_space().dim(),
        space.low(),
        space.high(),
        sac_cfg.clone(),
    )
    .map_err(agent_err)?;
    let train_cfg = TrainConfig {
        epochs: o.steps / STEPS_PER_EPOCH,
        steps_per_epoch: STEPS_PER_EPOCH,
        eval_episodes: 10,
        train_seed: o.seed,
        eval_seed: 1_000_000_000 + o.seed,
        max_eval_episode_steps: MAX_EPISODE_STEPS,
        shaping: None,
    };
    let ckpt = CheckpointConfig {
        dir: o.work.join("checkpoint"),
        every_epochs: usize::MAX,
        every_seconds: Some(o.checkpoint_every_s),
        stop: Default::default(),
        owner: None,
    };
    let info = inspect_checkpoint(&ckpt.dir, None).map_err(agent_err)?;
    let done = info.as_ref().map(|i| i.epochs_done);
    let mut sink = match &info {
        Some(i) => {
            tracing::info!(
                "resuming the {} expert after epoch {}",
                env_name(o.env),
                i.epochs_done
            );
            RecordFiles::resume(&o.work, i)
        }
        None => RecordFiles::create(&o.work),
    }
    .map_err(agent_err)?;
    // The best actor so far, kept in the work directory with its epoch; one of an epoch the resume will redo
    // (or of another run) does not count.
    let best_actor = o.work.join("best-actor.safetensors");
    let best_note = o.work.join("best-actor.epoch.json");
    let resumed_at = done.unwrap_or(0);
    let mut best: Option<(usize, f64)> = std::fs::read_to_string(&best_note)
        .ok()
        .and_then(|t| serde_json::from_str::<(usize, f64)>(&t).ok())
        .filter(|&(epoch, _)| epoch < resumed_at && best_actor.is_file());
    let selection_from_epoch = match &best {
        Some(_) => std::fs::read_to_string(o.work.join("best-actor.from.json"))
            .ok()
            .and_then(|t| t.trim().parse().ok())
            .unwrap_or(0),
        None => {
            write_atomic(
                &o.work.join("best-actor.from.json"),
                resumed_at.to_string().as_bytes(),
            )?;
            resumed_at
        }
    };
    let mut keep_best = |sac: &Sac, r: &EpochRecord| -> tag_agents::Result<()> {
        if best.is_none_or(|(_, m)| r.eval_mean > m) {
            sac.policy()?.save(&best_actor)?;
            let note = serde_json::to_string(&(r.epoch, r.eval_mean))
                .map_err(|e| tag_agents::AgentError::Checkpoint(e.to_string()))?;
            tag_io::write_atomic(&best_note, note.as_bytes()).map_err(|source| {
                tag_agents::AgentError::Io {
                    path: best_note.clone(),
                    source,
                }
            })?;
            best = Some((r.epoch, r.eval_mean));
        }
        Ok(())
    };
    train(
        &mut sac,
        &mut env,
        TrainOptions::new(&mut test_env, &train_cfg, &mut sink)
            .checkpoint(&ckpt)
            .on_epoch(&mut keep_best),
    )
    .map_err(agent_err)?;
    drop(sink);

    // The run's records: the loop's own evaluations and wall times.
    let jsonl_path = o.work.join(tag_agents::RECORDS_JSONL);
    let jsonl = std::fs::read_to_string(&jsonl_path).map_err(io_err(&jsonl_path))?;
    let records: Vec<tag_agents::EpochRecord> = jsonl
        .lines()
        .map(serde_json::from_str)
        .collect::<std::result::Result<_, _>>()
        .map_err(|e| BenchError::Invalid {
            file: jsonl_path.display().to_string(),
            message: format!("not the training loop's records ({e})"),
        })?;
    let last = records.last().ok_or_else(|| BenchError::Invalid {
        file: jsonl_path.display().to_string(),
        message: "no epoch was recorded".into(),
    })?;
    let selected = best.ok_or_else(|| BenchError::Invalid {
        file: best_note.display().to_string(),
        message: "no epoch's actor was kept; rerun train-expert".into(),
    })?;

    // The selected actor, and its evaluation (and the final actor's) on episodes the loop never tested.
    let policy = SacPolicy::load(&best_actor).map_err(agent_err)?;
    let stem = format!("{}-v5", env_name(o.env));
    let weights = o.out.join(format!("{stem}.safetensors"));
    std::fs::create_dir_all(&o.out).map_err(io_err(&o.out))?;
    policy.save(&weights).map_err(agent_err)?;
    let evaluation_seed = 2_000_000_000 + o.seed;
    let returns = evaluate_policy(&policy, &mut test_env, evaluation_seed).map_err(env_err)?;
    let final_returns =
        evaluate(&sac, &mut test_env, 10, evaluation_seed, MAX_EPISODE_STEPS).map_err(agent_err)?;
    let (mean, std) = mean_std(&returns);
    let records_csv = o.out.join(format!("{stem}.records.csv"));
    let csv_src = o.work.join(tag_agents::RECORDS_CSV);
    std::fs::copy(&csv_src, &records_csv).map_err(io_err(&csv_src))?;
    let eval_path = o.out.join(format!("{stem}.eval.json"));
    let rel = |p: &Path| {
        p.file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default()
    };
    let report = ExpertReport {
        env: env.id().to_string(),
        command: o.command.clone(),
        git_commit: o.git_commit.clone(),
        sac: sac_cfg,
        train: train_cfg,
        env_steps: last.env_steps,
        training_wall_time_s: records.iter().map(|r| r.wall_time_s).sum(),
        last_epoch_return: last.eval_mean,
        selected_epoch: selected,
        selection_from_epoch,
        evaluation_seed,
        evaluation_returns: returns,
        evaluation_mean: mean,
        evaluation_std: std,
        final_actor_evaluation_mean: mean_std(&final_returns).0,
        target: target_return(o.env),
        files: [
            weights.clone(),
            weights.with_extension("json"),
            eval_path.clone(),
            records_csv,
        ]
        .iter()
        .map(|p| rel(p))
        .collect(),
    };
    let text = serde_json::to_string_pretty(&report).map_err(|e| BenchError::Invalid {
        file: eval_path.display().to_string(),
        message: format!("could not serialise the report: {e}"),
    })?;
    write_atomic(&eval_path, (text + "\n").as_bytes())?;
    Ok(report)
}

/// 10 deterministic episodes of `policy` on `env`, episode i reset with `seed + i`: their returns.
fn evaluate_policy(policy: &SacPolicy, env: &mut dyn Env, seed: u64) -> tag_envs::Result<Vec<f64>> {
    let mut returns = Vec::with_capacity(10);
    for i in 0..10 {
        let mut obs = env.reset(Some(seed + i))?;
        let mut ret = 0.0;
        for _ in 0..MAX_EPISODE_STEPS {
            let a = policy
                .act(&obs)
                .map_err(|e| tag_envs::EnvError::Config(e.to_string()))?;
            let s = env.step(&a)?;
            ret += s.reward;
            if s.done() {
                break;
            }
            obs = s.obs;
        }
        returns.push(ret);
    }
    Ok(returns)
}

/// A saved expert actor as a demonstrator ([`tag_envs::Expert`]).
pub struct PolicyExpert {
    name: String,
    policy: SacPolicy,
}

impl PolicyExpert {
    /// The expert saved at `weights` (with its `.json`), named after the file in the demonstrations'
    /// provenance.
    pub fn load(weights: &Path) -> Result<Self> {
        let policy = SacPolicy::load(weights).map_err(|source| BenchError::Agent {
            cell: weights.display().to_string(),
            source,
        })?;
        let file = weights
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default();
        Ok(Self {
            name: format!("SAC expert {file} (deterministic tanh(mu))"),
            policy,
        })
    }
}

impl tag_envs::Expert for PolicyExpert {
    fn name(&self) -> &str {
        &self.name
    }

    fn act(&mut self, obs: &[f64]) -> tag_envs::Result<Vec<f64>> {
        self.policy
            .act(obs)
            .map_err(|e| tag_envs::EnvError::Config(format!("{}: {e}", self.name)))
    }
}

/// The committed expert of a robot: `<root>/data/experts/<env>-v5.safetensors`.
pub fn expert_path(root: &Path, kind: Locomotion) -> PathBuf {
    root.join("data/experts")
        .join(format!("{}-v5.safetensors", env_name(kind)))
}

/// The committed demonstrations of a delayed robot: `<root>/data/demos/delayed-<env>-v5.jsonl`.
pub fn demos_path(root: &Path, kind: Locomotion) -> PathBuf {
    root.join("data/demos")
        .join(format!("delayed-{}-v5.jsonl", env_name(kind)))
}

/// Records `pairs` state–action pairs of the expert at `weights` on the delayed robot (the paper's h), spread
/// over `episodes` episodes (`Demonstrations::record_spread`), episode i reset with `seed + i`; rewards are the
/// undelayed ones, so r_max (the best episode's dense return, for T_r = 0.8 r_max) is the expert's.
pub fn record_demos(
    kind: Locomotion,
    weights: &Path,
    pairs: usize,
    episodes: usize,
    seed: u64,
    date: &str,
    command: &str,
) -> Result<tag_envs::Demonstrations> {
    let mut expert = PolicyExpert::load(weights)?;
    let env_err = |e| BenchError::Env {
        cell: format!("demonstrations of delayed {}", env_name(kind)),
        source: e,
    };
    let mut env = tag_envs::mujoco::delayed(kind).map_err(env_err)?;
    tag_envs::Demonstrations::record_spread(
        &mut env,
        &mut expert,
        pairs,
        episodes,
        seed,
        date,
        command,
    )
    .map_err(env_err)
}
