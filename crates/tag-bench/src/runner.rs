//! One cell's run: a training run (or the teacher's evaluation) from its resolved config, written to its
//! files ([`crate::cell`]).

use std::path::{Path, PathBuf};
use std::time::Instant;

use tag_agents::{EpochRecord, Guide, RecordSink};
use tag_envs::{Demonstrations, Env};
use tag_policy::{EuclideanTeacher, GpTeacher, GuidedParams, GuidedPolicy, Teacher};

use crate::cell::{
    Cached, CellSink, CellSummary, RecordsSummary, cached, cell_dir, parse_records, write_summary,
};
use crate::cell_config::{Cell, CellConfig, TeacherConfig};
use crate::error::{BenchError, Result, io_err};
use crate::job::{Job, TeacherJob};
use tag_io::sha256_hex;

/// What a cell's files on disk leave to do ([`prepare`]).
pub(crate) enum Prepared {
    /// Finished earlier and its files check out: reuse it.
    Finished(Box<CellSummary>),
    /// To run: from its checkpoint when it has one, afresh when its files could not be trusted (why).
    ToRun { rerun_because: Option<String> },
}

/// Whether a cell is finished on disk and, when it is not, readies it to run: files that cannot be trusted
/// ([`Cached::Stale`]) lose their checkpoint, so that the cell starts afresh rather than from one among them.
/// The one rule of reuse for a local run and a cluster task alike.
pub(crate) fn prepare(out: &std::path::Path, c: &Cell) -> Result<Prepared> {
    Ok(match cached(out, c) {
        Cached::Finished(s) => {
            tracing::info!(cell = %c.id, "{}: finished earlier, skipped", c.label());
            Prepared::Finished(s)
        }
        Cached::Absent => Prepared::ToRun {
            rerun_because: None,
        },
        Cached::Stale(why) => {
            tracing::warn!(cell = %c.id, "{}: found on disk but rerun: {why}", c.label());
            discard_checkpoint(&crate::cell::cell_dir(out, &c.id))?;
            Prepared::ToRun {
                rerun_because: Some(why),
            }
        }
    })
}

/// Runner settings.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// The workspace root (demonstration paths are relative to it).
    pub root: PathBuf,
    /// The output directory (`results/<preset>/`); cells go to `cells/<id>/`.
    pub out: PathBuf,
    /// Worker threads (cells in parallel).
    pub jobs: usize,
    /// Draw progress bars on stderr.
    pub progress: bool,
    /// The commit recorded in each summary.
    pub git_commit: String,
    /// A learner cell writes a checkpoint under `cells/<id>/checkpoint/` at the end of an epoch once this
    /// many seconds have passed since its last one, and a cell killed mid-run resumes from it
    /// ([`crate::runner::run_cell`]).
    pub checkpoint_every_s: f64,
    /// Raised to ask running cells to checkpoint at their next epoch's end and stop
    /// ([`tag_agents::CheckpointConfig::stop`]; a cluster task's SIGTERM). Never raised in a local run.
    pub stop: tag_agents::StopFlag,
}

/// The fitted hyperparameters of a GP teacher, per output, as JSON.
fn teacher_json(t: &GpTeacher) -> serde_json::Value {
    let outputs: Vec<serde_json::Value> = t
        .model()
        .gps()
        .iter()
        .map(|gp| {
            serde_json::json!({
                "length_scales": gp.kernel().length_scales(),
                "amplitude": gp.kernel().amplitude(),
                "noise": gp.noise(),
                "jitter": gp.jitter(),
                "log_marginal_likelihood": gp.log_marginal_likelihood(),
            })
        })
        .collect();
    serde_json::json!({ "kind": "gp", "outputs": outputs })
}

/// The teacher's demonstrations of a cell ([`load_demo_file`]), in the cell env's observation units.
fn load_demos(
    root: &Path,
    cfg: &CellConfig,
    t: &TeacherConfig,
    label: &str,
) -> Result<Demonstrations> {
    Ok(in_env_units(
        cfg,
        load_demo_file(root, &t.demos, &t.demos_sha256, label)?,
    ))
}

/// The scale from the demonstrations' observations (recorded in unit coordinates) to the cell env's: 1, or L
/// under a reading that observes arena units.
fn observation_scale(cfg: &CellConfig) -> f64 {
    cfg.env_options
        .map_or(1.0, |o| o.observation_scale(cfg.size))
}

/// Demonstrations with their states scaled into the cell env's observation units (a no-op for the tables' env).
fn in_env_units(cfg: &CellConfig, mut demos: Demonstrations) -> Demonstrations {
    let k = observation_scale(cfg);
    if k != 1.0 {
        for e in &mut demos.episodes {
            for s in &mut e.states {
                s.iter_mut().for_each(|x| *x *= k);
            }
        }
    }
    demos
}

/// A cell's demonstrations, refused when the file's content is not the one the cell id hashed.
fn load_demo_file(root: &Path, rel: &str, sha256: &str, label: &str) -> Result<Demonstrations> {
    let path = root.join(rel);
    let bytes = std::fs::read(&path).map_err(io_err(&path))?;
    if sha256_hex(&bytes) != sha256 {
        return Err(BenchError::Invalid {
            file: path.display().to_string(),
            message: format!(
                "{label}: the file changed since the grid was expanded (its SHA-256 is not the cell's \
                 {sha256}); run again to expand the grid on its new content"
            ),
        });
    }
    let text = String::from_utf8_lossy(&bytes);
    Demonstrations::parse(&text, &path.display().to_string()).map_err(|e| BenchError::Env {
        cell: label.to_string(),
        source: e,
    })
}

fn guided<T: Teacher>(
    teacher: T,
    t: &TeacherConfig,
    low: &[f64],
    high: &[f64],
    seed: u64,
    label: &str,
) -> Result<GuidedPolicy<T>> {
    let params = GuidedParams {
        beta: t.beta,
        t_gp: t.t_gp,
        t_r: t.t_r,
        delta: vec![t.delta],
    };
    GuidedPolicy::new(teacher, &params, low.to_vec(), high.to_vec(), seed).map_err(|e| {
        BenchError::Policy {
            cell: label.to_string(),
            source: e,
        }
    })
}

/// Evaluates the GP teacher alone ([`tag_policy::teacher_episode`]: f(s) clipped to the box, as a
/// deterministic policy) for `cfg.eval_episodes` episodes (episode i reset with `eval_seed + i`). One record,
/// epoch 0.
fn evaluate_teacher<E: Env>(
    teacher: &mut GpTeacher,
    env: &mut E,
    cfg: &CellConfig,
    label: &str,
) -> Result<EpochRecord> {
    let start = Instant::now();
    let t = &cfg.train;
    let returns = (0..t.eval_episodes)
        .map(|i| {
            let seed = t.eval_seed.wrapping_add(i as u64);
            tag_policy::teacher_episode(teacher, env, Some(seed), t.max_eval_episode_steps, |o| {
                o.to_vec()
            })
            .map(|ep| ep.ret)
            .map_err(|e| BenchError::Policy {
                cell: label.to_string(),
                source: e,
            })
        })
        .collect::<Result<Vec<f64>>>()?;
    let (eval_mean, eval_std) = tag_agents::mean_std(&returns);
    Ok(EpochRecord {
        epoch: 0,
        env_steps: 0,
        eval_returns: returns,
        eval_mean,
        eval_std,
        train_returns: Vec::new(),
        guided_ratio: 1.0,
        teacher_asked: None,
        losses: Vec::new(),
        wall_time_s: start.elapsed().as_secs_f64(),
    })
}

/// The environment variable that sets how often a learner cell checkpoints, in seconds (default
/// [`DEFAULT_CHECKPOINT_EVERY_S`]).
pub const CHECKPOINT_EVERY_ENV: &str = "TAG_CHECKPOINT_EVERY_S";

/// Seconds between a cell's checkpoints unless `TAG_CHECKPOINT_EVERY_S` says otherwise: a kill loses at most
/// about this much of a cell's work (plus the epoch under way), and a cell shorter than this (every
/// sparse-reach cell of the ci and quick presets) writes none but its last.
pub const DEFAULT_CHECKPOINT_EVERY_S: f64 = 60.0;

/// The checkpoint interval from `TAG_CHECKPOINT_EVERY_S`, checked before any cell runs.
pub fn checkpoint_every_s() -> Result<f64> {
    parse_checkpoint_every(std::env::var(CHECKPOINT_EVERY_ENV).ok().as_deref())
}

/// The interval a `TAG_CHECKPOINT_EVERY_S` value gives (`None`: unset, the default).
fn parse_checkpoint_every(value: Option<&str>) -> Result<f64> {
    let Some(v) = value else {
        return Ok(DEFAULT_CHECKPOINT_EVERY_S);
    };
    v.trim()
        .parse::<f64>()
        .ok()
        .filter(|s| s.is_finite() && *s >= 0.0)
        .ok_or_else(|| BenchError::Invalid {
            file: CHECKPOINT_EVERY_ENV.into(),
            message: format!(
                "{v:?} is not a number of seconds >= 0; unset it for the default of \
                 {DEFAULT_CHECKPOINT_EVERY_S} s"
            ),
        })
}

/// A cell's checkpoint directory.
pub(crate) fn checkpoint_dir(cell_dir: &Path) -> std::path::PathBuf {
    cell_dir.join("checkpoint")
}

/// Removes a cell's checkpoint, if any (a finished cell's, or one among files that cannot be trusted).
pub(crate) fn discard_checkpoint(cell_dir: &Path) -> Result<()> {
    let d = checkpoint_dir(cell_dir);
    match std::fs::remove_dir_all(&d) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(io_err(&d)(e)),
        _ => Ok(()),
    }
}

/// The checkpoint a cell resumes from: every check of [`tag_agents::inspect_checkpoint`] for the cell `owner`
/// (its id), and its records files holding exactly the checkpoint's records ([`tag_agents::RecordFiles::check_resume`]).
/// `Ok(None)`: there is no checkpoint; `Err(why)`: there is one that must not be resumed. Reads, never writes
/// (`--status` makes the same call on a read-only directory).
pub(crate) fn resumable(
    ckpt_dir: &Path,
    owner: &str,
    cell_dir: &Path,
) -> std::result::Result<Option<tag_agents::CheckpointInfo>, String> {
    let info = tag_agents::inspect_checkpoint(ckpt_dir, Some(owner))
        .map_err(|e| format!("its checkpoint cannot be trusted ({e})"))?;
    let Some(info) = info else { return Ok(None) };
    tag_agents::RecordFiles::check_resume(cell_dir, &info)
        .map_err(|e| format!("its records are not its checkpoint's ({e})"))?;
    Ok(Some(info))
}

/// Runs one cell and writes `records.csv`, `records.jsonl` and (last) `summary.json` under
/// `cell_dir(out, id)`. `on_epoch` is called after every epoch. Runs on the calling thread; the caller
/// decides the rayon pool (the runner uses a one-thread pool per worker, so that a seed fixes the GP fit).
///
/// A learner cell checkpoints into `cells/<id>/checkpoint/` every `opts.checkpoint_every_s` seconds (at an
/// epoch's end). When it finds a checkpoint there (the cell was killed mid-run), it resumes from it: the
/// records of the epochs after the checkpoint are dropped and the run continues, and its records come out
/// equal to an uninterrupted run's (the training loop's resume guarantee; the cell's `wall_time_s` then
/// counts the resumed part only). The checkpoint is removed when the cell finishes.
pub fn run_cell(
    cell: &Cell,
    opts: &RunOptions,
    on_epoch: &(dyn Fn(&EpochRecord) + Sync),
) -> Result<CellSummary> {
    let (root, out, git_commit) = (
        opts.root.as_path(),
        opts.out.as_path(),
        opts.git_commit.as_str(),
    );
    let cfg = &cell.config;
    let label = format!("{} ({})", cell.label(), cell.id);
    let job = Job::of(cfg, &label)?;
    let started_unix_s = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let start = Instant::now();
    let agent_err = |e| BenchError::Agent {
        cell: label.clone(),
        source: e,
    };
    let policy_err = |e| BenchError::Policy {
        cell: label.clone(),
        source: e,
    };
    let mut env = crate::cell_env::make_env(&cfg.env, cfg.size, cfg.env_options.as_ref())?;
    let mut test_env = crate::cell_env::make_env(&cfg.env, cfg.size, cfg.env_options.as_ref())?;
    let space = env.action_space().clone();
    let obs_dim = env.observation_space().dim();
    let dir = cell_dir(out, &cell.id);
    let ckpt = tag_agents::CheckpointConfig {
        dir: checkpoint_dir(&dir),
        every_epochs: usize::MAX,
        every_seconds: Some(opts.checkpoint_every_s),
        stop: opts.stop.clone(),
        owner: Some(cell.id.clone()),
    };
    let resume_from = match job {
        Job::TeacherAlone { .. } => None,
        Job::Learner { .. } => resumable(&ckpt.dir, &cell.id, &dir).unwrap_or_else(|why| {
            // Never a partial resume: a checkpoint that cannot be trusted, or records that are not its own,
            // and the cell starts again from epoch 0 (its records files are replaced).
            tracing::warn!(cell = %cell.id, "{label}: starting afresh, not resuming: {why}");
            None
        }),
    };
    if let Some(c) = &resume_from {
        tracing::info!(cell = %cell.id, "{label}: resuming from its checkpoint after epoch {}", c.epochs_done);
    } else {
        discard_checkpoint(&dir)?;
    }
    let mut sink = CellSink::open(&dir, resume_from.as_ref(), on_epoch)?;
    let mut teacher_info = None;
    match job {
        Job::TeacherAlone { teacher, gp } => {
            let demos = load_demos(root, cfg, teacher, &label)?;
            let mut teacher = GpTeacher::fit(&demos, gp).map_err(policy_err)?;
            teacher_info = Some(teacher_json(&teacher));
            let r = evaluate_teacher(&mut teacher, &mut test_env, cfg, &label)?;
            sink.record(&r).map_err(agent_err)?;
        }
        Job::Learner {
            entry,
            config,
            own_demos,
            teacher,
        } => {
            let own_demos = own_demos
                .map(|d| {
                    load_demo_file(root, &d.path, &d.sha256, &label).map(|x| in_env_units(cfg, x))
                })
                .transpose()?;
            let mut agent = entry.build(
                config,
                &crate::learner::BuildInputs {
                    obs_dim,
                    low: space.low(),
                    high: space.high(),
                    demos: own_demos.as_ref(),
                    label: &label,
                },
            )?;
            let (mut gp_guide, mut eu_guide);
            let teacher = match teacher {
                Some(t) => Some((t.kind, t.config, load_demos(root, cfg, t.config, &label)?)),
                None => None,
            };
            let guide: Option<&mut dyn Guide> = match teacher {
                None => None,
                Some((TeacherJob::Gp(gp), t, demos)) => {
                    let teacher = GpTeacher::fit(&demos, gp).map_err(policy_err)?;
                    teacher_info = Some(teacher_json(&teacher));
                    gp_guide = guided(teacher, t, space.low(), space.high(), cfg.seed, &label)?;
                    Some(&mut gp_guide)
                }
                Some((TeacherJob::Euclidean { t_eu }, t, demos)) => {
                    // T_eu is a distance between observations: the same neighbourhood in the env's units.
                    let t_eu = t_eu * observation_scale(cfg);
                    let teacher = EuclideanTeacher::new(&demos, t_eu).map_err(policy_err)?;
                    eu_guide = guided(teacher, t, space.low(), space.high(), cfg.seed, &label)?;
                    Some(&mut eu_guide)
                }
            };
            tag_agents::train(
                &mut *agent,
                &mut env,
                tag_agents::TrainOptions::new(&mut test_env, &cfg.train, &mut sink)
                    .guide(guide)
                    .checkpoint(&ckpt),
            )
            .map_err(agent_err)?;
        }
    }
    if let Some(e) = sink.error.take() {
        return Err(agent_err(e));
    }
    drop(sink);
    // The summary is derived from the records as written, exactly as a later run's reuse check derives it.
    let read = |name: &str| {
        let p = dir.join(name);
        std::fs::read(&p).map_err(io_err(&p))
    };
    let (csv, jsonl) = (read("records.csv")?, read("records.jsonl")?);
    let records = parse_records(&jsonl, &dir.join("records.jsonl").display().to_string())?;
    let summary = CellSummary {
        id: cell.id.clone(),
        label: cell.label(),
        config: cfg.clone(),
        git_commit: git_commit.to_string(),
        machine: Some(crate::provenance::Machine::here(root)),
        started_unix_s,
        wall_time_s: start.elapsed().as_secs_f64(),
        outcome: RecordsSummary::of(cfg, &records, &csv, &jsonl)?,
        teacher: teacher_info,
        migrated: None,
    };
    // The summary marks the cell finished; the checkpoint goes after it, so a kill in between loses nothing.
    write_summary(&dir, &summary)?;
    discard_checkpoint(&dir)?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_checkpoint_interval_is_read_and_checked() {
        assert_eq!(
            parse_checkpoint_every(None).unwrap(),
            DEFAULT_CHECKPOINT_EVERY_S
        );
        assert_eq!(parse_checkpoint_every(Some(" 0 ")).unwrap(), 0.0);
        assert_eq!(parse_checkpoint_every(Some("2.5")).unwrap(), 2.5);
        for bad in ["-1", "soon", "inf", "NaN", ""] {
            let e = parse_checkpoint_every(Some(bad)).unwrap_err().to_string();
            assert!(
                e.contains(CHECKPOINT_EVERY_ENV) && e.contains("seconds"),
                "{bad}: {e}"
            );
        }
    }
}
