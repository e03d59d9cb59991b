//! `cargo xtask reproduce-table`'s refusals: combinations that would compare a run with the wrong bands, or
//! overwrite the committed bands, fail before any cell runs and leave every file as it was.

use std::path::{Path, PathBuf};
use std::process::Command;

fn xtask(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_xtask"))
        .args(args)
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.success(), text)
}

fn scratch(name: &str) -> PathBuf {
    let p = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("cli")
        .join(name);
    let _ = std::fs::remove_dir_all(&p);
    p
}

fn committed_bands() -> Vec<u8> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/expected/ci.toml");
    std::fs::read(p).unwrap()
}

/// Runs `args` (with `--out` a fresh directory) and returns the message; asserts it failed before any cell
/// ran and that the committed bands are untouched.
fn refused(name: &str, args: &[&str]) -> String {
    let out = scratch(name);
    let before = committed_bands();
    let t = std::time::Instant::now();
    let mut all = vec!["reproduce-table", "--out", out.to_str().unwrap()];
    all.extend_from_slice(args);
    let (ok, text) = xtask(&all);
    assert!(!ok, "{args:?} succeeded: {text}");
    assert!(
        t.elapsed().as_secs_f64() < 30.0,
        "{args:?} did not fail at once"
    );
    assert!(!out.join("cells").exists(), "{args:?} ran cells: {text}");
    assert_eq!(
        committed_bands(),
        before,
        "{args:?} changed data/expected/ci.toml"
    );
    text
}

#[test]
fn write_expected_with_overrides_is_refused_and_leaves_the_bands_unchanged() {
    for (name, extra) in [
        ("we-seeds", vec!["--seeds", "1"]),
        ("we-epochs", vec!["--epochs", "1"]),
        ("we-table", vec!["--table", "1"]),
        ("we-env", vec!["--env", "sparse-reach-fixed"]),
    ] {
        let mut args = vec!["--preset", "ci", "--write-expected"];
        args.extend(extra.iter().copied());
        let e = refused(name, &args);
        assert!(
            e.contains("--write-expected with") && e.contains("--expected FILE"),
            "{name}: {e}"
        );
    }
}

#[test]
fn check_with_overrides_or_without_its_file_is_refused_before_any_cell_runs() {
    let e = refused(
        "check-epochs",
        &["--preset", "ci", "--check", "--epochs", "1"],
    );
    assert!(e.contains("--check with --epochs 1"), "{e}");
    let e = refused(
        "check-missing",
        &[
            "--preset",
            "ci",
            "--check",
            "--expected",
            "/nonexistent/ci.toml",
        ],
    );
    assert!(e.contains("/nonexistent/ci.toml"), "{e}");
    // Bands of another preset.
    let ci = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/expected/ci.toml");
    let e = refused(
        "check-other-preset",
        &[
            "--preset",
            "smoke",
            "--check",
            "--expected",
            ci.to_str().unwrap(),
        ],
    );
    assert!(e.contains("preset `ci`") && e.contains("`smoke`"), "{e}");
    let e = refused(
        "check-and-write",
        &["--preset", "ci", "--check", "--write-expected"],
    );
    assert!(e.contains("always"), "{e}");
}

#[test]
fn an_absurd_seed_count_fails_at_once() {
    let e = refused("seeds", &["--preset", "quick", "--seeds", "1000000"]);
    assert!(e.contains("--seeds") && e.contains("1000000"), "{e}");
}

#[test]
fn write_expected_into_a_named_file_with_overrides_is_allowed() {
    let out = scratch("we-named");
    // Beside the results directory: inside it is refused (a run's files are not bands).
    let bands = scratch("we-named-bands");
    std::fs::create_dir_all(&bands).unwrap();
    let file = bands.join("bands.toml");
    let before = committed_bands();
    let (ok, text) = xtask(&[
        "reproduce-table",
        "--preset",
        "smoke",
        "--table",
        "3",
        "--out",
        out.to_str().unwrap(),
        "--write-expected",
        "--expected",
        file.to_str().unwrap(),
    ]);
    assert!(ok, "{text}");
    assert!(
        std::fs::read_to_string(&file)
            .unwrap()
            .contains("preset = \"smoke\"")
    );
    assert_eq!(committed_bands(), before);
    // And a later run checks against it.
    let (ok, text) = xtask(&[
        "reproduce-table",
        "--preset",
        "smoke",
        "--table",
        "3",
        "--out",
        out.to_str().unwrap(),
        "--check",
        "--expected",
        file.to_str().unwrap(),
    ]);
    assert!(ok && text.contains("0 ran"), "{text}");
}

/// Both committed bands files, as bytes.
fn both_bands() -> (Vec<u8>, Vec<u8>) {
    let d = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/expected");
    (
        std::fs::read(d.join("ci.toml")).unwrap(),
        std::fs::read(d.join("ci-avx2.toml")).unwrap(),
    )
}

/// No spelling of a committed bands file is written by a run with overrides, and a grid with no finished cell
/// neither writes bands nor passes a check.
#[test]
fn no_spelling_of_a_committed_bands_file_and_no_empty_grid_overwrites_it() {
    let before = both_bands();
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/expected");
    let own = data.join("ci.toml");
    let dotted = data.join("../expected/ci-avx2.toml");
    for (name, file) in [("clobber-own", &own), ("clobber-dotted", &dotted)] {
        let e = refused(
            name,
            &[
                "--preset",
                "ci",
                "--seeds",
                "1",
                "--write-expected",
                "--expected",
                file.to_str().unwrap(),
            ],
        );
        assert!(
            e.contains("committed bands") && e.contains("--expected FILE"),
            "{name}: {e}"
        );
    }
    // `--collect` of a directory that holds no cell: nothing to write bands from, nothing to check.
    let e = refused(
        "clobber-empty",
        &["--preset", "ci", "--collect", "--write-expected"],
    );
    // (A build without MuJoCo refuses first: Table IV's cells are not runnable in it.)
    assert!(
        e.contains("needs every cell of the grid finished (0 finished")
            || e.contains("this build cannot run"),
        "{e}"
    );
    let e = refused("check-empty", &["--preset", "ci", "--collect", "--check"]);
    assert!(e.contains("no cell of the grid is finished"), "{e}");
    assert_eq!(both_bands(), before, "a committed bands file changed");
}

/// A preset that does not exist (or names a path) and an epoch count no grid can hold are errors before a
/// results directory, its lock or its log is created.
#[test]
fn unknown_names_and_absurd_counts_fail_before_anything_is_created() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    for (preset, dir) in [
        ("nope", root.join("results/nope")),
        ("../tag-preset-probe", root.join("tag-preset-probe")),
    ] {
        assert!(!dir.exists(), "{} exists before the test", dir.display());
        let (ok, text) = xtask(&["reproduce-table", "--preset", preset]);
        assert!(!ok, "{text}");
        // Refused by the command line's list of presets, before the grid is expanded.
        assert!(
            text.contains(&format!("'{preset}'")) && text.contains("possible values"),
            "{text}"
        );
        assert!(!dir.exists(), "--preset {preset} created {}", dir.display());
    }
    let e = refused(
        "epochs-max",
        &["--preset", "smoke", "--epochs", "18446744073709551615"],
    );
    assert!(e.contains("give between 1 and 100000 epochs"), "{e}");
}

#[test]
fn help_lists_the_choices_and_hides_the_internal_subcommand() {
    let (ok, top) = xtask(&["--help"]);
    assert!(ok, "{top}");
    assert!(top.contains("reproduce-table"), "{top}");
    assert!(
        !top.contains("run-cell"),
        "the cluster tasks' subcommand is listed: {top}"
    );
    let (ok, help) = xtask(&["reproduce-table", "--help"]);
    assert!(ok, "{help}");
    for choice in [
        "smoke:",
        "ci:",
        "quick:",
        "paper:",
        "sparse-reach-fixed",
        "spinning-up",
    ] {
        assert!(help.contains(choice), "--help lacks {choice}: {help}");
    }
    assert!(help.contains("Slurm (with --launcher slurm"), "{help}");
    let (ok, text) = xtask(&["reproduce-table", "--preset", "nope"]);
    assert!(!ok && text.contains("possible values"), "{text}");
    let (ok, text) = xtask(&["reproduce-table", "--table", "5"]);
    assert!(!ok && text.contains("give 1, 2, 3, 4 or all"), "{text}");
}

/// The presets `--help` lists, with their costs, are the specs' own.
#[test]
fn the_cli_presets_are_the_specs_presets() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let (_, help) = xtask(&["reproduce-table", "--help"]);
    for t in [1, 2, 3, 4] {
        let spec = tag_bench::ExperimentSpec::load_table(&root, t).unwrap();
        for name in spec.presets.keys() {
            assert!(
                help.contains(&format!("- {name}:")),
                "preset {name} of table {t} is not offered by --preset: {help}"
            );
        }
    }
}

#[test]
fn dry_run_prints_the_grid_and_writes_nothing() {
    let out = scratch("dry-run");
    let (ok, text) = xtask(&[
        "reproduce-table",
        "--dry-run",
        "--preset",
        "smoke",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{text}");
    assert!(text.contains("20 cells"), "{text}");
    assert!(text.contains("0 reusable"), "{text}");
    assert!(text.contains("core-hours to run"), "{text}");
    assert!(!out.exists(), "--dry-run created {}", out.display());
}

/// `xtask … | head -0`: stdout is a pipe nobody reads. The command ends without Rust's broken-pipe panic (killed
/// by SIGPIPE, as other Unix tools end there) and leaves nothing behind.
#[test]
fn stdout_closed_early_ends_quietly() {
    use std::os::unix::process::ExitStatusExt;
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let out = Command::new(env!("CARGO_BIN_EXE_xtask"))
        .args(["reproduce-table", "--preset", "smoke", "--dry-run"])
        .stdout(writer)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(out.status.signal(), Some(13), "{:?}: {stderr}", out.status);
}

/// A build without MuJoCo cannot run the ci preset's Table IV cells: bands written from it would leave them out
/// of every later check, so `--write-expected` is refused before anything runs, saying which build can.
#[cfg(not(feature = "mujoco"))]
#[test]
fn write_expected_in_a_build_that_cannot_run_every_cell_is_refused() {
    let file = scratch("we-unavailable-bands").join("bands.toml");
    let e = refused(
        "we-unavailable",
        &[
            "--preset",
            "ci",
            "--write-expected",
            "--expected",
            file.to_str().unwrap(),
        ],
    );
    assert!(
        e.contains("this build cannot run") && e.contains("cargo xtask-mujoco"),
        "{e}"
    );
    assert!(!file.exists());
}

/// The presets' costs in the README, docs/reproduction.md, docs/results/preset-costs.json and the README's Fig. 5
/// crop are what the committed runs give today (`render-docs --check`), and `--help` shows the same costs.
#[test]
fn the_generated_docs_are_what_the_committed_runs_give() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let (ok, text) = xtask(&["render-docs", "--check"]);
    assert!(ok, "{text}");
    let costs = tag_bench::costs::committed_costs(&root).expect("docs/results/preset-costs.json");
    let (_, help) = xtask(&["reproduce-table", "--help"]);
    let flat = help.split_whitespace().collect::<Vec<_>>().join(" ");
    for c in &costs {
        let line = tag_bench::costs::help_line(c);
        assert!(flat.contains(&line), "--help lacks `{line}`: {help}");
    }
    let paper = costs.iter().find(|c| c.preset == "paper").unwrap();
    assert!(paper.mujoco.estimated_core_hours > 100.0, "{paper:?}");
    assert_eq!(
        paper.sparse_reach.measured_cells, paper.sparse_reach.cells,
        "{paper:?}"
    );
}
