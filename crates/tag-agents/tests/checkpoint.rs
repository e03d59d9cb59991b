//! Checkpoints: a run stopped after epoch k and resumed gives exactly the records of an uninterrupted run;
//! checkpoint files are replaced atomically; bad checkpoints are errors.

mod common;

use std::path::{Path, PathBuf};

use tag_agents::{
    Agent, AgentError, CSV_HEADER, CheckpointConfig, CheckpointInfo, Ddpg, DdpgConfig, EpochRecord,
    Guide, Ppo, PpoConfig, RECORDS_CSV, RECORDS_JSONL, RecordFiles, RecordSink, Sac, SacConfig,
    TrainConfig, TrainOptions, Vpg, VpgConfig, checkpoint_epochs, records_sha256, train,
};
use tag_policy::{GpTeacher, GuidedPolicy, RewardShaping};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tag-agents-ckpt-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn guide(seed: u64) -> GuidedPolicy<GpTeacher> {
    common::sparse_reach_guide(10, seed)
}

fn sac() -> Sac {
    let cfg = SacConfig {
        hidden: vec![32, 32],
        batch_size: 32,
        warmup_steps: 50,
        seed: 3,
        ..SacConfig::default()
    };
    Sac::new(4, &[-1.0; 2], &[1.0; 2], cfg).unwrap()
}

fn ddpg() -> Ddpg {
    let cfg = DdpgConfig {
        hidden: vec![32, 32],
        batch_size: 32,
        warmup_steps: 50,
        seed: 4,
        ..DdpgConfig::default()
    };
    Ddpg::new(4, &[-1.0; 2], &[1.0; 2], cfg).unwrap()
}

fn cfg(epochs: usize) -> TrainConfig {
    TrainConfig {
        epochs,
        steps_per_epoch: 150,
        eval_episodes: 3,
        train_seed: 11,
        shaping: Some(RewardShaping { c: 1.0 }),
        ..TrainConfig::default()
    }
}

/// Everything of a record but its wall time, as bits.
fn key(rs: &[EpochRecord]) -> Vec<Vec<u64>> {
    rs.iter()
        .map(|r| {
            let mut k = vec![r.epoch as u64, r.env_steps as u64, r.guided_ratio.to_bits()];
            k.extend(r.eval_returns.iter().map(|x| x.to_bits()));
            k.push(u64::MAX);
            k.extend(r.train_returns.iter().map(|x| x.to_bits()));
            k.push(u64::MAX);
            k.extend(r.losses.iter().map(|(_, v)| v.to_bits()));
            k
        })
        .collect()
}

/// Runs `make()` for `total` epochs straight, then for `stop` epochs with checkpoints and, from fresh
/// objects, resumed to `total`; returns (uninterrupted, first part + resumed part).
fn straight_and_resumed<A: Agent>(
    make: &dyn Fn() -> A,
    guided: bool,
    stop: usize,
    total: usize,
    every: usize,
    dir: &Path,
) -> (Vec<EpochRecord>, Vec<EpochRecord>) {
    let go = |epochs: usize, ckpt: Option<&CheckpointConfig>, out: &mut Vec<EpochRecord>| {
        let mut agent = make();
        let mut env = tag_envs::sparse_reach(10).unwrap();
        let mut test_env = tag_envs::sparse_reach(10).unwrap();
        let mut g = guide(5);
        let gd: Option<&mut dyn Guide> = if guided { Some(&mut g) } else { None };
        match ckpt {
            Some(c) => train(
                &mut agent,
                &mut env,
                TrainOptions::new(&mut test_env, &cfg(epochs), out)
                    .guide(gd)
                    .checkpoint(c),
            )
            .unwrap(),
            None => {
                train(
                    &mut agent,
                    &mut env,
                    TrainOptions::new(&mut test_env, &cfg(epochs), out).guide(gd),
                )
                .unwrap();
                0
            }
        }
    };
    let mut straight = Vec::new();
    go(total, None, &mut straight);
    let c = CheckpointConfig {
        dir: dir.to_path_buf(),
        every_epochs: every,
        every_seconds: None,
        stop: Default::default(),
        owner: None,
    };
    let mut parts = Vec::new();
    assert_eq!(go(stop, Some(&c), &mut parts), 0);
    assert_eq!(checkpoint_epochs(dir).unwrap(), Some(stop));
    assert_eq!(go(total, Some(&c), &mut parts), stop);
    (straight, parts)
}

#[test]
fn tag_sac_resumed_run_equals_uninterrupted_run() {
    let dir = tmp("sac");
    let (a, b) = straight_and_resumed(&sac, true, 3, 6, 1, &dir);
    assert_eq!(b.len(), 6);
    assert_eq!(key(&a), key(&b));
    assert!(a.iter().any(|r| r.guided_ratio > 0.0), "the guide was used");
    assert!(
        a[2].losses.iter().any(|(n, _)| n == "critic"),
        "SAC learned before the stop"
    );
    // One checkpoint on disk, no temporary files left.
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "checkpoint.json",
            "state-000006.safetensors",
            "weights-000006.safetensors"
        ]
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_raised_stop_flag_checkpoints_at_the_epoch_end_and_the_rerun_resumes_from_there() {
    let dir = tmp("stop");
    let total = 5;
    let run = |c: &CheckpointConfig, out: &mut Vec<EpochRecord>| {
        let (mut agent, mut env, mut test_env, mut g) = (
            sac(),
            tag_envs::sparse_reach(10).unwrap(),
            tag_envs::sparse_reach(10).unwrap(),
            guide(5),
        );
        train(
            &mut agent,
            &mut env,
            TrainOptions::new(&mut test_env, &cfg(total), out)
                .guide(Some(&mut g))
                .checkpoint(c),
        )
    };
    let mut straight = Vec::new();
    let plain = CheckpointConfig {
        dir: dir.join("straight"),
        every_epochs: usize::MAX,
        every_seconds: None,
        stop: Default::default(),
        owner: None,
    };
    assert_eq!(run(&plain, &mut straight).unwrap(), 0);
    // Raised before the run (a SIGTERM during its first epoch): it stops after epoch 0, checkpointed, though
    // neither `every_epochs` nor `every_seconds` would have written one there.
    let c = CheckpointConfig {
        dir: dir.join("stopped"),
        ..plain.clone()
    };
    c.stop.raise();
    let mut parts = Vec::new();
    match run(&c, &mut parts) {
        Err(AgentError::Stopped { epochs_done: 1 }) => {}
        other => panic!("expected a stop after 1 epoch, got {other:?}"),
    }
    assert_eq!(parts.len(), 1);
    assert_eq!(checkpoint_epochs(&c.dir).unwrap(), Some(1));
    let resumed = CheckpointConfig {
        stop: Default::default(),
        ..c.clone()
    };
    assert_eq!(run(&resumed, &mut parts).unwrap(), 1);
    assert_eq!(key(&straight), key(&parts));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn ddpg_resumed_run_equals_uninterrupted_run_without_guide() {
    let dir = tmp("ddpg");
    // every 2 epochs, stopped after 3: the last epoch of a run always writes one.
    let (a, b) = straight_and_resumed(&ddpg, false, 3, 5, 2, &dir);
    assert_eq!(key(&a), key(&b));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn tag_vpg_and_tag_ppo_resumed_runs_equal_uninterrupted_runs() {
    let vpg = || {
        let cfg = VpgConfig {
            hidden: vec![16, 16],
            rollout_steps: 150,
            critic_steps: 5,
            seed: 6,
            ..VpgConfig::default()
        };
        Vpg::new(4, &[-1.0; 2], &[1.0; 2], cfg).unwrap()
    };
    let dir = tmp("vpg");
    let (a, b) = straight_and_resumed(&vpg, true, 2, 4, 1, &dir);
    assert_eq!(key(&a), key(&b));
    std::fs::remove_dir_all(&dir).unwrap();
    // A rollout of 100 steps in epochs of 150: the checkpoint holds a half-full rollout.
    let ppo = || {
        let cfg = PpoConfig {
            hidden: vec![16, 16],
            rollout_steps: 100,
            update_epochs: 2,
            seed: 7,
            ..PpoConfig::default()
        };
        Ppo::new(4, &[-1.0; 2], &[1.0; 2], cfg).unwrap()
    };
    let dir = tmp("ppo");
    let (a, b) = straight_and_resumed(&ppo, true, 3, 5, 1, &dir);
    assert_eq!(key(&a), key(&b));
    std::fs::remove_dir_all(&dir).unwrap();
}

fn sparse_reach_demos() -> tag_envs::Demonstrations {
    tag_envs::Demonstrations::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/demos/sparse-reach-L10.jsonl"),
    )
    .unwrap()
}

#[test]
fn sacfd_gail_sac_and_vail_sac_resumed_runs_equal_uninterrupted_runs() {
    use tag_agents::{
        AdversarialConfig, AdversarialCore, Bottleneck, DiscriminatorConfig, SacFd, SacFdConfig,
    };
    let small = SacConfig {
        hidden: vec![32, 32],
        batch_size: 32,
        warmup_steps: 50,
        seed: 8,
        ..SacConfig::default()
    };
    let demos = sparse_reach_demos();
    let sacfd = || {
        let cfg = SacFdConfig {
            sac: small.clone(),
            ..SacFdConfig::default()
        };
        SacFd::new(4, &[-1.0; 2], &[1.0; 2], cfg, &demos).unwrap()
    };
    let dir = tmp("sacfd");
    let (a, b) = straight_and_resumed(&sacfd, false, 3, 5, 1, &dir);
    assert_eq!(key(&a), key(&b));
    assert!(
        a[4].losses.iter().any(|(n, _)| *n == "bc"),
        "{:?}",
        a[4].losses
    );
    std::fs::remove_dir_all(&dir).unwrap();
    for kind in [Bottleneck::None, Bottleneck::Variational] {
        let make = || {
            let cfg = AdversarialConfig {
                sac: small.clone(),
                disc: DiscriminatorConfig {
                    hidden: vec![16, 16],
                    batch_size: 32,
                    // A visible β within a few epochs, so that its restore is tested.
                    beta_lr: 1e-2,
                    ..DiscriminatorConfig::default()
                },
            };
            AdversarialCore::learner(kind, 4, &[-1.0; 2], &[1.0; 2], cfg, &demos).unwrap()
        };
        let dir = tmp(&format!("{kind:?}"));
        let (a, b) = straight_and_resumed(&make, false, 3, 5, 1, &dir);
        assert_eq!(key(&a), key(&b), "{kind:?}");
        if kind == Bottleneck::Variational {
            let beta = a[4].losses.iter().find(|(n, _)| *n == "beta").unwrap().1;
            assert!(beta > 0.0, "β {beta}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
    // Other demonstrations than the checkpoint's are an error.
    let dir = tmp("sacfd-demos");
    let c = CheckpointConfig {
        dir: dir.clone(),
        every_epochs: 1,
        every_seconds: None,
        stop: Default::default(),
        owner: None,
    };
    let (mut env, mut test_env) = (
        tag_envs::sparse_reach(10).unwrap(),
        tag_envs::sparse_reach(10).unwrap(),
    );
    let mut recs = Vec::new();
    train(
        &mut sacfd(),
        &mut env,
        TrainOptions::new(&mut test_env, &cfg(1), &mut recs).checkpoint(&c),
    )
    .unwrap();
    let mut other = demos.clone();
    other.episodes[0].actions[0][0] *= 0.5;
    let cfg_fd = SacFdConfig {
        sac: small.clone(),
        ..SacFdConfig::default()
    };
    let mut moved = SacFd::new(4, &[-1.0; 2], &[1.0; 2], cfg_fd, &other).unwrap();
    let e = train(
        &mut moved,
        &mut env,
        TrainOptions::new(&mut test_env, &cfg(2), &mut recs).checkpoint(&c),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("other demonstrations"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn resuming_with_another_config_or_guide_is_an_error() {
    let dir = tmp("mismatch");
    let c = CheckpointConfig {
        dir: dir.clone(),
        every_epochs: 1,
        every_seconds: None,
        stop: Default::default(),
        owner: None,
    };
    let mut env = tag_envs::sparse_reach(10).unwrap();
    let mut test_env = tag_envs::sparse_reach(10).unwrap();
    let mut recs = Vec::new();
    train(
        &mut sac(),
        &mut env,
        TrainOptions::new(&mut test_env, &cfg(1), &mut recs).checkpoint(&c),
    )
    .unwrap();
    // Another learner config.
    let other = Sac::new(
        4,
        &[-1.0; 2],
        &[1.0; 2],
        SacConfig {
            hidden: vec![32, 32],
            batch_size: 32,
            warmup_steps: 50,
            seed: 99,
            ..SacConfig::default()
        },
    )
    .unwrap();
    let err = train(
        &mut { other },
        &mut env,
        TrainOptions::new(&mut test_env, &cfg(2), &mut recs).checkpoint(&c),
    )
    .unwrap_err();
    assert!(matches!(err, AgentError::Checkpoint(_)), "{err}");
    // Another learner.
    let err = train(
        &mut ddpg(),
        &mut env,
        TrainOptions::new(&mut test_env, &cfg(2), &mut recs).checkpoint(&c),
    )
    .unwrap_err();
    assert!(err.to_string().contains("SAC checkpoint"), "{err}");
    // With a guide where there was none.
    let mut g = guide(0);
    let err = train(
        &mut sac(),
        &mut env,
        TrainOptions::new(&mut test_env, &cfg(2), &mut recs)
            .guide(Some(&mut g))
            .checkpoint(&c),
    )
    .unwrap_err();
    assert!(err.to_string().contains("guide"), "{err}");
    // Another train config (not only epochs).
    let err = train(
        &mut sac(),
        &mut env,
        TrainOptions::new(
            &mut test_env,
            &TrainConfig {
                steps_per_epoch: 10,
                ..cfg(2)
            },
            &mut recs,
        )
        .checkpoint(&c),
    )
    .unwrap_err();
    assert!(err.to_string().contains("train config"), "{err}");
    // A corrupt manifest.
    std::fs::write(dir.join("checkpoint.json"), b"{ not json").unwrap();
    let err = train(
        &mut sac(),
        &mut env,
        TrainOptions::new(&mut test_env, &cfg(2), &mut recs).checkpoint(&c),
    )
    .unwrap_err();
    assert!(matches!(err, AgentError::Checkpoint(_)), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Both record files get every record, and a resume drops the records past the checkpoint from both.
#[test]
fn record_files_write_both_files_and_drop_records_past_a_checkpoint_on_resume() {
    let dir = tmp("records");
    let rec = |epoch: usize| EpochRecord {
        epoch,
        env_steps: 10 * (epoch + 1),
        eval_returns: vec![1.5, -2.0],
        eval_mean: -0.25,
        eval_std: 1.75,
        train_returns: vec![3.0],
        guided_ratio: 0.5,
        teacher_asked: Some(7),
        losses: vec![("critic".into(), 0.125)],
        wall_time_s: 0.01,
    };
    let mut s = RecordFiles::create(&dir).unwrap();
    for e in 0..4 {
        s.record(&rec(e)).unwrap();
    }
    drop(s);
    let csv = std::fs::read_to_string(dir.join(RECORDS_CSV)).unwrap();
    assert_eq!(csv.lines().next(), Some(CSV_HEADER));
    assert_eq!(csv.lines().count(), 5);
    assert_eq!(csv.lines().nth(1), Some("0,10,-0.25,1.75,1,3,0.5,0.01"));
    let jsonl = || std::fs::read_to_string(dir.join(RECORDS_JSONL)).unwrap();
    let first: EpochRecord = serde_json::from_str(jsonl().lines().next().unwrap()).unwrap();
    assert_eq!(first.losses, rec(0).losses);
    assert_eq!(first.eval_returns, rec(0).eval_returns);
    let at = |epochs_done: usize, env_steps: usize| CheckpointInfo {
        epochs_done,
        env_steps,
        records: epochs_done,
        records_sha256: records_sha256(&(0..epochs_done).map(rec).collect::<Vec<_>>()).unwrap(),
        owner: None,
    };
    // Records that are not the checkpoint's: a checkpoint later than the records (the files cut short), or
    // one at other env steps. Nothing is changed by the refusal.
    let before = std::fs::read_to_string(dir.join(RECORDS_CSV)).unwrap();
    let msg = RecordFiles::resume(&dir, &at(6, 60))
        .unwrap_err()
        .to_string();
    assert!(msg.contains("it holds 4 of epochs 0..6 (0–3)"), "{msg}");
    let msg = RecordFiles::resume(&dir, &at(2, 25))
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("its record of epoch 1 ends at 20 env steps"),
        "{msg}"
    );
    assert_eq!(
        std::fs::read_to_string(dir.join(RECORDS_CSV)).unwrap(),
        before
    );
    // A value edited before the checkpoint, the line still a valid record at the right epoch and env steps:
    // refused by the records digest (records.jsonl) or by the row's mismatch with its record (records.csv).
    let (csv_path, jsonl_path) = (dir.join(RECORDS_CSV), dir.join(RECORDS_JSONL));
    let jsonl_before = jsonl();
    std::fs::write(&jsonl_path, jsonl_before.replacen("-0.25", "99.0", 1)).unwrap();
    let msg = RecordFiles::resume(&dir, &at(2, 20))
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("records.jsonl") && msg.contains("a line edited or damaged"),
        "{msg}"
    );
    std::fs::write(&jsonl_path, &jsonl_before).unwrap();
    std::fs::write(&csv_path, before.replacen("0,10,-0.25", "0,10,99", 1)).unwrap();
    let msg = RecordFiles::resume(&dir, &at(2, 20))
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("records.csv: its row of epoch 0 is \"0,10,99"),
        "{msg}"
    );
    std::fs::write(&csv_path, &before).unwrap();
    // A checkpoint whose digest is of other records (another run's, at the same epochs and env steps).
    let other = CheckpointInfo {
        records_sha256: records_sha256(&[rec(1), rec(0)]).unwrap(),
        ..at(2, 20)
    };
    assert!(RecordFiles::check_resume(&dir, &other).is_err());
    let mut s = RecordFiles::resume(&dir, &at(2, 20)).unwrap();
    s.record(&rec(2)).unwrap();
    drop(s);
    let epochs: Vec<String> = std::fs::read_to_string(dir.join(RECORDS_CSV))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().to_string())
        .collect();
    assert_eq!(epochs, ["0", "1", "2"]);
    let epochs: Vec<usize> = jsonl()
        .lines()
        .map(|l| serde_json::from_str::<EpochRecord>(l).unwrap().epoch)
        .collect();
    assert_eq!(epochs, [0, 1, 2]);
    std::fs::write(dir.join(RECORDS_CSV), "not,a,header\n").unwrap();
    assert!(RecordFiles::resume(&dir, &at(1, 10)).is_err());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A one-epoch SAC checkpoint (weights, Adam moments and a non-empty replay buffer) in a fresh directory.
fn sac_checkpoint(name: &str) -> CheckpointConfig {
    let c = CheckpointConfig {
        dir: tmp(name),
        every_epochs: 1,
        every_seconds: None,
        stop: Default::default(),
        owner: None,
    };
    let mut env = tag_envs::sparse_reach(10).unwrap();
    let mut test_env = tag_envs::sparse_reach(10).unwrap();
    train(
        &mut sac(),
        &mut env,
        TrainOptions::new(&mut test_env, &cfg(1), &mut Vec::new()).checkpoint(&c),
    )
    .unwrap();
    c
}

/// Resuming the checkpoint of [`sac_checkpoint`] for one more epoch; its error.
fn resume_err(c: &CheckpointConfig) -> AgentError {
    let mut env = tag_envs::sparse_reach(10).unwrap();
    let mut test_env = tag_envs::sparse_reach(10).unwrap();
    train(
        &mut sac(),
        &mut env,
        TrainOptions::new(&mut test_env, &cfg(2), &mut Vec::new()).checkpoint(c),
    )
    .unwrap_err()
}

/// Replaces the first values of tensor `name` (one whose name ends with `name` when `suffix`) in the
/// safetensors file `path` with `values`; returns the full tensor name.
fn poison(path: &Path, name: &str, suffix: bool, values: &[f32]) -> String {
    let dev = candle_core::Device::Cpu;
    let mut map = candle_core::safetensors::load(path, &dev).unwrap();
    let full = map
        .keys()
        .find(|k| {
            if suffix {
                k.ends_with(name)
            } else {
                *k == name
            }
        })
        .unwrap_or_else(|| panic!("no tensor {name} in {}: {:?}", path.display(), map.keys()))
        .clone();
    let t = &map[&full];
    let mut v = t.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    assert!(v.len() >= values.len() && v.iter().all(|x| x.is_finite()));
    v[..values.len()].copy_from_slice(values);
    let poisoned = candle_core::Tensor::from_vec(v, t.shape(), &dev).unwrap();
    map.insert(full.clone(), poisoned);
    candle_core::safetensors::save(&map, path).unwrap();
    full
}

#[test]
fn a_truncated_weights_file_is_an_error_naming_it() {
    let c = sac_checkpoint("truncated");
    let path = c.dir.join("weights-000001.safetensors");
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    let err = resume_err(&c);
    let msg = err.to_string();
    assert!(matches!(err, AgentError::Checkpoint(_)), "{msg}");
    assert!(msg.contains(&path.display().to_string()), "{msg}");
    assert!(msg.contains("SHA-256"), "{msg}");
    assert!(msg.contains("delete the checkpoint directory"), "{msg}");
    std::fs::remove_dir_all(&c.dir).unwrap();
}

#[test]
fn a_garbage_state_file_is_an_error_naming_it() {
    let c = sac_checkpoint("garbage");
    let path = c.dir.join("state-000001.safetensors");
    std::fs::write(
        &path,
        b"\x07\x00\x00\x00\x00\x00\x00\x00not a safetensors header at all",
    )
    .unwrap();
    let err = resume_err(&c);
    let msg = err.to_string();
    assert!(matches!(err, AgentError::Checkpoint(_)), "{msg}");
    assert!(msg.contains(&path.display().to_string()), "{msg}");
    assert!(msg.contains("delete the checkpoint directory"), "{msg}");
    // Not even a header length.
    std::fs::write(&path, b"xyz").unwrap();
    let msg = resume_err(&c).to_string();
    assert!(msg.contains(&path.display().to_string()), "{msg}");
    std::fs::remove_dir_all(&c.dir).unwrap();
}

/// A change to a tensor file that keeps it valid safetensors, finite or not, is caught by its digest: a NaN
/// written in, and one exponent bit flipped in a weight (finite, so no other check would see it).
#[test]
fn a_changed_tensor_file_is_an_error_naming_the_file() {
    let c = sac_checkpoint("nan-weights");
    let path = c.dir.join("weights-000001.safetensors");
    poison(&path, "actor.0.weight", false, &[f32::NAN]);
    let err = resume_err(&c);
    let msg = err.to_string();
    assert!(matches!(err, AgentError::Checkpoint(_)), "{msg}");
    assert!(msg.contains(&path.display().to_string()), "{msg}");
    assert!(msg.contains("SHA-256"), "{msg}");
    assert!(msg.contains("delete the checkpoint directory"), "{msg}");
    std::fs::remove_dir_all(&c.dir).unwrap();

    let c = sac_checkpoint("flipped-state");
    let path = c.dir.join("state-000001.safetensors");
    let mut bytes = std::fs::read(&path).unwrap();
    // One bit of the last byte (the high byte of the last tensor's last value): the file stays valid
    // safetensors and, for a float, the value stays finite unless it was near the top of its range.
    let last = bytes.len() - 1;
    bytes[last] ^= 0x01;
    std::fs::write(&path, &bytes).unwrap();
    let msg = resume_err(&c).to_string();
    assert!(
        msg.contains(&path.display().to_string()) && msg.contains("SHA-256"),
        "{msg}"
    );
    std::fs::remove_dir_all(&c.dir).unwrap();
}

/// A manifest edited by hand (its epochs made to disagree with its files, or the digest of a swapped weights
/// file copied in) is refused by the manifest's own digest.
#[test]
fn an_edited_manifest_is_an_error_naming_it() {
    let c = sac_checkpoint("manifest-edit");
    let path = c.dir.join("checkpoint.json");
    let original = std::fs::read_to_string(&path).unwrap();
    for (from, to) in [
        ("\"epochs_done\": 1", "\"epochs_done\": 2"),
        ("\"env_steps\": ", "\"env_steps\": 1"),
    ] {
        assert!(original.contains(from), "{original}");
        std::fs::write(&path, original.replacen(from, to, 1)).unwrap();
        let err = resume_err(&c);
        let msg = err.to_string();
        assert!(matches!(err, AgentError::Checkpoint(_)), "{msg}");
        assert!(msg.contains(&path.display().to_string()), "{msg}");
        assert!(msg.contains("edited or damaged"), "{msg}");
    }
    std::fs::remove_dir_all(&c.dir).unwrap();
}

/// A checkpoint written for one owner is refused by another (a checkpoint directory copied between cells).
#[test]
fn another_owners_checkpoint_is_refused() {
    let mut c = sac_checkpoint("owner");
    c.owner = Some("cell-b".into());
    let msg = resume_err(&c).to_string();
    assert!(
        msg.contains("written for no owner, this run is cell-b"),
        "{msg}"
    );
    std::fs::remove_dir_all(&c.dir).unwrap();
}

#[test]
fn a_manifest_with_an_out_of_range_loop_state_is_an_error_naming_it() {
    let c = sac_checkpoint("manifest-range");
    let path = c.dir.join("checkpoint.json");
    let mut m: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    assert!(m["loop_state"]["episode_return"].is_number(), "{m}");
    m["loop_state"]["episode_return"] = serde_json::json!("PLACEHOLDER");
    let text = serde_json::to_string(&m)
        .unwrap()
        .replace("\"PLACEHOLDER\"", "1e999");
    std::fs::write(&path, text).unwrap();
    let err = resume_err(&c);
    let msg = err.to_string();
    assert!(matches!(err, AgentError::Checkpoint(_)), "{msg}");
    assert!(msg.contains(&path.display().to_string()), "{msg}");
    std::fs::remove_dir_all(&c.dir).unwrap();
}
