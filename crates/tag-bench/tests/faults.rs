//! Fault injection: a results directory damaged in every way a crash, a full disk or a careless hand can damage
//! it, then run again. Each case ends in one of two ways only: the rerun's records equal those of a run that was
//! never interrupted, or a clear error with nothing lost. (SIGKILL mid-cell: `resume.rs`; two writers:
//! `trust.rs`; the committed bands and unknown names: `xtask/tests/cli.rs`.)
//!
//! The damaged directory starts as a cluster task leaves a stopped cell: two learner cells each stopped on a
//! signal after epoch 1 and again after epoch 2 (`run_task` with its stop flag raised), so each holds a
//! checkpoint of 2 epochs and the records of epochs 0 and 1.

mod common;
use common::copy_dir;

use std::path::{Path, PathBuf};
use std::time::Duration;

use tag_bench::cell::cell_dir;
use tag_bench::plan::{Plan, ReproduceOptions};
use tag_bench::reproduce::reproduce;
use tag_bench::slurm::{CellState, status};
use tag_bench::task::{TaskOptions, TaskOutcome, run_task};
use tag_bench::task_record::{TaskRecord, TaskState};

/// Epochs per cell: enough that a checkpoint of 2 epochs is mid-run.
const EPOCHS: usize = 5;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Table III's smoke grid (SAC, TAG-SAC, TAE-SAC and the GP alone at L = 10) for [`EPOCHS`] epochs.
fn opts(out: &Path) -> ReproduceOptions {
    ReproduceOptions {
        root: root(),
        out: out.to_path_buf(),
        tables: vec![3],
        preset: "smoke".into(),
        jobs: 1,
        seeds: Some(1),
        epochs: Some(EPOCHS),
        env: None,
        reading: None,
        algorithms: None,
        progress: false,
    }
}

fn fresh(name: &str) -> PathBuf {
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out).unwrap();
    out
}

/// A cell's records, one JSON value per line, `wall_time_s` removed (the one thing two runs may differ in).
fn records(out: &Path, id: &str) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(cell_dir(out, id).join("records.jsonl")).unwrap();
    text.lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            v.as_object_mut().unwrap().remove("wall_time_s");
            v
        })
        .collect()
}

/// The wall time of a cell's first record: kept by a resume, new after a restart from epoch 0.
fn first_wall_time(out: &Path, id: &str) -> f64 {
    let text = std::fs::read_to_string(cell_dir(out, id).join("records.jsonl")).unwrap();
    let v: serde_json::Value = serde_json::from_str(text.lines().next().unwrap()).unwrap();
    v["wall_time_s"].as_f64().unwrap()
}

/// Runs cell `id` as a task with the stop flag raised: it stops, checkpointed, after one more epoch.
fn stop_after_one_more_epoch(out: &Path, id: &str) {
    let stop = tag_agents::StopFlag::default();
    stop.raise();
    let t = TaskOptions {
        reproduce: opts(out),
        git_commit: tag_bench::provenance::git_commit(&root()),
        stop,
        job: None,
        log: None,
        lock_wait: Duration::ZERO,
    };
    match run_task(&t, id).unwrap() {
        TaskOutcome::Stopped { .. } => {}
        o => panic!("{id} did not stop: {o:?}"),
    }
}

fn checkpoint(out: &Path, id: &str) -> PathBuf {
    cell_dir(out, id).join("checkpoint")
}

/// Flips one bit of the byte at `from_end` bytes before the end of `path`.
fn flip(path: &Path, from_end: usize, bit: u8) {
    let mut b = std::fs::read(path).unwrap();
    let i = b.len() - 1 - from_end;
    b[i] ^= bit;
    std::fs::write(path, b).unwrap();
}

#[test]
fn every_damaged_checkpoint_or_record_file_restarts_its_cell_and_the_records_equal_an_uninterrupted_run()
 {
    let straight = fresh("faults-straight");
    reproduce(&opts(&straight)).unwrap();
    let cells = Plan::load(&opts(&straight)).unwrap().cells();
    let learners: Vec<String> = cells
        .iter()
        .filter(|c| c.config.algorithm.id() != "gp")
        .map(|c| c.id.clone())
        .collect();
    let (a, b) = (learners[0].clone(), learners[1].clone());

    // The stopped directory every case starts from.
    let base = fresh("faults-base");
    for id in [&a, &b] {
        stop_after_one_more_epoch(&base, id);
        stop_after_one_more_epoch(&base, id);
        let info = tag_agents::inspect_checkpoint(&checkpoint(&base, id), Some(id))
            .unwrap()
            .unwrap();
        assert_eq!((info.epochs_done, info.records), (2, 2));
        assert_eq!(records(&base, id).len(), 2);
    }
    // `--status` of a local run killed mid-cell (its worker's record says running, no lock is held) sees the
    // checkpoint: checkpointed after epoch 2 of 5, not "not started" or "lost".
    let status_dir = fresh("faults-status");
    copy_dir(&base, &status_dir);
    let mut r = TaskRecord::load(&status_dir, &a).unwrap().unwrap();
    r.state = TaskState::Running;
    std::fs::write(
        TaskRecord::path(&status_dir, &a),
        serde_json::to_string(&r).unwrap(),
    )
    .unwrap();
    let states = status(&status_dir, &cells, None).unwrap();
    let i = cells.iter().position(|c| c.id == a).unwrap();
    assert_eq!(
        states[i],
        CellState::Checkpointed {
            epochs_done: 2,
            epochs: EPOCHS
        }
    );

    type Fault = fn(&Path, &str, &str);
    let cases: Vec<(&str, bool, Fault)> = vec![
        // The control: nothing damaged, the cell resumes (its first record kept).
        ("intact", true, |_, _, _| {}),
        ("weights-truncated", false, |out, a, _| {
            let p = checkpoint(out, a).join("weights-000002.safetensors");
            let bytes = std::fs::read(&p).unwrap();
            std::fs::write(&p, &bytes[..bytes.len() / 2]).unwrap();
        }),
        // Exponent bits of the last weight: finite, valid safetensors; only the digest sees it.
        ("weights-exponent-flipped", false, |out, a, _| {
            flip(
                &checkpoint(out, a).join("weights-000002.safetensors"),
                0,
                0x01,
            )
        }),
        ("state-bit-flipped", false, |out, a, _| {
            flip(
                &checkpoint(out, a).join("state-000002.safetensors"),
                3,
                0x10,
            )
        }),
        ("state-swapped-with-another-cells", false, |out, a, b| {
            let name = "state-000002.safetensors";
            std::fs::copy(checkpoint(out, b).join(name), checkpoint(out, a).join(name)).unwrap();
        }),
        // Whole checkpoint directories exchanged: each is consistent, and another cell's.
        ("checkpoints-exchanged", false, |out, a, b| {
            let (ca, cb, tmp) = (checkpoint(out, a), checkpoint(out, b), out.join("swap"));
            std::fs::rename(&ca, &tmp).unwrap();
            std::fs::rename(&cb, &ca).unwrap();
            std::fs::rename(&tmp, &cb).unwrap();
        }),
        ("manifest-epochs-edited", false, |out, a, _| {
            let p = checkpoint(out, a).join("checkpoint.json");
            let t = std::fs::read_to_string(&p).unwrap();
            assert!(t.contains("\"epochs_done\": 2"));
            std::fs::write(&p, t.replace("\"epochs_done\": 2", "\"epochs_done\": 1")).unwrap();
        }),
        ("manifest-truncated", false, |out, a, _| {
            let p = checkpoint(out, a).join("checkpoint.json");
            let t = std::fs::read(&p).unwrap();
            std::fs::write(&p, &t[..t.len() / 3]).unwrap();
        }),
        ("tensor-file-missing", false, |out, a, _| {
            std::fs::remove_file(checkpoint(out, a).join("state-000002.safetensors")).unwrap();
        }),
        // Records behind the checkpoint: a line cut, a file gone.
        ("records-jsonl-cut", false, |out, a, _| {
            let p = cell_dir(out, a).join("records.jsonl");
            let t = std::fs::read_to_string(&p).unwrap();
            std::fs::write(&p, format!("{}\n", t.lines().next().unwrap())).unwrap();
        }),
        ("records-csv-missing", false, |out, a, _| {
            std::fs::remove_file(cell_dir(out, a).join("records.csv")).unwrap();
        }),
        // A value edited before the checkpoint, the line still a valid record of its epoch and env steps: the
        // checkpoint's records digest sees it.
        ("records-value-edited", false, |out, a, _| {
            let p = cell_dir(out, a).join("records.jsonl");
            let t = std::fs::read_to_string(&p).unwrap();
            let lines: Vec<String> = t
                .lines()
                .enumerate()
                .map(|(i, l)| {
                    let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
                    if i == 1 {
                        v["eval_mean"] = (v["eval_mean"].as_f64().unwrap() + 1.0).into();
                    }
                    serde_json::to_string(&v).unwrap()
                })
                .collect();
            std::fs::write(&p, lines.join("\n") + "\n").unwrap();
        }),
    ];
    for (name, resumes, fault) in cases {
        let out = fresh(&format!("faults-{name}"));
        std::fs::remove_dir_all(&out).unwrap();
        copy_dir(&base, &out);
        fault(&out, &a, &b);
        // `--status` makes the resume's checks and says which way the next run will go.
        let state =
            &status(&out, &cells, None).unwrap()[cells.iter().position(|c| c.id == a).unwrap()];
        assert_eq!(
            matches!(state, CellState::Restarts { .. }),
            !resumes,
            "{name}: --status says {state:?}"
        );
        let first_before = first_wall_time(&out, &a);
        reproduce(&opts(&out)).unwrap_or_else(|e| panic!("{name}: {e}"));
        for c in &cells {
            assert_eq!(
                records(&out, &c.id),
                records(&straight, &c.id),
                "{name}: cell {} differs from the uninterrupted run",
                c.label()
            );
            assert!(
                !checkpoint(&out, &c.id).exists(),
                "{name}: a finished cell kept its checkpoint"
            );
        }
        assert_eq!(
            first_wall_time(&out, &a) == first_before,
            resumes,
            "{name}: the cell {} where it should have {}",
            if resumes { "restarted" } else { "resumed" },
            if resumes { "resumed" } else { "restarted" }
        );
    }
}

/// While a local run works on a cell, `--status` says so (a local run, its host, its epoch), not "not started";
/// once it is done, finished.
#[test]
fn the_status_sees_a_local_run_at_work() {
    let out = fresh("faults-status-local");
    let o = ReproduceOptions {
        epochs: Some(60),
        ..opts(&out)
    };
    let cells = Plan::load(&o).unwrap().cells();
    let run = {
        let o = o.clone();
        std::thread::spawn(move || reproduce(&o).map(|_| ()).map_err(|e| e.to_string()))
    };
    let t = std::time::Instant::now();
    let seen = loop {
        let states = status(&out, &cells, None).unwrap();
        if let Some(s) = states.iter().find(|s| {
            matches!(s, CellState::Running { job: None, progress: Some(p), .. } if p.epochs >= 1)
        }) {
            break s.clone();
        }
        assert!(!run.is_finished(), "the run ended before the status saw it");
        assert!(
            t.elapsed() < Duration::from_secs(120),
            "no running cell seen"
        );
        std::thread::sleep(Duration::from_millis(2));
    };
    let CellState::Running { host, progress, .. } = &seen else {
        unreachable!()
    };
    let p = progress.as_ref().unwrap();
    assert!(!host.is_empty() && p.of == 60 && p.epochs < 60, "{seen:?}");
    run.join().unwrap().unwrap();
    let states = status(&out, &cells, None).unwrap();
    assert!(
        states.iter().all(|s| *s == CellState::Finished),
        "{states:?}"
    );
}

/// Every file under `dir`, recursively.
fn files(dir: &Path) -> Vec<PathBuf> {
    let mut v = Vec::new();
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let p = e.path();
        if p.is_dir() {
            v.extend(files(&p));
        } else {
            v.push(p);
        }
    }
    v
}

/// A 100 KiB tmpfs as the results directory: the run fails with an error that names what could not be written
/// (the cells among it), leaves no temporary or partial file (every PNG whole, every summary one the reuse
/// check accepts), and the same directory, moved to a disk with room, finishes into records equal to an
/// uninterrupted run's. Needs root (it mounts the tmpfs): `.ci/run` runs it with `--ignored`.
#[test]
#[ignore = "needs root to mount a tmpfs; run by .ci/run"]
fn a_full_disk_fails_clearly_leaves_no_partial_file_and_loses_nothing() {
    // Tables I–III's smoke grid: its records, tables and Figs. 5 and 6 need more than 100 KiB.
    let opts = |out: &Path| ReproduceOptions {
        tables: vec![1, 2, 3],
        ..opts(out)
    };
    let straight = fresh("faults-disk-straight");
    reproduce(&opts(&straight)).unwrap();
    let cells = Plan::load(&opts(&straight)).unwrap().cells();

    let small = fresh("faults-disk-small");
    let mounted = std::process::Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=100k", "tmpfs"])
        .arg(&small)
        .status()
        .unwrap();
    assert!(mounted.success(), "mount failed (not root?)");
    let result = std::panic::catch_unwind(|| {
        let e = match reproduce(&opts(&small)) {
            Ok(_) => panic!("a grid of {} cells fit in 100 KiB", cells.len()),
            Err(e) => e.to_string(),
        };
        eprintln!("the full disk's error: {e}");
        assert!(
            e.contains("No space left on device") || e.contains("os error 28"),
            "{e}"
        );
        let all = files(&small);
        for p in &all {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            assert!(
                !name.contains(".tmp"),
                "a temporary file was left: {}",
                p.display()
            );
            if name.ends_with(".png") {
                let b = std::fs::read(p).unwrap();
                assert!(
                    b.starts_with(b"\x89PNG") && b.ends_with(&[0xae, 0x42, 0x60, 0x82]),
                    "{} is not a whole PNG",
                    p.display()
                );
            }
        }
        // A failed cell is named in the error.
        for c in &cells {
            let dir = cell_dir(&small, &c.id);
            let finished = matches!(
                tag_bench::cell::cached(&small, c),
                tag_bench::cell::Cached::Finished(_)
            );
            assert!(
                finished || !dir.join("summary.json").exists(),
                "{}: a summary the reuse check rejects",
                c.label()
            );
            if dir.exists() && !finished {
                assert!(e.contains(&c.id), "{} is not named in: {e}", c.label());
            }
        }
        let moved = fresh("faults-disk-moved");
        copy_dir(&small, &moved);
        moved
    });
    let unmounted = std::process::Command::new("umount")
        .arg(&small)
        .status()
        .unwrap();
    let moved = result.unwrap_or_else(|p| std::panic::resume_unwind(p));
    assert!(unmounted.success());
    reproduce(&opts(&moved)).unwrap();
    for c in &cells {
        assert_eq!(
            records(&moved, &c.id),
            records(&straight, &c.id),
            "{}: differs from the uninterrupted run after the disk had room",
            c.label()
        );
    }
}

/// `--status` of a read-only results directory (an archived run, a collaborator's mount) reads it, writes
/// nothing, and makes the resume's checks there: an intact checkpoint "checkpointed", an edited record "restarts".
#[test]
#[ignore = "needs root to bind-mount a directory read-only; run by .ci/run"]
fn status_reads_a_read_only_results_directory() {
    let base = fresh("faults-ro-base");
    let cells = Plan::load(&opts(&base)).unwrap().cells();
    let learners: Vec<String> = cells
        .iter()
        .filter(|c| c.config.algorithm.id() != "gp")
        .map(|c| c.id.clone())
        .collect();
    let (a, b) = (&learners[0], &learners[1]);
    for id in [a, b] {
        stop_after_one_more_epoch(&base, id);
    }
    // b's first record edited (a valid line): the next run would restart b.
    let p = cell_dir(&base, b).join("records.jsonl");
    let t = std::fs::read_to_string(&p).unwrap();
    let first = t.lines().next().unwrap();
    let mut v: serde_json::Value = serde_json::from_str(first).unwrap();
    v["eval_mean"] = (v["eval_mean"].as_f64().unwrap() - 1.0).into();
    std::fs::write(
        &p,
        t.replacen(first, &serde_json::to_string(&v).unwrap(), 1),
    )
    .unwrap();
    let ro = fresh("faults-ro-mount");
    let run = |args: &[&str]| {
        let s = std::process::Command::new("mount")
            .args(args)
            .status()
            .unwrap();
        assert!(s.success(), "mount {args:?} failed (not root?)");
    };
    run(&["--bind", base.to_str().unwrap(), ro.to_str().unwrap()]);
    run(&["-o", "remount,ro,bind", ro.to_str().unwrap()]);
    let result = std::panic::catch_unwind(|| {
        assert!(
            std::fs::write(ro.join("probe"), b"x").is_err(),
            "the mount is writable"
        );
        let states = status(&ro, &cells, None).unwrap();
        let at = |id: &str| &states[cells.iter().position(|c| c.id == id).unwrap()];
        assert_eq!(
            at(a),
            &CellState::Stopped {
                message: TaskRecord::load(&base, a).unwrap().unwrap().message
            }
        );
        match at(b) {
            CellState::Restarts { why } => assert!(why.contains("records.jsonl"), "{why}"),
            s => panic!("the edited cell's status is {s:?}"),
        }
    });
    let unmounted = std::process::Command::new("umount")
        .arg(&ro)
        .status()
        .unwrap();
    result.unwrap_or_else(|p| std::panic::resume_unwind(p));
    assert!(unmounted.success());
}
