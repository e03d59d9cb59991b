//! Checkpoints: a learner's weights as safetensors, everything else (optimiser moments, replay buffer, RNG
//! states, counters, configs, the training loop's position and the training env's state) beside them.
//!
//! Layout of a checkpoint directory after epoch k (0-based epochs, `k + 1` done):
//!
//! ```text
//! checkpoint.json                  manifest: epochs done, learner, configs, loop state, agent metadata
//! weights-<k+1>.safetensors        network parameters (and targets)
//! state-<k+1>.safetensors          optimiser moments, replay buffer
//! ```
//!
//! Every file is written atomically ([`crate::write_atomic`]: temporary name, fsync, rename, fsync of the
//! directory); the manifest goes last, so a reader sees either the old checkpoint or the new one, never half
//! of one. Files of older checkpoints are deleted after the manifest switched.
//!
//! A checkpoint is trusted by content, not by parse: the manifest records the SHA-256 of each tensor file,
//! the epochs done, env steps and records emitted when it was written with a digest of those records (their
//! `records.jsonl` lines, which a resume checks before continuing the files), the owner it was written for (a
//! bench cell's id) and the SHA-256 of its own fields. Reading checks all of them, then that every tensor
//! file is valid safetensors and every float tensor is finite, and that the loop state's observation and
//! episode return are finite. Any mismatch (a bit flipped in a weight, a file swapped with another cell's, a
//! manifest edited by hand without its digests) is an error naming the file, never a resumed run on damaged
//! state. The digests are unkeyed: they catch accidents, not a consistent edit (weights changed and every
//! digest recomputed), which resumes; only a keyed digest, its key outside the results directory, would.

use std::collections::HashMap;
use std::fs;
use std::path::{Path, PathBuf};

use candle_core::{DType, Device, Tensor};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{AgentError, Result};
use crate::state::{AgentState, TensorMap};
use crate::train_config::TrainConfig;

/// Where the training loop keeps checkpoints and how often it writes one.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CheckpointConfig {
    /// The directory (created when missing). A checkpoint found there is resumed.
    pub dir: PathBuf,
    /// Write after every `every_epochs` epochs (and after the last one); ≥ 1.
    pub every_epochs: usize,
    /// Also write at the end of an epoch when at least this many seconds have passed since the last write
    /// (or the start), so that a kill loses at most about this much work whatever an epoch costs. Writing a
    /// checkpoint reads the state and changes nothing, so when checkpoints fall does not change the run's
    /// numbers. `None`: by epochs only.
    #[serde(default)]
    pub every_seconds: Option<f64>,
    /// Raised from outside (a batch scheduler's SIGTERM ahead of a time limit or a preemption): at the end of
    /// the epoch under way the loop writes a checkpoint and returns [`crate::AgentError::Stopped`], so that a
    /// rerun resumes from there. A checkpoint falls only between epochs (an on-policy learner's rollout is
    /// not part of one), so the signal must come at least one epoch's time before the kill.
    #[serde(skip)]
    pub stop: StopFlag,
    /// Who the checkpoints are for (a bench cell's id), recorded in the manifest: a checkpoint written for
    /// another owner (a directory copied or swapped between cells) is refused on resume. `None`: anyone.
    #[serde(default)]
    pub owner: Option<String>,
}

/// A flag another thread (a signal handler) raises to ask a training run to stop at its next checkpoint
/// ([`CheckpointConfig::stop`]). Clones share the flag; two flags are equal when they are the same flag.
#[derive(Clone, Debug, Default)]
pub struct StopFlag(std::sync::Arc<std::sync::atomic::AtomicBool>);

impl StopFlag {
    /// Asks the run to stop.
    pub fn raise(&self) {
        self.0.store(true, std::sync::atomic::Ordering::SeqCst);
    }

    /// Whether a stop was asked for.
    pub fn is_raised(&self) -> bool {
        self.0.load(std::sync::atomic::Ordering::SeqCst)
    }

    /// The shared flag itself, for code that sets it (`signal_hook::flag::register`).
    pub fn shared(&self) -> std::sync::Arc<std::sync::atomic::AtomicBool> {
        self.0.clone()
    }
}

impl PartialEq for StopFlag {
    fn eq(&self, other: &Self) -> bool {
        std::sync::Arc::ptr_eq(&self.0, &other.0)
    }
}

/// The training loop's position at an epoch boundary.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct LoopState {
    pub(crate) env_steps: usize,
    pub(crate) obs: Vec<f64>,
    pub(crate) episode_return: f64,
    /// κ as bits (it is −∞ before the first evaluation, which JSON cannot hold).
    pub(crate) kappa_bits: u64,
    pub(crate) env: serde_json::Value,
    pub(crate) guide_rng: Option<ChaCha8Rng>,
}

/// The manifest `checkpoint.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct Manifest {
    pub(crate) format: u32,
    pub(crate) learner: String,
    /// [`CheckpointConfig::owner`] of the run that wrote it.
    pub(crate) owner: Option<String>,
    pub(crate) epochs_done: usize,
    /// Epoch records the run had emitted when it wrote the checkpoint (one per epoch: `epochs_done`).
    pub(crate) records: usize,
    /// The digest of those records' `records.jsonl` lines ([`crate::sink::chain_records`]): a resume through
    /// [`crate::RecordFiles::resume`] continues only records files that still hold them, value for value.
    pub(crate) records_sha256: String,
    pub(crate) weights_file: String,
    pub(crate) weights_sha256: String,
    pub(crate) state_file: String,
    pub(crate) state_sha256: String,
    pub(crate) train_config: TrainConfig,
    pub(crate) loop_state: LoopState,
    pub(crate) agent_meta: serde_json::Value,
    /// SHA-256 of the manifest's compact JSON with this field empty: an edit of any field shows.
    pub(crate) manifest_sha256: String,
}

impl Manifest {
    /// The digest [`Manifest::manifest_sha256`] should hold. JSON numbers round-trip exactly
    /// (`float_roundtrip`), so a manifest read back re-serialises to the bytes that were hashed.
    fn digest(&self) -> Result<String> {
        let body = Manifest {
            manifest_sha256: String::new(),
            ..self.clone()
        };
        let bytes = serde_json::to_vec(&body).map_err(|e| {
            AgentError::Checkpoint(format!("could not serialise the manifest: {e}"))
        })?;
        Ok(tag_io::sha256_hex(&bytes))
    }
}

/// What a checkpoint says about where its run stood, read by [`inspect_checkpoint`] after every check.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CheckpointInfo {
    /// Epochs done: the run resumes with this epoch.
    pub epochs_done: usize,
    /// Env steps taken when it was written.
    pub env_steps: usize,
    /// Epoch records emitted when it was written; the records files must hold these.
    pub records: usize,
    /// The digest of those records' `records.jsonl` lines (a chain of SHA-256, one link per line; empty for
    /// none), which [`crate::RecordFiles::check_resume`] recomputes.
    pub records_sha256: String,
    /// The owner it was written for ([`CheckpointConfig::owner`]).
    pub owner: Option<String>,
}

/// 3: the records digest (`records_sha256`). A checkpoint of an older format is refused, and a bench cell then
/// restarts.
const FORMAT: u32 = 3;
const MANIFEST: &str = "checkpoint.json";

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> AgentError + '_ {
    move |source| AgentError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes a tensor file atomically; returns the SHA-256 of what was written (read back from the disk, so
/// that the digest is of the bytes a reader will find).
pub(crate) fn write_tensors(path: &Path, map: &TensorMap) -> Result<String> {
    let tmp = path.with_extension("safetensors.tmp");
    let owned: HashMap<&str, Tensor> = map.0.iter().map(|(k, v)| (k.as_str(), v.clone())).collect();
    if let Err(e) = candle_core::safetensors::save(&owned, &tmp) {
        let _ = fs::remove_file(&tmp);
        return Err(e.into());
    }
    let synced = fs::read(&tmp).and_then(|bytes| {
        fs::File::open(&tmp)?.sync_all()?;
        Ok(bytes)
    });
    let bytes = match synced {
        Ok(b) => b,
        Err(e) => {
            let _ = fs::remove_file(&tmp);
            return Err(io(&tmp)(e));
        }
    };
    tag_io::finish_atomic(&tmp, path).map_err(io(path))?;
    Ok(tag_io::sha256_hex(&bytes))
}

/// Reads a tensor file of a checkpoint and checks it: a file that is not valid safetensors (truncated by a
/// crash or a full disk, overwritten) and a float tensor holding NaN or ±inf are both errors naming the file,
/// the latter also every such tensor and how many of its values are not finite. Training stops at the first
/// non-finite loss, so a non-finite tensor means the file was damaged or the run diverged just before it was
/// written; either way resuming would train on garbage. Every float tensor (weights, optimiser moments,
/// replay contents) is checked in one pass over its values; integer tensors cannot hold non-finite values
/// and are skipped.
///
/// With `sha256`, the file's digest must equal it first: a finite change (a flipped exponent bit, a file
/// swapped with another run's) passes every other check.
pub(crate) fn read_tensors(path: &Path, sha256: Option<&str>) -> Result<TensorMap> {
    if !path.exists() {
        return Err(AgentError::Checkpoint(format!(
            "{} is missing; the checkpoint directory is incomplete (delete it to start afresh)",
            path.display()
        )));
    }
    let bytes = fs::read(path).map_err(io(path))?;
    if let Some(want) = sha256 {
        let got = tag_io::sha256_hex(&bytes);
        if got != want {
            return Err(AgentError::Checkpoint(format!(
                "{} has SHA-256 {got}, its manifest recorded {want}: the file changed after it was written \
                 (corrupt, or swapped with another checkpoint's); delete the checkpoint directory to start \
                 afresh",
                path.display()
            )));
        }
    }
    let map = candle_core::safetensors::load_buffer(&bytes, &Device::Cpu).map_err(|e| {
        AgentError::Checkpoint(format!(
            "{} is not a valid safetensors file ({e}); it is truncated or corrupt, delete the checkpoint \
             directory to start afresh",
            path.display()
        ))
    })?;
    let mut names: Vec<&String> = map.keys().collect();
    names.sort();
    let mut bad = Vec::new();
    for name in names {
        let (count, total) = non_finite(&map[name]).map_err(|e| {
            AgentError::Checkpoint(format!(
                "{}: tensor {name} could not be checked for NaN or inf ({e}); the file is corrupt or was \
                 not written by tag-agents, delete the checkpoint directory to start afresh",
                path.display()
            ))
        })?;
        if count > 0 {
            bad.push(format!("{name} ({count} of {total} values)"));
        }
    }
    if !bad.is_empty() {
        return Err(AgentError::Checkpoint(format!(
            "{} holds NaN or inf in tensor {}; the file is corrupt or the run diverged before it was written, \
             delete the checkpoint directory to start afresh",
            path.display(),
            bad.join(", tensor ")
        )));
    }
    Ok(TensorMap(map))
}

/// How many values of `t` are NaN or ±inf, and how many values it has (integer tensors: none).
fn non_finite(t: &Tensor) -> Result<(usize, usize)> {
    let total = t.elem_count();
    let count = match t.dtype() {
        d if d.is_int() => 0,
        DType::F32 => count_non_finite(&t.flatten_all()?.to_vec1::<f32>()?),
        DType::F64 => count_non_finite(&t.flatten_all()?.to_vec1::<f64>()?),
        _ => count_non_finite(&t.flatten_all()?.to_dtype(DType::F64)?.to_vec1::<f64>()?),
    };
    Ok((count, total))
}

fn count_non_finite<T: Copy + Into<f64>>(xs: &[T]) -> usize {
    xs.iter().filter(|&&x| !x.into().is_finite()).count()
}

/// Errors unless the loop state's observation and episode return are finite: the loop would carry a NaN
/// into the learner's first step. κ is not checked, it is −∞ until the first evaluation. JSON cannot hold
/// NaN or ±inf, so a manifest edited to hold one is refused by the parser already (`1e999` does not parse
/// either); this check keeps the guarantee independent of the manifest's format.
fn check_loop_state(path: &Path, l: &LoopState) -> Result<()> {
    let obs_bad = l.obs.iter().filter(|x| !x.is_finite()).count();
    if obs_bad > 0 || !l.episode_return.is_finite() {
        return Err(AgentError::Checkpoint(format!(
            "{}: the loop state holds NaN or inf (obs {:?}, episode_return {}); the manifest is corrupt, \
             delete the checkpoint directory to start afresh",
            path.display(),
            l.obs,
            l.episode_return
        )));
    }
    Ok(())
}

/// Writes a checkpoint atomically (see the module docs). `records`: the epoch records emitted so far.
#[allow(clippy::too_many_arguments)]
pub(crate) fn write(
    dir: &Path,
    owner: Option<&str>,
    learner: &str,
    epochs_done: usize,
    records: usize,
    records_sha256: &str,
    state: &AgentState,
    train_config: &TrainConfig,
    loop_state: LoopState,
) -> Result<()> {
    fs::create_dir_all(dir).map_err(io(dir))?;
    let weights_file = tensor_file("weights", epochs_done);
    let state_file = tensor_file("state", epochs_done);
    let weights_sha256 = write_tensors(&dir.join(&weights_file), &state.weights)?;
    let state_sha256 = write_tensors(&dir.join(&state_file), &state.tensors)?;
    let mut manifest = Manifest {
        format: FORMAT,
        learner: learner.to_string(),
        owner: owner.map(str::to_string),
        epochs_done,
        records,
        records_sha256: records_sha256.to_string(),
        weights_file: weights_file.clone(),
        weights_sha256,
        state_file: state_file.clone(),
        state_sha256,
        train_config: train_config.clone(),
        loop_state,
        agent_meta: state.meta.clone(),
        manifest_sha256: String::new(),
    };
    manifest.manifest_sha256 = manifest.digest()?;
    let text = serde_json::to_vec_pretty(&manifest)
        .map_err(|e| AgentError::Checkpoint(format!("could not serialise the manifest: {e}")))?;
    let path = dir.join(MANIFEST);
    tag_io::write_atomic(&path, &text).map_err(io(&path))?;
    // Older checkpoints' tensor files are no longer referenced.
    for entry in fs::read_dir(dir).map_err(io(dir))? {
        let entry = entry.map_err(io(dir))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let ours = name == weights_file || name == state_file;
        if !ours
            && name.ends_with(".safetensors")
            && (name.starts_with("weights-") || name.starts_with("state-"))
        {
            fs::remove_file(entry.path()).map_err(io(&entry.path()))?;
        }
    }
    Ok(())
}

/// The name of a checkpoint's tensor file: `weights-000007.safetensors` after 7 epochs.
fn tensor_file(kind: &str, epochs_done: usize) -> String {
    format!("{kind}-{epochs_done:06}.safetensors")
}

/// Reads and checks the manifest in `dir` (format, its own digest, its fields against each other, the owner),
/// `None` when there is none. The tensor files are not read.
fn read_manifest(dir: &Path, owner: Option<&str>) -> Result<Option<Manifest>> {
    let path = dir.join(MANIFEST);
    if !path.exists() {
        return Ok(None);
    }
    let text = fs::read(&path).map_err(io(&path))?;
    let bad = |what: String| {
        AgentError::Checkpoint(format!(
            "{}: {what}; delete the checkpoint directory to start afresh",
            path.display()
        ))
    };
    // The format first, so that an older checkpoint is named as such rather than as unparseable.
    #[derive(Deserialize)]
    struct Format {
        format: u32,
    }
    let f: Format = serde_json::from_slice(&text)
        .map_err(|e| bad(format!("not a tag-agents checkpoint manifest ({e})")))?;
    if f.format != FORMAT {
        return Err(bad(format!(
            "format {} but this build reads format {FORMAT}",
            f.format
        )));
    }
    let m: Manifest = serde_json::from_slice(&text)
        .map_err(|e| bad(format!("not a tag-agents checkpoint manifest ({e})")))?;
    let digest = m.digest()?;
    if digest != m.manifest_sha256 {
        return Err(bad(format!(
            "its fields hash to {digest}, not the {} it recorded: the manifest was edited or damaged",
            m.manifest_sha256
        )));
    }
    if m.weights_file != tensor_file("weights", m.epochs_done)
        || m.state_file != tensor_file("state", m.epochs_done)
        || m.records != m.epochs_done
    {
        return Err(bad(format!(
            "epochs_done {} disagrees with its files {} and {} or its {} records",
            m.epochs_done, m.weights_file, m.state_file, m.records
        )));
    }
    if let Some(want) = owner
        && m.owner.as_deref() != Some(want)
    {
        return Err(bad(format!(
            "it was written for {}, this run is {want} (copied or swapped between runs)",
            m.owner.as_deref().unwrap_or("no owner")
        )));
    }
    check_loop_state(&path, &m.loop_state)?;
    Ok(Some(m))
}

/// Reads the checkpoint in `dir` for `owner` (`None`: any owner), `None` when there is none.
pub(crate) fn read(dir: &Path, owner: Option<&str>) -> Result<Option<(Manifest, AgentState)>> {
    let Some(m) = read_manifest(dir, owner)? else {
        return Ok(None);
    };
    let state = AgentState {
        weights: read_tensors(&dir.join(&m.weights_file), Some(&m.weights_sha256))?,
        tensors: read_tensors(&dir.join(&m.state_file), Some(&m.state_sha256))?,
        meta: m.agent_meta.clone(),
    };
    Ok(Some((m, state)))
}

/// How many epochs the checkpoint in `dir` has done, `None` when there is none; every check of a resume is
/// made (any owner).
pub fn checkpoint_epochs(dir: &Path) -> Result<Option<usize>> {
    Ok(inspect_checkpoint(dir, None)?.map(|i| i.epochs_done))
}

/// The checkpoint in `dir` as a resume for `owner` would find it (`None`: any owner), after every check a
/// resume makes (manifest digest and fields, owner, tensor files' digests, safetensors, finite values);
/// `None` when there is none.
pub fn inspect_checkpoint(dir: &Path, owner: Option<&str>) -> Result<Option<CheckpointInfo>> {
    Ok(read(dir, owner)?.map(|(m, _)| CheckpointInfo {
        epochs_done: m.epochs_done,
        env_steps: m.loop_state.env_steps,
        records: m.records,
        records_sha256: m.records_sha256,
        owner: m.owner,
    }))
}

/// The checkpoint in `dir` as its manifest says, without reading the tensor files (a status display: cheap,
/// and what a resume would find unless a tensor file is damaged); `None` when there is none.
pub fn peek_checkpoint(dir: &Path) -> Result<Option<CheckpointInfo>> {
    Ok(read_manifest(dir, None)?.map(|m| CheckpointInfo {
        epochs_done: m.epochs_done,
        env_steps: m.loop_state.env_steps,
        records: m.records,
        records_sha256: m.records_sha256,
        owner: m.owner,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn loop_state(obs: Vec<f64>, episode_return: f64, kappa: f64) -> LoopState {
        LoopState {
            env_steps: 3,
            obs,
            episode_return,
            kappa_bits: kappa.to_bits(),
            env: serde_json::Value::Null,
            guide_rng: None,
        }
    }

    #[test]
    fn a_non_finite_obs_or_episode_return_is_an_error_naming_the_manifest() {
        let path = Path::new("/ckpt/checkpoint.json");
        assert!(
            check_loop_state(path, &loop_state(vec![0.5, -1.0], 2.0, f64::NEG_INFINITY)).is_ok()
        );
        for l in [
            loop_state(vec![0.5, f64::NAN], 2.0, 0.0),
            loop_state(vec![f64::INFINITY], 2.0, 0.0),
            loop_state(vec![0.5], f64::NEG_INFINITY, 0.0),
        ] {
            let msg = check_loop_state(path, &l).unwrap_err().to_string();
            assert!(msg.contains("/ckpt/checkpoint.json"), "{msg}");
            assert!(msg.contains("delete the checkpoint directory"), "{msg}");
        }
    }

    /// A tensor file written with a NaN (a run that diverged just before its checkpoint) passes its digest and
    /// is refused by the finiteness check, naming the file, the tensor and the count.
    #[test]
    fn a_non_finite_tensor_is_an_error_naming_the_file_and_tensor() {
        let dir = std::env::temp_dir().join(format!("tag-ckpt-nan-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let path = dir.join("weights-000001.safetensors");
        let dev = Device::Cpu;
        let t = Tensor::from_vec(vec![1.0f32, f32::NAN, 2.0], 3, &dev).unwrap();
        let ok = Tensor::from_vec(vec![1.0f32], 1, &dev).unwrap();
        let map = TensorMap(
            [("a.w".to_string(), t), ("b".to_string(), ok)]
                .into_iter()
                .collect(),
        );
        let sha = write_tensors(&path, &map).unwrap();
        let msg = read_tensors(&path, Some(&sha)).unwrap_err().to_string();
        assert!(msg.contains(&path.display().to_string()), "{msg}");
        assert!(msg.contains("tensor a.w (1 of 3 values)"), "{msg}");
        assert!(msg.contains("delete the checkpoint directory"), "{msg}");
        let msg = read_tensors(&path, Some("00")).unwrap_err().to_string();
        assert!(msg.contains("its manifest recorded 00"), "{msg}");
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn non_finite_counts_float_values_and_skips_integer_tensors() {
        let dev = Device::Cpu;
        let t =
            Tensor::from_vec(vec![1.0f32, f32::NAN, f32::INFINITY, -2.0], (2, 2), &dev).unwrap();
        assert_eq!(non_finite(&t).unwrap(), (2, 4));
        let t = Tensor::from_vec(vec![f64::NEG_INFINITY, 0.0], 2, &dev).unwrap();
        assert_eq!(non_finite(&t).unwrap(), (1, 2));
        let t = Tensor::new(f32::NAN, &dev)
            .unwrap()
            .to_dtype(DType::BF16)
            .unwrap();
        assert_eq!(non_finite(&t).unwrap(), (1, 1));
        let t = Tensor::from_vec(vec![7u32, 8], 2, &dev).unwrap();
        assert_eq!(non_finite(&t).unwrap(), (0, 2));
    }
}
