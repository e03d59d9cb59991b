//! The checkpoint reader's front door, fuzzed: a real checkpoint (SAC, one epoch, owner "cell-a") with random
//! damage to its manifest or tensor files (a number replaced, bytes changed, the file cut, a file removed)
//! either reads back as the same checkpoint (the damage changed no field: white space, say) and then resumes
//! to the end, or is an error naming the checkpoint's directory. Never a panic, never a resume of changed
//! state. Seeded (a fixed proptest seed), so a failure reproduces.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use proptest::prelude::*;
use tag_agents::{
    CheckpointConfig, CheckpointInfo, Sac, SacConfig, TrainConfig, TrainOptions,
    inspect_checkpoint, train,
};

const OWNER: &str = "cell-a";

fn sac() -> Sac {
    let cfg = SacConfig {
        hidden: vec![8, 8],
        batch_size: 16,
        warmup_steps: 20,
        seed: 3,
        ..SacConfig::default()
    };
    Sac::new(4, &[-1.0; 2], &[1.0; 2], cfg).unwrap()
}

fn cfg(epochs: usize) -> TrainConfig {
    TrainConfig {
        epochs,
        steps_per_epoch: 40,
        eval_episodes: 1,
        train_seed: 11,
        ..TrainConfig::default()
    }
}

fn ckpt(dir: &Path) -> CheckpointConfig {
    CheckpointConfig {
        dir: dir.to_path_buf(),
        every_epochs: 1,
        every_seconds: None,
        stop: Default::default(),
        owner: Some(OWNER.into()),
    }
}

/// A checkpoint's files, (name, bytes) each, and what it reads as.
type Pristine = (Vec<(String, Vec<u8>)>, CheckpointInfo);

/// The pristine checkpoint; written once per test binary.
fn pristine() -> &'static Pristine {
    static P: OnceLock<Pristine> = OnceLock::new();
    P.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("tag-ckpt-prop-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let (mut env, mut test_env) = (
            tag_envs::sparse_reach(10).unwrap(),
            tag_envs::sparse_reach(10).unwrap(),
        );
        train(
            &mut sac(),
            &mut env,
            TrainOptions::new(&mut test_env, &cfg(1), &mut Vec::new()).checkpoint(&ckpt(&dir)),
        )
        .unwrap();
        let info = inspect_checkpoint(&dir, Some(OWNER)).unwrap().unwrap();
        let mut files: Vec<(String, Vec<u8>)> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| {
                let p = e.unwrap().path();
                (
                    p.file_name().unwrap().to_string_lossy().into_owned(),
                    std::fs::read(&p).unwrap(),
                )
            })
            .collect();
        files.sort();
        std::fs::remove_dir_all(&dir).unwrap();
        (files, info)
    })
}

#[derive(Clone, Debug)]
enum Damage {
    /// In the manifest: the k-th number (mod their count) replaced by a value of `VALUES`.
    ManifestNumber(usize, usize),
    /// In file f (mod the count): the byte at k (mod its length) replaced.
    Byte(usize, usize, u8),
    /// File f cut at k (mod its length).
    Cut(usize, usize),
    /// File f removed.
    Remove(usize),
}

const VALUES: &[&str] = &[
    "0",
    "1",
    "2",
    "-1",
    "1e308",
    "18446744073709551616",
    "0.5",
    "null",
    "\"\"",
];

fn damage() -> impl Strategy<Value = Damage> {
    prop_oneof![
        3 => (any::<usize>(), 0..VALUES.len()).prop_map(|(k, v)| Damage::ManifestNumber(k, v)),
        3 => (any::<usize>(), any::<usize>(), any::<u8>()).prop_map(|(f, k, b)| Damage::Byte(f, k, b)),
        1 => (any::<usize>(), any::<usize>()).prop_map(|(f, k)| Damage::Cut(f, k)),
        1 => any::<usize>().prop_map(Damage::Remove),
    ]
}

/// Byte ranges of the JSON numbers in `text`.
fn numbers(text: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < text.len() {
        let starts = text[i].is_ascii_digit()
            || (text[i] == b'-' && text.get(i + 1).is_some_and(u8::is_ascii_digit));
        if starts && (i == 0 || b" [:,\n".contains(&text[i - 1])) {
            let s = i;
            i += 1;
            while i < text.len() && (text[i].is_ascii_digit() || b"eE.+-".contains(&text[i])) {
                i += 1;
            }
            out.push((s, i));
        } else {
            i += 1;
        }
    }
    out
}

fn damaged(case: usize, d: &Damage) -> PathBuf {
    let (files, _) = pristine();
    let dir = std::env::temp_dir().join(format!("tag-ckpt-prop-{}-{case}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let manifest = files
        .iter()
        .position(|(n, _)| n == "checkpoint.json")
        .unwrap();
    for (i, (name, bytes)) in files.iter().enumerate() {
        let mut b = bytes.clone();
        let hit = |f: usize| f % files.len() == i;
        match *d {
            Damage::ManifestNumber(k, v) if i == manifest => {
                let nums = numbers(&b);
                let (s, t) = nums[k % nums.len()];
                b.splice(s..t, VALUES[v].bytes());
            }
            Damage::Byte(f, k, byte) if hit(f) => {
                let j = k % b.len();
                b[j] = byte;
            }
            Damage::Cut(f, k) if hit(f) => b.truncate(k % b.len()),
            Damage::Remove(f) if hit(f) => continue,
            _ => {}
        }
        std::fs::write(dir.join(name), b).unwrap();
    }
    dir
}

proptest! {
    // A fixed seed: the same cases on every run, so that a failure reproduces; no regression file is written into
    // the source tree (a failing case is printed with its inputs).
    #![proptest_config(ProptestConfig {
        cases: 96,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x7a6),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn a_damaged_checkpoint_reads_as_itself_or_fails_naming_its_directory(d in damage(), case in any::<u32>()) {
        let (_, info) = pristine();
        let dir = damaged(case as usize, &d);
        match inspect_checkpoint(&dir, Some(OWNER)) {
            Ok(Some(got)) => {
                // Only a change no field sees is accepted, and that checkpoint resumes to the end.
                prop_assert_eq!(&got, info);
                let (mut env, mut test_env) = (
                    tag_envs::sparse_reach(10).unwrap(),
                    tag_envs::sparse_reach(10).unwrap(),
                );
                let started = train(
                    &mut sac(),
                    &mut env,
                    TrainOptions::new(&mut test_env, &cfg(2), &mut Vec::new()).checkpoint(&ckpt(&dir)),
                );
                prop_assert_eq!(started.ok(), Some(1), "an accepted checkpoint did not resume after epoch 1");
            }
            Ok(None) => {
                // Only the manifest's removal leaves no checkpoint at all.
                prop_assert!(!dir.join("checkpoint.json").exists());
            }
            Err(e) => {
                let msg = e.to_string();
                prop_assert!(msg.contains(&dir.display().to_string()), "{msg}");
            }
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
