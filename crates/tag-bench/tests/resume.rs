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

use tag_bench::plan::ReproduceOptions;
use tag_bench::reproduce::reproduce;

/// Tells the child where to run: the sandbox root.
const CHILD_ROOT: &str = "TAG_RESUME_TEST_ROOT";
/// Tells the child where to write its results.
const CHILD_OUT: &str = "TAG_RESUME_TEST_OUT";
/// Tells the child which table's smoke grid to run, and for how many epochs: `<table>:<epochs>`.
const CHILD_GRID: &str = "TAG_RESUME_TEST_GRID";

/// The smoke grid of `table` with `epochs` per cell: long enough that the kill lands mid-cell (the smoke
/// preset's own epochs take milliseconds).
fn opts(root: &Path, out: &Path, table: u32, epochs: usize) -> ReproduceOptions {
    ReproduceOptions {
        root: root.to_path_buf(),
        out: out.to_path_buf(),
        tables: vec![table],
        preset: "smoke".into(),
        jobs: 1,
        seeds: None,
        epochs: Some(epochs),
        env: None,
        reading: None,
        algorithms: None,
        progress: false,
    }
}

/// The run the parent kills. Ignored unless the parent starts it (with the three variables set).
#[test]
#[ignore = "the child process of the kill-and-resume tests"]
fn child_runs_the_grid() {
    let var = |k| std::env::var(k).expect("started by the parent test");
    let (root, out) = (
        PathBuf::from(var(CHILD_ROOT)),
        PathBuf::from(var(CHILD_OUT)),
    );
    let grid = var(CHILD_GRID);
    let (table, epochs) = grid.split_once(':').unwrap();
    reproduce(&opts(
        &root,
        &out,
        table.parse().unwrap(),
        epochs.parse().unwrap(),
    ))
    .unwrap();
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

/// SAC, TAG-SAC, TAE-SAC and the GP alone at L = 10 on the smoke preset's small nets (Table III's smoke grid).
#[test]
fn a_killed_cell_resumes_and_matches_an_uninterrupted_run() {
    kill_and_resume("resume", 3, 150);
}

/// The five methods of Table IV on delayed Hopper (its smoke grid: epochs of 1000 steps, small nets), so that a
/// MuJoCo cell resumes bit for bit too (the env's state travels in the checkpoint).
#[cfg(feature = "mujoco")]
#[test]
fn a_killed_mujoco_cell_resumes_and_matches_an_uninterrupted_run() {
    kill_and_resume("resume-mujoco", 4, 8);
}

/// Runs the smoke grid of `table` straight, then again in a child killed mid-cell and rerun, and compares.
fn kill_and_resume(name: &str, table: u32, epochs: usize) {
    let root = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&root);
    copy_dir(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data"),
        &root.join("data"),
    );
    let (straight, killed) = (root.join("straight"), root.join("killed"));
    reproduce(&opts(&root, &straight, table, epochs)).unwrap();

    // The child checkpoints after every epoch; it is killed (SIGKILL) once a cell holds a checkpoint of two
    // epochs or more and has not finished.
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "child_runs_the_grid", "--ignored", "--quiet"])
        .env(CHILD_ROOT, &root)
        .env(CHILD_OUT, &killed)
        .env(CHILD_GRID, format!("{table}:{epochs}"))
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
            t.elapsed() < Duration::from_secs(300),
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
    assert!(resumable >= done && resumable < epochs, "{resumable}");

    reproduce(&opts(&root, &killed, table, epochs)).unwrap();
    assert!(cell.join("summary.json").exists());
    assert!(
        !cell.join("checkpoint").exists(),
        "a finished cell keeps no checkpoint"
    );
    let (a, b) = (records(&straight), records(&killed));
    assert_eq!(a.len(), b.len());
    let id = cell.file_name().unwrap().to_string_lossy().into_owned();
    assert_eq!(a[&id].len(), epochs);
    assert_eq!(
        a, b,
        "the resumed grid's records differ from the uninterrupted grid's"
    );
}
