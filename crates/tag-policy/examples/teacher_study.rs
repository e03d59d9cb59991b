//! Why is the GP teacher alone weak on our sparse-reach (Table III's "GP" column: paper 98.8 at L = 10)?
//! Tests two readings of the paper's environment and data against ours, with the same teacher
//! (`GpTeacherConfig::default()`, ML-II fit) and the scripted expert:
//!
//! - `random target, 50 pairs`: ours (the committed demonstrations; the tables use this);
//! - `random target, 500 pairs`: ten times the data;
//! - `fixed target, 50 pairs`: the target is the arena's centre in every episode, only the start is drawn.
//!
//! `cargo run --release -p tag-policy --example teacher_study -- [SIZES, default 10,20,30,40,50]`. Prints, per
//! size and variant, the mean return of 50 test episodes (seeds 10⁹ + i), the share of visited states with
//! σ² < T_gp = 0.04, and the fitted per-output length-scales. Results: `docs/reproduction.md`.

mod support;

use tag_envs::{Demonstrations, SparseReach, SparseReachExpert, SparseReachFamily, TimeLimit};
use tag_policy::{GpTeacher, GpTeacherConfig};

type Res<T> = Result<T, Box<dyn std::error::Error>>;

fn env(size: u32, fixed: bool) -> Res<TimeLimit<SparseReach>> {
    let family = if fixed {
        SparseReachFamily::FixedCentre
    } else {
        SparseReachFamily::RandomTarget
    };
    Ok(family.make(size)?)
}

fn main() -> Res<()> {
    let sizes: Vec<u32> = match std::env::args().nth(1) {
        Some(s) => s.split(',').map(str::parse).collect::<Result<_, _>>()?,
        None => vec![10, 20, 30, 40, 50],
    };
    let cmd = "cargo run --release -p tag-policy --example teacher_study";
    for &size in &sizes {
        let committed = Demonstrations::load(std::path::Path::new(&format!(
            "data/demos/sparse-reach-L{size}.jsonl"
        )))?;
        let variants: Vec<(&str, bool, Demonstrations)> = vec![
            ("random target, 50 pairs", false, committed),
            (
                "random target, 500 pairs",
                false,
                Demonstrations::record(
                    &mut env(size, false)?,
                    &mut SparseReachExpert,
                    500,
                    1_000_000,
                    "-",
                    cmd,
                )?,
            ),
            (
                "fixed target, 50 pairs",
                true,
                Demonstrations::record(
                    &mut env(size, true)?,
                    &mut SparseReachExpert,
                    50,
                    1_000_000,
                    "-",
                    cmd,
                )?,
            ),
        ];
        for (name, fixed, demos) in variants {
            let mut teacher = GpTeacher::fit(&demos, &GpTeacherConfig::default())?;
            let episodes = 50;
            let r = support::run_alone(&mut teacher, &mut env(size, fixed)?, episodes, 0.04)?;
            let ls: Vec<String> = teacher
                .model()
                .gps()
                .iter()
                .map(|g| format!("{:.2}", g.kernel().length_scales()[0]))
                .collect();
            println!(
                "L={size:2} {name:26} return {:7.2}  reached {:2}/{episodes}  sigma2<T_gp on {:5.1}% of states  l [{}]",
                r.mean_return,
                r.reached,
                100.0 * r.confident_share,
                ls.join(", ")
            );
        }
    }
    Ok(())
}
