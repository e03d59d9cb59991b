//! A cell killed mid-run with SIGKILL resumes from its checkpoint when the grid runs again, and its records come
//! out equal to those of a run that was never interrupted.
//!
//! The killed run is a child process: this test binary run again on [`child_runs_the_grid`] (ignored in a
//! normal run), which the parent kills once a cell has checkpointed and not finished.

mod common;
use common::copy_dir;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use tag_bench::report::{ReproduceOptions, reproduce};

/// Tells the child where to run: the sandbox root.
const CHILD_ROOT: &str = "TAG_RESUME_TEST_ROOT";
/// Tells the child where to write its results.
const CHILD_OUT: &str = "TAG_RESUME_TEST_OUT";

fn opts(root: &Path, out: &Path) -> ReproduceOptions {
    ReproduceOptions {
        root: root.to_path_buf(),
        out: out.to_path_buf(),
        // SAC, TAG-SAC, TAE-SAC and the GP alone at L = 10 on the smoke preset's small nets.
        tables: vec![3],
        preset: "smoke".into(),
        jobs: 1,
        seeds: None,
        // Long enough that the kill lands mid-cell (the smoke preset's 2 epochs take milliseconds).
        epochs: Some(150),
        env: None,
        progress: false,
    }
}

/// The run the parent kills. Ignored unless the parent starts it (with the two variables set).
#[test]
#[ignore = "the child process of a_killed_cell_resumes_and_matches_an_uninterrupted_run"]
fn child_runs_the_grid() {
    let root = PathBuf::from(std::env::var(CHILD_ROOT).expect("started by the parent test"));
    let out = PathBuf::from(std::env::var(CHILD_OUT).expect("started by the parent test"));
    reproduce(&opts(&root, &out)).unwrap();
}

/// Each cell's `records.jsonl` lines without their wall times, by cell id.
fn records(out: &Path) -> std::collections::BTreeMap<String, Vec<serde_json::Value>> {
    let mut all = std::collections::BTreeMap::new();
    for e in std::fs::read_dir(out.join("cells")).unwrap() {
        let dir = e.unwrap().path();
        let text = std::fs::read_to_string(dir.join("records.jsonl")).unwrap();
        let lines = text
            .lines()
            .map(|l| {
                let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
                v.as_object_mut().unwrap().remove("wall_time_s");
                v
            })
            .collect();
        all.insert(
            dir.file_name().unwrap().to_string_lossy().into_owned(),
            lines,
        );
    }
    all
}

/// A cell directory with a readable checkpoint of at least 2 epochs and no summary yet, if any.
fn checkpointed_unfinished(out: &Path) -> Option<(PathBuf, usize)> {
    for e in std::fs::read_dir(out.join("cells")).ok()? {
        let dir = e.ok()?.path();
        if dir.join("summary.json").exists() {
            continue;
        }
        if let Ok(Some(done)) = tag_agents::checkpoint_epochs(&dir.join("checkpoint"))
            && done >= 2
        {
            return Some((dir, done));
        }
    }
    None
}

#[test]
fn a_killed_cell_resumes_and_matches_an_uninterrupted_run() {
    let root = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("resume");
    let _ = std::fs::remove_dir_all(&root);
    copy_dir(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data"),
        &root.join("data"),
    );
    let (straight, killed) = (root.join("straight"), root.join("killed"));
    reproduce(&opts(&root, &straight)).unwrap();

    // The child checkpoints after every epoch; it is killed (SIGKILL) once a cell holds a checkpoint of two
    // epochs or more and has not finished.
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "child_runs_the_grid", "--ignored", "--quiet"])
        .env(CHILD_ROOT, &root)
        .env(CHILD_OUT, &killed)
        .env(tag_bench::runner::CHECKPOINT_EVERY_ENV, "0")
        .spawn()
        .unwrap();
    let t = Instant::now();
    let (cell, done) = loop {
        if let Some(found) = checkpointed_unfinished(&killed) {
            child.kill().unwrap();
            break found;
        }
        assert!(
            child.try_wait().unwrap().is_none(),
            "the child finished before a cell could be caught mid-run"
        );
        assert!(
            t.elapsed() < Duration::from_secs(120),
            "no checkpoint appeared"
        );
        std::thread::sleep(Duration::from_millis(2));
    };
    child.wait().unwrap();
    assert!(!cell.join("summary.json").exists());
    // What the rerun will resume from: the checkpoint as the kill left it (possibly a later one than seen).
    let resumable = tag_agents::checkpoint_epochs(&cell.join("checkpoint"))
        .unwrap()
        .unwrap();
    assert!(resumable >= done && resumable < 150, "{resumable}");

    reproduce(&opts(&root, &killed)).unwrap();
    assert!(cell.join("summary.json").exists());
    assert!(
        !cell.join("checkpoint").exists(),
        "a finished cell keeps no checkpoint"
    );
    let (a, b) = (records(&straight), records(&killed));
    assert_eq!(a.len(), b.len());
    let id = cell.file_name().unwrap().to_string_lossy().into_owned();
    assert_eq!(a[&id].len(), 150);
    assert_eq!(
        a, b,
        "the resumed grid's records differ from the uninterrupted grid's"
    );
}
