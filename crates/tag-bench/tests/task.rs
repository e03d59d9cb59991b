//! Cells run one by one by id, as a cluster's array tasks run them ([`tag_bench::task::run_task`]), collected
//! into tables ([`tag_bench::reproduce::collect_locked`]): the same numbers as a local run, bit for bit; a stopped
//! task resumes; the locks keep a local run and tasks apart; the status says where each cell stands.
//! (`xtask/tests/slurm.rs` does the same through a real Slurm.)

use std::path::{Path, PathBuf};
use std::time::Duration;

use tag_bench::plan::{Plan, ReproduceOptions};
use tag_bench::reproduce::{collect_locked, reproduce};
use tag_bench::slurm::{CellState, status};
use tag_bench::task::{TaskOptions, TaskOutcome, run_task};
use tag_bench::task_record::{TaskRecord, TaskState};
use tag_bench::{CellStatus, ResultsLock};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The sparse-reach smoke grid (Tables I–III): seconds in a debug build.
fn opts(out: &Path) -> ReproduceOptions {
    ReproduceOptions {
        jobs: 2,
        ..ReproduceOptions::new(root(), out, &[1, 2, 3], "smoke")
    }
}

fn task(out: &Path) -> TaskOptions {
    TaskOptions {
        reproduce: opts(out),
        git_commit: tag_bench::provenance::git_commit(&root()),
        stop: Default::default(),
        job: None,
        log: None,
        lock_wait: Duration::ZERO,
    }
}

fn fresh(name: &str) -> PathBuf {
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out).unwrap();
    out
}

/// Removes every `wall_time_s` (how long a cell took: the one thing two runs of it may differ in).
fn strip_wall_times(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(m) => {
            m.remove("wall_time_s");
            m.values_mut().for_each(strip_wall_times);
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(strip_wall_times),
        _ => {}
    }
}

/// A cell's records without their wall times (the one thing two runs of a cell may differ in).
fn records_without_time(out: &Path, id: &str) -> String {
    let text =
        std::fs::read_to_string(tag_bench::cell::cell_dir(out, id).join("records.jsonl")).unwrap();
    text.lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            strip_wall_times(&mut v);
            v.to_string()
        })
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn cells_run_one_by_one_as_tasks_give_a_local_runs_tables_bit_for_bit() {
    let (local, tasks) = (fresh("task-local"), fresh("task-tasks"));
    let rep = reproduce(&opts(&local)).unwrap();
    let cells = Plan::load(&opts(&tasks)).unwrap().cells();
    assert!(cells.len() >= 10, "{} cells", cells.len());
    assert!(
        status(&tasks, &cells, None)
            .unwrap()
            .iter()
            .all(|s| *s == CellState::NotStarted)
    );
    // In reverse order, one at a time, as an array's tasks might come.
    for c in cells.iter().rev() {
        match run_task(&task(&tasks), &c.id).unwrap() {
            TaskOutcome::Ran(_) => {}
            other => panic!("{}: {other:?}", c.label()),
        }
        let r = TaskRecord::load(&tasks, &c.id).unwrap().unwrap();
        assert_eq!((r.state, r.label), (TaskState::Finished, c.label()));
    }
    // A task of a finished cell runs nothing.
    assert!(matches!(
        run_task(&task(&tasks), &cells[0].id).unwrap(),
        TaskOutcome::AlreadyFinished(_)
    ));
    let collected = {
        let lock = ResultsLock::acquire(&tasks).unwrap();
        collect_locked(&opts(&tasks), &lock).unwrap()
    };
    assert!(
        collected
            .outcomes
            .iter()
            .all(|o| matches!(o.status, CellStatus::Cached(_)))
    );
    for f in ["table-1.md", "table-2.md", "table-3.md"] {
        let read = |d: &Path| std::fs::read_to_string(d.join(f)).unwrap();
        assert!(read(&local) == read(&tasks), "{f} differs");
    }
    let results = |d: &Path| {
        let mut v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join("results.json")).unwrap())
                .unwrap();
        strip_wall_times(&mut v);
        v
    };
    assert!(
        results(&local) == results(&tasks),
        "results.json differs beyond wall times"
    );
    for o in &rep.outcomes {
        assert!(
            records_without_time(&local, &o.cell.id) == records_without_time(&tasks, &o.cell.id),
            "{}: records differ",
            o.cell.label()
        );
    }
    assert!(
        status(&tasks, &cells, None)
            .unwrap()
            .iter()
            .all(|s| *s == CellState::Finished)
    );
}

#[test]
fn a_stopped_task_checkpoints_and_the_next_one_resumes_it_to_the_same_records() {
    let (local, tasks) = (fresh("task-stop-local"), fresh("task-stop-tasks"));
    reproduce(&opts(&local)).unwrap();
    let cells = Plan::load(&opts(&tasks)).unwrap().cells();
    let cell = cells
        .iter()
        .find(|c| c.config.algorithm.id() == "tag-sac")
        .unwrap();
    assert!(cell.config.train.epochs >= 2);
    // SIGTERM before the first epoch ends: the cell stops after it, checkpointed.
    let t = task(&tasks);
    t.stop.raise();
    assert_eq!(
        run_task(&t, &cell.id).unwrap(),
        TaskOutcome::Stopped { epochs_done: 1 }
    );
    let states = status(&tasks, std::slice::from_ref(cell), None).unwrap();
    assert!(
        matches!(&states[0], CellState::Stopped { message } if message.contains("after 1 epochs")),
        "{states:?}"
    );
    assert_eq!(
        tag_agents::checkpoint_epochs(
            &tag_bench::cell::cell_dir(&tasks, &cell.id).join("checkpoint")
        )
        .unwrap(),
        Some(1)
    );
    assert!(matches!(
        run_task(&task(&tasks), &cell.id).unwrap(),
        TaskOutcome::Ran(_)
    ));
    assert!(records_without_time(&local, &cell.id) == records_without_time(&tasks, &cell.id));
}

#[test]
fn a_local_run_and_tasks_keep_out_of_each_others_results_directory() {
    let out = fresh("task-locks");
    let cells = Plan::load(&opts(&out)).unwrap().cells();
    let id = &cells[0].id;
    {
        let _local = ResultsLock::acquire(&out).unwrap();
        let e = run_task(&task(&out), id).unwrap_err().to_string();
        assert!(e.contains("a local run"), "{e}");
    }
    {
        let _task = ResultsLock::acquire_shared(&out, Duration::ZERO).unwrap();
        // Tasks share the directory …
        let _other = ResultsLock::acquire_shared(&out, Duration::ZERO).unwrap();
        // … a local run does not, and says who may hold it.
        let e = ResultsLock::acquire(&out).unwrap_err().to_string();
        assert!(e.contains("cluster tasks"), "{e}");
    }
    {
        let _cell = tag_bench::lock::CellLock::acquire(&out, id).unwrap();
        assert!(tag_bench::lock::CellLock::is_held(&out, id).unwrap());
        let e = run_task(&task(&out), id).unwrap_err().to_string();
        assert!(
            e.contains(&format!("another task running cell {id}")),
            "{e}"
        );
        let states = status(&out, &cells[..1], None).unwrap();
        assert!(matches!(states[0], CellState::Running { .. }), "{states:?}");
    }
    assert!(!tag_bench::lock::CellLock::is_held(&out, id).unwrap());
}

#[test]
fn a_task_refuses_a_cell_not_in_the_grid_and_a_directory_it_cannot_write() {
    let out = fresh("task-refused");
    let e = run_task(&task(&out), "0123456789abcdef")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("not in the grid") && e.contains("submit the grid again"),
        "{e}"
    );
    let r = TaskRecord::load(&out, "0123456789abcdef").unwrap().unwrap();
    assert_eq!(r.state, TaskState::Failed);
    assert!(r.message.contains("not in the grid"));
    // A path below a file can never be a directory, whoever runs the test (root writes anywhere else).
    let file = out.join("a-file");
    std::fs::write(&file, b"").unwrap();
    let e = run_task(&task(&file.join("results")), "0123456789abcdef")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("not writable from this task") && e.contains("filesystem"),
        "{e}"
    );
}

#[test]
fn collecting_an_unfinished_grid_marks_its_cells_not_finished() {
    let out = fresh("task-collect-partial");
    let cells = Plan::load(&opts(&out)).unwrap().cells();
    run_task(&task(&out), &cells[0].id).unwrap();
    let lock = ResultsLock::acquire(&out).unwrap();
    let rep = collect_locked(&opts(&out), &lock).unwrap();
    let unfinished = rep
        .outcomes
        .iter()
        .filter(|o| matches!(o.status, CellStatus::Unfinished(_)))
        .count();
    assert_eq!(unfinished, cells.len() - 1);
    let readme = std::fs::read_to_string(out.join("README.md")).unwrap();
    assert!(readme.contains("not finished"), "{readme}");
}
