//! Results you can trust: a cell is reused only when nothing that determines it changed and its files check
//! out; one writer per results directory; bad inputs fail before any cell runs, naming the file and field.
//!
//! Each test works on its own copy of `data/` (a temporary workspace root), so it may doctor any input.

mod common;
use common::copy_dir;

use std::path::{Path, PathBuf};

use tag_bench::cell::cell_dir;
use tag_bench::plan::ReproduceOptions;
use tag_bench::reproduce::reproduce;
use tag_bench::{BenchError, CellStatus, ResultsLock};

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A fresh temporary root with a copy of the workspace's `data/`, and an empty results directory in it.
fn sandbox(name: &str) -> (PathBuf, PathBuf) {
    let root = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("trust")
        .join(name);
    let _ = std::fs::remove_dir_all(&root);
    copy_dir(&workspace().join("data"), &root.join("data"));
    let out = root.join("results");
    (root, out)
}

fn opts(root: &Path, out: &Path, tables: &[u32]) -> ReproduceOptions {
    ReproduceOptions {
        jobs: 2,
        ..ReproduceOptions::new(root, out, tables, "smoke")
    }
}

fn edit(path: &Path, f: impl FnOnce(String) -> String) {
    let text = std::fs::read_to_string(path).unwrap();
    let new = f(text.clone());
    assert_ne!(new, text, "the edit of {} changed nothing", path.display());
    std::fs::write(path, new).unwrap();
}

/// The error of a run that must fail before any cell runs: no cell directory may exist afterwards.
fn fails_before_any_cell(root: &Path, out: &Path, tables: &[u32]) -> String {
    let e = reproduce(&opts(root, out, tables)).unwrap_err().to_string();
    assert!(
        !out.join("cells").exists(),
        "cells ran before the error: {e}"
    );
    e
}

fn ran(rep: &tag_bench::render::ReproduceReport) -> Vec<String> {
    rep.outcomes
        .iter()
        .filter(|o| matches!(o.status, CellStatus::Ran(_)))
        .map(|o| o.cell.config.algorithm.id())
        .collect()
}

#[test]
fn changed_demonstrations_rerun_the_teacher_cells_and_only_them() {
    let (root, out) = sandbox("demos");
    let first = reproduce(&opts(&root, &out, &[3])).unwrap();
    let teacher_cells = ["gp", "tag-sac", "tae-sac"];
    for a in teacher_cells.iter().chain(&["sac"]) {
        assert!(ran(&first).contains(&a.to_string()), "{a} did not run");
    }
    // Same name, other content: move the first recorded action a little.
    let demos = root.join("data/demos/sparse-reach-L10.jsonl");
    edit(&demos, |t| {
        let i = t.find("\"action\":[").unwrap() + "\"action\":[".len();
        format!(
            "{}0.123456{}",
            &t[..i],
            &t[i..].trim_start_matches(|c: char| c != ',')
        )
    });
    let second = reproduce(&opts(&root, &out, &[3])).unwrap();
    let mut again = ran(&second);
    again.sort();
    let mut want: Vec<String> = teacher_cells.iter().map(|s| s.to_string()).collect();
    want.sort();
    assert_eq!(again, want, "exactly the cells with a teacher rerun");
    // New content, new ids: the old cells stay on disk under their ids, the tables use the new ones.
    let ids = |r: &tag_bench::render::ReproduceReport, a: &str| {
        r.outcomes
            .iter()
            .find(|o| o.cell.config.algorithm.id() == a)
            .unwrap()
            .cell
            .id
            .clone()
    };
    assert_ne!(ids(&first, "tag-sac"), ids(&second, "tag-sac"));
    assert_eq!(ids(&first, "sac"), ids(&second, "sac"));
}

#[test]
fn doctored_or_damaged_cell_files_are_rerun_with_the_reason() {
    let (root, out) = sandbox("doctored");
    let first = reproduce(&opts(&root, &out, &[3])).unwrap();
    let id_of = |a: &str| {
        first
            .outcomes
            .iter()
            .find(|o| o.cell.config.algorithm.id() == a)
            .unwrap()
            .cell
            .id
            .clone()
    };
    let dir = |a: &str| cell_dir(&out, &id_of(a));
    // An edited final return.
    edit(&dir("sac").join("summary.json"), |t| {
        let mut v: serde_json::Value = serde_json::from_str(&t).unwrap();
        v["final_return"] = serde_json::json!(99.5);
        serde_json::to_string_pretty(&v).unwrap()
    });
    // Records cut to fewer epochs (the last line dropped; the summary untouched).
    edit(&dir("tag-sac").join("records.jsonl"), |t| {
        let mut lines: Vec<&str> = t.lines().collect();
        lines.pop();
        lines.join("\n") + "\n"
    });
    // Garbage in records.csv.
    edit(&dir("tae-sac").join("records.csv"), |t| {
        t + "garbage,line\n"
    });
    // A deleted records.jsonl.
    std::fs::remove_file(dir("gp").join("records.jsonl")).unwrap();
    let second = reproduce(&opts(&root, &out, &[3])).unwrap();
    let reason = |a: &str| {
        second
            .outcomes
            .iter()
            .find(|o| o.cell.config.algorithm.id() == a)
            .and_then(|o| {
                assert!(matches!(o.status, CellStatus::Ran(_)), "{a} was reused");
                o.rerun_because.clone()
            })
            .unwrap_or_else(|| panic!("{a}: no reason given"))
    };
    assert!(reason("sac").contains("final return"), "{}", reason("sac"));
    assert!(
        reason("tag-sac").contains("epoch records"),
        "{}",
        reason("tag-sac")
    );
    assert!(
        reason("tae-sac").contains("records.csv"),
        "{}",
        reason("tae-sac")
    );
    assert!(reason("gp").contains("records.jsonl"), "{}", reason("gp"));
    // The reruns left trustworthy files: a third run reuses everything.
    let third = reproduce(&opts(&root, &out, &[3])).unwrap();
    assert!(ran(&third).is_empty(), "{:?}", ran(&third));
    // A summary written by another version (an old schema) is rerun too.
    edit(&dir("sac").join("summary.json"), |t| {
        t.replacen("\"train\":", "\"network\": null, \"train\":", 1)
    });
    let fourth = reproduce(&opts(&root, &out, &[3])).unwrap();
    assert_eq!(ran(&fourth), vec!["sac".to_string()]);
}

#[test]
fn a_second_run_into_the_same_directory_fails_at_once_naming_the_holder() {
    let (root, out) = sandbox("lock");
    let held = ResultsLock::acquire(&out).unwrap();
    let t = std::time::Instant::now();
    let e = reproduce(&opts(&root, &out, &[3])).unwrap_err();
    assert!(t.elapsed().as_secs_f64() < 5.0, "it waited");
    assert!(matches!(e, BenchError::Locked { .. }), "{e}");
    let msg = e.to_string();
    assert!(
        msg.contains(&format!("process {}", std::process::id())) && msg.contains("host"),
        "{msg}"
    );
    assert!(!out.join("cells").exists());
    drop(held);
    // Released: the next run goes ahead. A lock file left by a killed run (its process gone, so its lock
    // gone) is stale and taken over, whatever it says.
    std::fs::write(
        out.join(tag_bench::lock::LOCK_FILE),
        r#"{"pid":999999,"host":"elsewhere","since_unix_s":1}"#,
    )
    .unwrap();
    reproduce(&opts(&root, &out, &[3])).unwrap();
}

#[test]
fn a_paper_file_whose_table_field_differs_from_its_name_is_an_error() {
    let (root, out) = sandbox("paper-table");
    edit(&root.join("data/paper/table-3.toml"), |t| {
        t.replacen("table = 3", "table = 1", 1)
    });
    let e = fails_before_any_cell(&root, &out, &[1, 2, 3]);
    assert!(e.contains("table-3.toml") && e.contains("table = 1"), "{e}");
}

#[test]
fn a_nan_in_a_paper_file_is_an_error_naming_the_field() {
    let (root, out) = sandbox("paper-nan");
    edit(&root.join("data/paper/table-2.toml"), |t| {
        let i = t.find("mean = [").unwrap() + "mean = [".len();
        format!("{}nan, {}", &t[..i], &t[i..])
    });
    let e = fails_before_any_cell(&root, &out, &[1, 2, 3]);
    assert!(
        e.contains("table-2.toml") && e.contains("rows[0].mean[0] = NaN"),
        "{e}"
    );
}

#[test]
fn a_missing_spec_is_an_error() {
    let (root, out) = sandbox("no-spec");
    std::fs::remove_file(root.join("data/experiments/table-2.toml")).unwrap();
    let e = fails_before_any_cell(&root, &out, &[1, 2, 3]);
    assert!(e.contains("table-2.toml"), "{e}");
}

#[test]
fn bad_tag_parameters_are_errors_naming_the_field() {
    for (name, from, to, field) in [
        ("t-r", "t_r = 80.0", "t_r = -1.0", "tag.t_r"),
        ("t-r-huge", "t_r = 80.0", "t_r = -1e9", "tag.t_r"),
        (
            "shaping",
            "shaping_c = 1.0",
            "shaping_c = nan",
            "tag.shaping_c",
        ),
        ("lr", "lr = 1e-3", "lr = inf", "network.lr"),
        // Finite, yet no loss stays finite: refused at load, not after a cell's first update.
        (
            "shaping-huge",
            "shaping_c = 1.0",
            "shaping_c = 1e308",
            "tag.shaping_c = 1e308: the eq. 24",
        ),
        // A huge number is printed as written, not as its 309 digits.
        (
            "t-gp-negative",
            "t_gp = 0.04",
            "t_gp = -1e308",
            "tag.t_gp = -1e308: must be > 0",
        ),
        ("lr-huge", "lr = 1e-3", "lr = 1e6", "network: lr = 1000000"),
        // Below the spacing of f64 at the action bound 1: eq. 15's box would hold one number.
        ("delta-ulp", "delta = 0.1", "delta = 1e-17", "tag.delta"),
        // Numbers that would wrap, abort on allocation or run for ever: refused with their bound.
        (
            "steps-factor",
            "steps_per_epoch_factor = 1",
            "steps_per_epoch_factor = 4611686018427387905",
            "steps_per_epoch_factor = 4611686018427387905: at most 10000",
        ),
        (
            "eval-episodes",
            "eval_episodes = 2",
            "eval_episodes = 1000000000000",
            "eval_episodes = 1000000000000: at most 10000",
        ),
        (
            "hidden-width",
            "hidden = [64, 64]",
            "hidden = [100000000, 64]",
            "hidden width 100000000: at most 65536",
        ),
        (
            "learner",
            "warmup_steps = 200\n\n[learners.ddpg]",
            "warmup_steps = 200\ntau = nan\n\n[learners.ddpg]",
            "learners.sac.tau",
        ),
        (
            "updates-per-step",
            "warmup_steps = 200\n\n[learners.ddpg]",
            "warmup_steps = 200\nupdates_per_step = 1000000000\n\n[learners.ddpg]",
            "updates_per_step",
        ),
        (
            "gp-restarts",
            "demos = \"data/demos/{env}-L{size}.jsonl\"\n",
            "demos = \"data/demos/{env}-L{size}.jsonl\"\n\n[tag.gp.fit]\nn_restarts = 1000000000000\n",
            "tag.gp.fit: invalid hyperparameter `n_restarts`",
        ),
    ] {
        let (root, out) = sandbox(name);
        edit(&root.join("data/experiments/table-1.toml"), |t| {
            t.replacen(from, to, 1)
        });
        let e = fails_before_any_cell(&root, &out, &[1]);
        assert!(
            e.contains("table-1.toml") && e.contains(field),
            "{name}: {e}"
        );
    }
}

/// A learner's own learning rate out of range, and a demonstration value no GP fit can span, fail when the grid
/// expands, naming the field or the line.
#[test]
fn out_of_range_learner_fields_and_demonstrations_fail_before_any_cell() {
    let (root, out) = sandbox("learner-lr");
    edit(&root.join("data/experiments/table-1.toml"), |t| {
        t.replacen("[learners.ddpg]", "[learners.ddpg]\nlr = 1e6", 1)
    });
    let e = fails_before_any_cell(&root, &out, &[1]);
    assert!(
        e.contains("table-1.toml") && e.contains("DDPG") && e.contains("lr = 1000000"),
        "{e}"
    );

    let (root, out) = sandbox("demo-huge");
    edit(&root.join("data/demos/sparse-reach-L10.jsonl"), |t| {
        t.replacen("\"state\":[0.5085401734127671,", "\"state\":[1e308,", 1)
    });
    let e = fails_before_any_cell(&root, &out, &[1]);
    assert!(
        e.contains("sparse-reach-L10.jsonl") && e.contains("state component 0 is 1e308"),
        "{e}"
    );
}

/// Demonstrations with more pairs than an exact GP takes fail when the grid expands, naming the file and the
/// local GP, not when a cell's fit runs out of memory.
#[test]
fn more_pairs_than_an_exact_gp_takes_fail_before_any_cell() {
    let (root, out) = sandbox("demo-many-pairs");
    edit(&root.join("data/demos/sparse-reach-L10.jsonl"), |t| {
        // The file's episodes repeated, renumbered, until there are more pairs than MAX_EXACT_POINTS.
        let mut lines = t.lines();
        let header = lines.next().unwrap().to_string();
        let body: Vec<serde_json::Value> =
            lines.map(|l| serde_json::from_str(l).unwrap()).collect();
        let episodes = 1 + body
            .iter()
            .map(|v| v["episode"].as_u64().unwrap())
            .max()
            .unwrap();
        let pairs = body.iter().filter(|v| v["kind"] == "pair").count();
        let copies = tag_gp::MAX_EXACT_POINTS / pairs + 1;
        let mut text = header + "\n";
        for k in 0..copies as u64 {
            for v in &body {
                let mut v = v.clone();
                v["episode"] = (v["episode"].as_u64().unwrap() + k * episodes).into();
                text.push_str(&serde_json::to_string(&v).unwrap());
                text.push('\n');
            }
        }
        text
    });
    let e = fails_before_any_cell(&root, &out, &[1]);
    assert!(
        e.contains("sparse-reach-L10.jsonl")
            && e.contains("at most 4096")
            && e.contains("local GP"),
        "{e}"
    );
}

#[test]
fn a_gp_config_in_the_spec_reaches_the_cells_and_their_ids() {
    let (root, out) = sandbox("gp-config");
    let plain = tag_bench::plan::Plan::load(&opts(&root, &out, &[3])).unwrap();
    edit(&root.join("data/experiments/table-3.toml"), |t| {
        t.replacen(
            "[network]",
            "[tag.gp.kernel]\nlength_scale = 0.5\n\n[network]",
            1,
        )
    });
    let tuned = tag_bench::plan::Plan::load(&opts(&root, &out, &[3])).unwrap();
    let cells = |p: &tag_bench::plan::Plan| p.tables[0].cells.clone();
    for (a, b) in cells(&plain).iter().zip(cells(&tuned).iter()) {
        let gp = |c: &tag_bench::cell_config::Cell| {
            c.config
                .teacher
                .as_ref()
                .and_then(|t| t.gp.as_ref())
                .map(|g| g.kernel.length_scale)
        };
        match gp(b) {
            Some(l) => {
                assert_eq!(l, 0.5);
                assert_ne!(a.id, b.id, "{}", b.label());
            }
            None => assert_eq!(a.id, b.id, "{}", b.label()),
        }
    }
}

#[test]
fn absurd_seed_counts_fail_at_once() {
    let (root, out) = sandbox("seeds");
    let t = std::time::Instant::now();
    let e = reproduce(&ReproduceOptions {
        seeds: Some(1_000_000),
        ..opts(&root, &out, &[1, 2, 3])
    })
    .unwrap_err()
    .to_string();
    assert!(t.elapsed().as_secs_f64() < 5.0);
    assert!(e.contains("--seeds") && e.contains("1000000"), "{e}");
    assert!(!out.join("cells").exists());
    // Under the seed bound but over the grid bound (Table I at the paper preset: 8 × 5 × 1000 cells).
    let e = reproduce(&ReproduceOptions {
        seeds: Some(1000),
        preset: "paper".into(),
        ..opts(&root, &out, &[1, 2, 3])
    })
    .unwrap_err()
    .to_string();
    assert!(e.contains("cells"), "{e}");
}

#[test]
fn every_committed_run_is_reusable_under_todays_grid() {
    // docs/results/ holds runs with provenance; each of their cells must still be a cell of the grid that made
    // it, and pass the reuse check (a change to the id scheme must migrate them: `cargo xtask
    // migrate-results`). Cells the grid has gained since (new methods) may be missing.
    let root = workspace();
    for (dir, preset, seeds, env, reading) in [
        ("ci", "ci", None, None, None),
        ("quick", "quick", None, None, None),
        ("standard", "standard", None, None, None),
        (
            "quick-sparse-reach-fixed",
            "quick",
            None,
            Some("sparse-reach-fixed"),
            None,
        ),
        ("paper", "paper", Some(5), None, None),
        (
            "quick-guidelines",
            "quick",
            Some(2),
            None,
            Some("guidelines"),
        ),
    ] {
        let out = root.join("docs/results").join(dir);
        let plan = tag_bench::plan::Plan::load(&ReproduceOptions {
            seeds,
            env: env.map(str::to_string),
            reading: reading.map(str::to_string),
            preset: preset.into(),
            ..opts(&root, &out, &[1, 2, 3, 4])
        })
        .unwrap();
        let grid: std::collections::BTreeMap<&str, &tag_bench::cell_config::Cell> = plan
            .tables
            .iter()
            .flat_map(|t| &t.cells)
            .map(|c| (c.id.as_str(), c))
            .collect();
        let mut n = 0;
        for e in std::fs::read_dir(out.join("cells")).unwrap() {
            let id = e.unwrap().file_name().to_string_lossy().into_owned();
            let c = grid
                .get(id.as_str())
                .unwrap_or_else(|| panic!("{dir}: cell {id} is not in today's grid"));
            match tag_bench::cell::cached(&out, c) {
                tag_bench::Cached::Finished(_) => n += 1,
                other => panic!("{dir}: {} ({id}) is not reusable: {other:?}", c.label()),
            }
        }
        assert!(n > 0, "{dir}: no cells");
    }
}

/// A grid the estimate puts out of reach is refused before anything runs unless asked for: a cell beyond the
/// machine's memory (networks at the width and depth limits), or cells beyond the unasked core-hours.
#[test]
fn an_unaffordable_grid_is_refused_with_its_estimate_unless_asked() {
    use tag_bench::estimate::{MAX_CORE_HOURS_UNASKED, check_affordable, dry_run};
    let (root, out) = sandbox("unaffordable");
    let machine = Some(24_000_000_000u64);
    let plain = dry_run(&opts(&root, &out, &[1])).unwrap();
    check_affordable(&plain, machine, false).unwrap();

    edit(&root.join("data/experiments/table-1.toml"), |t| {
        t.replacen(
            "network = { hidden = [8, 8], lr = 1e-3, gamma = 0.99 }",
            "network = { hidden = [65536, 65536, 65536, 65536], lr = 1e-3, gamma = 0.99 }",
            1,
        )
    });
    let wide = dry_run(&opts(&root, &out, &[1])).unwrap();
    let e = check_affordable(&wide, machine, false)
        .unwrap_err()
        .to_string();
    assert!(e.contains("GB by its config") && e.contains("--yes"), "{e}");
    check_affordable(&wide, machine, true).unwrap();

    let (root, out) = sandbox("unaffordable-epochs");
    // The time estimate comes from committed cells' wall times: the ci run's summaries give them.
    let cells = workspace().join("docs/results/ci/cells");
    for e in std::fs::read_dir(&cells).unwrap() {
        let id = e.unwrap().file_name();
        let to = root.join("docs/results/ci/cells").join(&id);
        std::fs::create_dir_all(&to).unwrap();
        std::fs::copy(
            cells.join(&id).join("summary.json"),
            to.join("summary.json"),
        )
        .unwrap();
    }
    let long = dry_run(&ReproduceOptions {
        epochs: Some(100_000),
        seeds: Some(1000),
        ..opts(&root, &out, &[1])
    })
    .unwrap();
    assert!(long.core_hours_to_run() > MAX_CORE_HOURS_UNASKED);
    let e = check_affordable(&long, machine, false)
        .unwrap_err()
        .to_string();
    assert!(e.contains("core-hours") && e.contains("--yes"), "{e}");
    assert!(
        !out.exists(),
        "the estimate wrote into the results directory"
    );
}
