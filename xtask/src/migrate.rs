//! `cargo xtask migrate-results`: carries the cells of a results directory written under the first id scheme
//! (demonstrations hashed by path; the loop's and the GP teacher's defaults outside the hash) over to today's
//! ids, after checking, cell by cell, that the cell ran what today's grid would run:
//!
//! - the same algorithm, env, size, seed, budget and evaluation protocol, the same resolved learner config
//!   (`learner_config` of the old summary against today's resolution of the spec) and the same TAG parameters;
//! - loop settings the old scheme left out at their values then: `max_eval_episode_steps` at its default, the
//!   GP teacher at `GpTeacherConfig::default()` (neither default changed since the first results were written:
//!   `git log -- crates/tag-agents/src/train.rs crates/tag-policy/src/teacher.rs crates/tag-gp/src`);
//! - demonstrations with today's content: the file at the commit the cell recorded (`git show`) has the SHA-256
//!   that today's cell id hashes;
//! - records that still give the old summary's numbers.
//!
//! A cell that fails a check stays where it is, under its old id (which no grid asks for, so it is never
//! reused), and the reason is printed. A migrated summary says so in its `migrated` field.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde_json::Value;
use tag_bench::cell::{CellSummary, RecordsSummary, cell_dir, write_summary};
use tag_bench::cell_config::Cell;
use tag_bench::plan::{Plan, ReproduceOptions};
use tag_bench::{Cached, ResultsLock};
use tag_io::sha256_hex;

/// The options of the subcommand.
pub struct Args {
    pub preset: String,
    pub seeds: Option<u32>,
    pub epochs: Option<usize>,
    pub env: Option<String>,
    pub out: PathBuf,
}

pub fn run(a: Args) -> Result<()> {
    let root = crate::workspace_root();
    let opts = ReproduceOptions {
        root: root.clone(),
        out: a.out.clone(),
        tables: tag_bench::paper::TABLES.to_vec(),
        preset: a.preset.clone(),
        jobs: 1,
        seeds: a.seeds,
        epochs: a.epochs,
        env: a.env.clone(),
        // The first id scheme predates readings: its cells ran the specs as they were.
        reading: None,
        algorithms: None,
        progress: false,
    };
    let plan = Plan::load(&opts)?;
    let mut cells: Vec<Cell> = plan
        .tables
        .iter()
        .flat_map(|t| t.cells.iter().cloned())
        .collect();
    cells.sort_by(|x, y| x.id.cmp(&y.id));
    cells.dedup_by(|x, y| x.id == y.id);
    let _lock = ResultsLock::acquire(&a.out)?;
    let dir = a.out.join("cells");
    let mut entries: Vec<PathBuf> = std::fs::read_dir(&dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .map(|e| e.map(|e| e.path()))
        .collect::<std::io::Result<_>>()?;
    entries.sort();
    let (mut moved, mut current, mut left) = (0, 0, 0);
    for old_dir in entries.iter().filter(|p| p.is_dir()) {
        let old_id = old_dir
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or_default()
            .to_string();
        if cells.iter().any(|c| {
            c.id == old_id && matches!(tag_bench::cell::cached(&a.out, c), Cached::Finished(_))
        }) {
            current += 1;
            continue;
        }
        match migrate_cell(&root, &a.out, old_dir, &old_id, &cells) {
            Ok(new_id) => {
                println!("{old_id} -> {new_id}");
                moved += 1;
            }
            Err(e) => {
                println!("{old_id}: left as it is: {e:#}");
                left += 1;
            }
        }
    }
    println!(
        "{moved} cell(s) migrated, {current} already current, {left} left as they were (they will not be reused)"
    );
    if left > 0 {
        bail!("{left} cell(s) could not be migrated (reasons above)");
    }
    Ok(())
}

/// Checks one old cell against today's grid and moves it to its new id; returns the new id.
fn migrate_cell(
    root: &Path,
    out: &Path,
    old_dir: &Path,
    old_id: &str,
    cells: &[Cell],
) -> Result<String> {
    let text = std::fs::read_to_string(old_dir.join("summary.json"))
        .context("no readable summary.json (an unfinished cell)")?;
    let old: Value = serde_json::from_str(&text).context("summary.json does not parse")?;
    let c = &old["config"];
    let field = |v: &Value, k: &str| v.get(k).cloned().unwrap_or(Value::Null);
    let same = |a: Value, b: Value, what: &str| -> Result<()> {
        if a != b {
            bail!("{what}: {a} then, {b} today");
        }
        Ok(())
    };
    let cell = cells
        .iter()
        .find(|n| {
            let k = &n.config;
            c["algorithm"] == k.algorithm.id().as_str()
                && c["env"] == k.env.as_str()
                && c["size"] == k.size
                && c["seed"] == k.seed
        })
        .context("no cell of today's grid has its algorithm, env, size and seed")?;
    let k = &cell.config;
    let t = &k.train;
    same(field(c, "epochs"), t.epochs.into(), "epochs")?;
    same(
        field(c, "steps_per_epoch"),
        t.steps_per_epoch.into(),
        "steps per epoch",
    )?;
    same(
        field(c, "eval_episodes"),
        t.eval_episodes.into(),
        "evaluation episodes",
    )?;
    same(field(c, "eval_seed"), t.eval_seed.into(), "evaluation seed")?;
    let defaults = tag_agents::TrainConfig::default();
    same(
        t.max_eval_episode_steps.into(),
        defaults.max_eval_episode_steps.into(),
        "max_eval_episode_steps (the old scheme ran the default)",
    )?;
    same(
        field(&old, "learner_config"),
        serde_json::to_value(&k.learner)?,
        "the resolved learner config",
    )?;
    let ot = &c["teacher"];
    match &k.teacher {
        None => same(ot.clone(), Value::Null, "the teacher")?,
        Some(nt) => {
            let n = serde_json::to_value(nt)?;
            for f in ["kind", "demos", "beta", "t_gp", "t_r", "delta", "t_eu"] {
                same(field(ot, f), field(&n, f), &format!("teacher.{f}"))?;
            }
            same(
                field(ot, "shaping_c"),
                serde_json::to_value(t.shaping.map(|s| s.c))?,
                "the eq. 24 bonus c",
            )?;
            if let Some(gp) = &nt.gp {
                same(
                    serde_json::to_value(gp)?,
                    serde_json::to_value(tag_policy::GpTeacherConfig::default())?,
                    "the GP teacher config (the old scheme fitted the default)",
                )?;
            }
            let commit = old["git_commit"]
                .as_str()
                .unwrap_or("unknown")
                .trim_end_matches("-dirty")
                .to_string();
            let then = std::process::Command::new("git")
                .arg("-C")
                .arg(root)
                .args(["show", &format!("{commit}:{}", nt.demos)])
                .output()
                .context("running git show")?;
            if !then.status.success() {
                bail!(
                    "git show {commit}:{} failed: {}",
                    nt.demos,
                    String::from_utf8_lossy(&then.stderr).trim()
                );
            }
            if sha256_hex(&then.stdout) != nt.demos_sha256 {
                bail!(
                    "{} at {commit} is not today's file: the cell ran on other demonstrations",
                    nt.demos
                );
            }
        }
    }
    // The records must still give the old summary's numbers.
    let csv = std::fs::read(old_dir.join("records.csv")).context("records.csv")?;
    let jsonl = std::fs::read(old_dir.join("records.jsonl")).context("records.jsonl")?;
    let records: Vec<tag_agents::EpochRecord> = String::from_utf8_lossy(&jsonl)
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(serde_json::from_str)
        .collect::<std::result::Result<_, _>>()
        .context("records.jsonl does not parse")?;
    if records.len() != k.expected_records() {
        bail!(
            "{} epoch records for {} epochs",
            records.len(),
            k.expected_records()
        );
    }
    let derived = RecordsSummary::of(k, &records, &csv, &jsonl)?;
    for f in [
        "epochs",
        "env_steps",
        "final_return",
        "final_std",
        "final_returns",
        "guided_ratio",
    ] {
        same(
            field(&old, f),
            field(&serde_json::to_value(&derived)?, f),
            &format!("{f} (summary then, records now)"),
        )?;
    }
    let summary = CellSummary {
        id: cell.id.clone(),
        label: cell.label(),
        config: k.clone(),
        git_commit: old["git_commit"].as_str().unwrap_or("unknown").to_string(),
        machine: serde_json::from_value(old["machine"].clone()).ok(),
        started_unix_s: old["started_unix_s"].as_u64().unwrap_or(0),
        wall_time_s: old["wall_time_s"].as_f64().unwrap_or(0.0),
        outcome: derived,
        teacher: old.get("teacher").cloned().filter(|v| !v.is_null()),
        migrated: Some(format!(
            "from id {old_id} (the first id scheme: demonstrations by path, the loop's and the GP teacher's \
             defaults outside the hash) by `cargo xtask migrate-results`; checked: the same resolved learner \
             config, budget, evaluation and TAG parameters, the defaults then equal today's, the demonstrations \
             at the cell's commit equal to today's file, the records giving the summary's numbers"
        )),
    };
    let new_dir = cell_dir(out, &cell.id);
    if new_dir.exists() {
        bail!("{} exists already", new_dir.display());
    }
    std::fs::create_dir_all(&new_dir)?;
    std::fs::write(new_dir.join("records.csv"), &csv)?;
    std::fs::write(new_dir.join("records.jsonl"), &jsonl)?;
    write_summary(&new_dir, &summary)?;
    if !matches!(tag_bench::cell::cached(out, cell), Cached::Finished(_)) {
        std::fs::remove_dir_all(&new_dir)?;
        bail!("the migrated cell does not pass the reuse check");
    }
    std::fs::remove_dir_all(old_dir)?;
    Ok(cell.id.clone())
}
