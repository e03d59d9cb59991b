//! The smoke preset end to end: every table, figures, README, files that parse; a rerun runs no finished cell;
//! `--check` passes on its own run and fails on a doctored expected file.

mod common;
use common::copy_dir;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use tag_agents::CSV_HEADER;
use tag_bench::cell::{CellSummary, cell_dir, load_records};
use tag_bench::check::{Expected, StaleBands, check};
use tag_bench::plan::ReproduceOptions;
use tag_bench::render::ReproduceReport;
use tag_bench::report::load_results;
use tag_bench::reproduce::reproduce;
use tag_bench::{CellStatus, ClaimOutcome};

fn opts(out: &Path) -> ReproduceOptions {
    ReproduceOptions {
        jobs: 2,
        ..ReproduceOptions::new(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../.."),
            out,
            &[1, 2, 3, 4],
            "smoke",
        )
    }
}

fn fresh(name: &str) -> PathBuf {
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&out);
    out
}

/// One smoke run shared by the tests of this file.
fn smoke() -> &'static (PathBuf, ReproduceReport) {
    static RUN: OnceLock<(PathBuf, ReproduceReport)> = OnceLock::new();
    RUN.get_or_init(|| {
        let out = fresh("smoke-shared");
        let t = std::time::Instant::now();
        let rep = reproduce(&opts(&out)).unwrap();
        println!("smoke run: {:.1} s", t.elapsed().as_secs_f64());
        (out, rep)
    })
}

#[test]
fn smoke_end_to_end_writes_tables_figures_and_parseable_records() {
    let (out, rep) = smoke();
    let failed: Vec<String> = rep
        .outcomes
        .iter()
        .filter_map(|o| match &o.status {
            CellStatus::Failed(e) => Some(format!("{}: {e}", o.cell.label())),
            _ => None,
        })
        .collect();
    assert!(failed.is_empty(), "{failed:?}");
    // Every available method of the smoke grids ran: the four learners, their TAG forms, TAE-SAC, GP.
    let ran: Vec<tag_bench::Method> = rep
        .outcomes
        .iter()
        .filter(|o| matches!(o.status, CellStatus::Ran(_)))
        .map(|o| o.cell.config.algorithm)
        .collect();
    for a in [
        "vpg", "tag-vpg", "ppo", "tag-ppo", "sac", "tag-sac", "ddpg", "tag-ddpg", "tae-sac", "gp",
        "sacfd", "gail-sac", "vail-sac",
    ] {
        assert!(ran.iter().any(|m| m.id() == a), "{a} did not run: {ran:?}");
    }
    // The learning-from-demonstration baselines learn from the same demonstrations as TAG, by content.
    let sacfd = rep
        .outcomes
        .iter()
        .find(|o| o.cell.config.algorithm.id() == "sacfd")
        .unwrap();
    let tag = rep
        .outcomes
        .iter()
        .find(|o| o.cell.config.algorithm.id() == "tag-sac")
        .unwrap();
    let d = sacfd.cell.config.demos.as_ref().unwrap();
    let t = tag.cell.config.teacher.as_ref().unwrap();
    assert_eq!((&d.path, &d.sha256), (&t.demos, &t.demos_sha256));
    assert!(tag.cell.config.demos.is_none() && sacfd.cell.config.teacher.is_none());
    for t in 1..=4 {
        let md = std::fs::read_to_string(out.join(format!("table-{t}.md"))).unwrap();
        assert!(md.contains("|---|"), "table {t}");
        assert!(md.contains("claims"), "table {t}");
    }
    let t1 = std::fs::read_to_string(out.join("table-1.md")).unwrap();
    assert!(
        t1.contains("| SR-S10 |") && t1.contains("(93.10 ± 16.12)"),
        "{t1}"
    );
    assert!(t1.contains("TAG-SAC > SAC at L = 10 —"));
    // Whether the teacher acted is on the page: per TAG column, the guided ratio and the confident share of
    // the asked states, both from the cell's records (a TAG cell asks its teacher on about β of its steps).
    let acted = t1
        .split("## Did the teacher act?")
        .nth(1)
        .unwrap_or_else(|| panic!("no engagement section: {t1}"));
    assert!(
        acted.contains("| TAG-VPG |") || acted.contains(" TAG-VPG |"),
        "{acted}"
    );
    let tag_sac = tag.status.summary().unwrap();
    let share = tag_sac
        .outcome
        .confident_share
        .expect("TAG-SAC counted its asked steps");
    assert!((0.0..=1.0).contains(&share));
    assert!(
        tag_sac.outcome.guided_ratio <= share + 1e-12,
        "guided ≤ asked ⇒ ratio ≤ share"
    );
    assert!(
        sacfd
            .status
            .summary()
            .unwrap()
            .outcome
            .confident_share
            .is_none()
    );
    // Table IV runs on delayed MuJoCo: with the `mujoco` feature its smoke cells run, without it they are
    // reported as not run, saying what to do.
    let t4 = std::fs::read_to_string(out.join("table-4.md")).unwrap();
    if cfg!(feature = "mujoco") {
        assert!(t4.contains("| Delayed-Hopper | **"), "{t4}");
        for a in ["sac", "sacfd", "gail-sac", "vail-sac", "tag-sac"] {
            assert!(
                rep.outcomes
                    .iter()
                    .any(|o| o.cell.config.env == "delayed-hopper"
                        && o.cell.config.algorithm.id() == a
                        && matches!(o.status, CellStatus::Ran(_))),
                "{a} on delayed-hopper did not run"
            );
        }
    } else {
        assert!(t4.contains("this build has no MuJoCo"), "{t4}");
    }
    for f in ["fig-5.png", "fig-6.png", "fig-7.png"] {
        let bytes = std::fs::read(out.join(f)).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{f}");
        assert!(bytes.len() > 10_000, "{f} is suspiciously small");
    }
    let readme = std::fs::read_to_string(out.join("README.md")).unwrap();
    for link in [
        "table-1.md",
        "table-4.md",
        "fig-5.png",
        "fig-6.png",
        "fig-7.png",
        "records.csv",
    ] {
        assert!(readme.contains(link), "README lacks {link}");
    }
    let results = load_results(out).unwrap();
    assert_eq!(results.tables.len(), 4);
    for o in &rep.outcomes {
        let Some(s) = o.status.summary() else {
            continue;
        };
        let dir = cell_dir(out, &o.cell.id);
        let summary: CellSummary =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(&summary, s);
        assert_eq!(summary.id, o.cell.id);
        assert!(summary.outcome.final_return.is_finite());
        let csv = std::fs::read_to_string(dir.join("records.csv")).unwrap();
        let mut lines = csv.lines();
        assert_eq!(lines.next(), Some(CSV_HEADER));
        let rows: Vec<Vec<f64>> = lines
            .map(|l| l.split(',').map(|x| x.parse::<f64>().unwrap()).collect())
            .collect();
        assert_eq!(rows.len(), o.cell.config.expected_records());
        assert!(
            rows.iter()
                .all(|r| r.len() == CSV_HEADER.split(',').count())
        );
        let recs = load_records(out, &o.cell.id).unwrap();
        assert_eq!(recs.last().unwrap().eval_mean, summary.outcome.final_return);
    }
}

#[test]
fn a_rerun_runs_no_finished_cell_and_a_killed_cell_resumes() {
    let (shared, first) = smoke();
    // Copy the shared run so that this test may delete files.
    let out = fresh("smoke-resume");
    copy_dir(shared, &out);
    let again = reproduce(&opts(&out)).unwrap();
    assert!(
        again
            .outcomes
            .iter()
            .all(|o| !matches!(o.status, CellStatus::Ran(_))),
        "a rerun ran a finished cell"
    );
    let cached = again
        .outcomes
        .iter()
        .filter(|o| matches!(o.status, CellStatus::Cached(_)))
        .count();
    let ran_first = first
        .outcomes
        .iter()
        .filter(|o| matches!(o.status, CellStatus::Ran(_)))
        .count();
    assert_eq!(cached, ran_first);
    // A cell killed mid-run has records but no summary: only it runs again.
    let victim = first
        .outcomes
        .iter()
        .find(|o| o.cell.config.algorithm.id() == "tag-sac")
        .unwrap();
    std::fs::remove_file(cell_dir(&out, &victim.cell.id).join("summary.json")).unwrap();
    let third = reproduce(&opts(&out)).unwrap();
    let ran: Vec<&str> = third
        .outcomes
        .iter()
        .filter(|o| matches!(o.status, CellStatus::Ran(_)))
        .map(|o| o.cell.id.as_str())
        .collect();
    assert_eq!(ran, vec![victim.cell.id.as_str()]);
    // Same seed, same numbers (one-thread GP fit).
    let before = victim.status.summary().unwrap();
    let after = third
        .outcomes
        .iter()
        .find(|o| o.cell.id == victim.cell.id)
        .and_then(|o| o.status.summary())
        .unwrap();
    // (The records' digests differ: each epoch record holds its wall time.)
    assert_eq!(before.outcome.final_returns, after.outcome.final_returns);
    assert_eq!(before.outcome.guided_ratio, after.outcome.guided_ratio);
}

#[test]
fn check_passes_on_its_own_run_and_fails_on_a_doctored_expected_file() {
    let (out, _) = smoke();
    let results = load_results(out).unwrap();
    let expected = Expected::from_run(&results);
    assert!(!expected.cells.is_empty());
    assert!(check(&expected, &results).is_empty());
    // Round trip through TOML.
    let text = expected.to_toml().unwrap();
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("doctored");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("ci.toml"), &text).unwrap();
    let reloaded = Expected::load(&dir.join("ci.toml")).unwrap();
    assert_eq!(reloaded, expected);
    // Doctor a band: move it far above the value.
    let mut bad = expected.clone();
    bad.cells[0].lo += 1000.0;
    bad.cells[0].hi += 1000.0;
    let f = check(&bad, &results);
    assert_eq!(f.len(), 1, "{f:?}");
    assert!(
        f[0].contains(&bad.cells[0].algorithm.id()) && f[0].contains("left its band"),
        "{f:?}"
    );
    // The same band marked stale (its algorithm's numerics changed, not re-recorded on this kind of CPU): not
    // checked, and said so; a file written from a run has none.
    let mut stale = bad.clone();
    stale.stale.push(StaleBands {
        algorithms: vec![bad.cells[0].algorithm],
        since: "abc1234".into(),
        reason: "a test".into(),
    });
    assert!(check(&stale, &results).is_empty());
    let notes = stale.stale_notes();
    assert!(
        notes.len() == 1 && notes[0].contains(&bad.cells[0].algorithm.id()),
        "{notes:?}"
    );
    let text = stale.to_toml().unwrap();
    std::fs::write(dir.join("ci.toml"), &text).unwrap();
    assert_eq!(Expected::load(&dir.join("ci.toml")).unwrap(), stale);
    assert!(expected.stale.is_empty());
    // Doctor a claim: say that one that did not hold had held (by more than the noise, so it is enforced).
    let mut bad = expected.clone();
    let mut found = false;
    for t in &results.tables {
        for c in &t.claims {
            if matches!(c.ours, ClaimOutcome::Failed(_)) && !found {
                let e = bad
                    .claims
                    .iter_mut()
                    .find(|e| e.text == c.claim.text && e.table == t.table)
                    .unwrap();
                e.held = true;
                e.enforced = true;
                found = true;
            }
        }
    }
    if found {
        let f = check(&bad, &results);
        assert!(
            f.iter().any(|l| l.contains("held in the committed run")),
            "{f:?}"
        );
    }
    // A claim that held only inside the noise is reported in the run but not enforced by --check.
    let mut lenient = bad.clone();
    for c in &mut lenient.claims {
        c.enforced = false;
    }
    assert!(
        check(&lenient, &results)
            .iter()
            .all(|l| !l.contains("held in the committed run")),
    );
    // A missing cell is a failure too.
    let mut bad = expected.clone();
    bad.cells[0].row = "sparse-reach-999".into();
    assert!(
        check(&bad, &results)
            .iter()
            .any(|l| l.contains("no result"))
    );
}

#[test]
fn a_learner_field_the_config_lacks_is_an_error_naming_it_before_any_cell_runs() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let text = std::fs::read_to_string(root.join("data/experiments/table-1.toml")).unwrap();
    let dir = fresh("bad-learner-field");
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("table-1.toml");
    std::fs::write(
        &p,
        text.replace("[learners.sac]\n", "[learners.sac]\nbach_size = 32\n"),
    )
    .unwrap();
    let spec = tag_bench::ExperimentSpec::load(&p).unwrap();
    let e = tag_bench::expand(&spec, "smoke", &Default::default(), &root)
        .unwrap_err()
        .to_string();
    assert!(e.contains("bach_size") && e.contains("batch_size"), "{e}");
    // A cell whose config does not fit its method is an error that says so, not a number.
    let spec = tag_bench::ExperimentSpec::load_table(&root, 1).unwrap();
    let cells = tag_bench::expand(&spec, "smoke", &Default::default(), &root).unwrap();
    let sac = cells
        .iter()
        .find(|c| c.config.algorithm.id() == "sac")
        .unwrap();
    let mut cfg = sac.config.clone();
    cfg.algorithm = tag_bench::Method::parse("gail-sac").unwrap();
    let opts = tag_bench::runner::RunOptions {
        root: root.clone(),
        out: dir.clone(),
        jobs: 1,
        progress: false,
        git_commit: "test".into(),
        checkpoint_every_s: tag_bench::runner::DEFAULT_CHECKPOINT_EVERY_S,
        stop: Default::default(),
    };
    let e = tag_bench::runner::run_cell(
        &tag_bench::cell_config::Cell::new(cfg).unwrap(),
        &opts,
        &|_| {},
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("needs demonstrations"), "{e}");
}
