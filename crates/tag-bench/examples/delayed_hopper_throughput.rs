//! SAC and TAG-SAC on delayed Hopper, end to end on one thread, as Table IV runs them: the cells of
//! `data/experiments/table-4.toml` (256-256 nets, batch 256, the Matérn 3/2 ARD teacher on the committed 1000
//! pairs), run through the same runner as `reproduce-table`, with only the budget changed: epochs of 1000 env
//! steps, 1000 warm-up steps, one test episode per epoch. Prints env steps per second over the epochs after the
//! warm-up epoch (each epoch's wall time includes its one test episode, a few hundred actor calls at most; the GP
//! fit is before the first epoch and not counted).
//!
//! ```sh
//! cargo xtask setup
//! RAYON_NUM_THREADS=1 cargo run --release -p tag-bench --features mujoco --example delayed_hopper_throughput -- 4
//! /tmp/torchvenv/bin/python crates/tag-agents/benches/sb3_sac_hopper.py 1000 4000   # SB3's SAC, 1 thread
//! ```
//!
//! Arguments: epochs of 1000 steps (default 4: one warm-up epoch, three timed), then optionally a reading of
//! `data/readings/` (e.g. `guidelines`: the teacher and T_gp that the appendix guidelines chose), so that the
//! cost of the teacher's advice at that reading's number of pairs shows beside SAC's step in the same run.

use std::sync::Mutex;

use tag_bench::cell_config::Cell;
use tag_bench::{ExperimentSpec, GridOverrides, RunOptions, expand};

type Res<T> = Result<T, Box<dyn std::error::Error>>;

fn main() -> Res<()> {
    let epochs: usize = std::env::args()
        .nth(1)
        .map(|a| a.parse())
        .transpose()?
        .unwrap_or(4);
    if epochs < 2 {
        return Err("give at least 2 epochs: the first is the warm-up".into());
    }
    let reading = std::env::args().nth(2);
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let spec = ExperimentSpec::load_table(&root, 4)?;
    let over = GridOverrides {
        reading: reading.clone(),
        ..GridOverrides::default()
    };
    let cells = expand(&spec, "quick", &over, &root)?;
    let out = std::env::temp_dir().join(format!(
        "tag-delayed-hopper-throughput-{}",
        std::process::id()
    ));
    for algorithm in ["sac", "tag-sac"] {
        let cell = cells
            .iter()
            .find(|c| c.config.algorithm.id() == algorithm && c.config.env == "delayed-hopper")
            .ok_or("table-4.toml has no such cell")?;
        let mut config = cell.config.clone();
        config.train.epochs = epochs;
        config.train.steps_per_epoch = 1000;
        config.train.eval_episodes = 1;
        if let Some(tag_bench::learner::LearnerConfig::Sac(l)) = config.learner.as_mut() {
            l.warmup_steps = 1000;
        }
        let cell = Cell::new(config)?;
        let walls = Mutex::new(Vec::new());
        let opts = RunOptions {
            root: root.clone(),
            out: out.clone(),
            jobs: 1,
            progress: false,
            git_commit: "throughput".into(),
            // No checkpoint but the last (a finite interval longer than the run).
            checkpoint_every_s: 1e9,
            stop: Default::default(),
        };
        let summary = tag_bench::runner::run_cell(&cell, &opts, &|r| {
            walls.lock().unwrap().push((r.wall_time_s, r.guided_ratio));
        })?;
        let walls = walls.into_inner().unwrap();
        let timed: f64 = walls[1..].iter().map(|w| w.0).sum();
        let steps = 1000 * (epochs - 1);
        println!(
            "tag-rs {} on delayed Hopper: {steps} learning steps in {timed:.2} s = {:.1} env steps/s \
             (guided ratio {:.3}; {:.1} s in all{})",
            cell.label(),
            steps as f64 / timed,
            summary.outcome.guided_ratio,
            summary.wall_time_s,
            reading
                .as_deref()
                .map(|r| format!("; reading {r}"))
                .unwrap_or_default()
        );
    }
    let _ = std::fs::remove_dir_all(&out);
    Ok(())
}
