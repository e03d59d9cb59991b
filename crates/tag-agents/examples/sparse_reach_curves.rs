//! Prints the learning curves of the sparse-reach runs that `tests/sparse_reach.rs` checks, for any learner, size,
//! seed and budget, with or without the teacher:
//!
//! ```text
//! cargo run --release -p tag-agents --example sparse_reach_curves -- --learner ppo --size 10 --seed 1 \
//!     --epochs 100 [--no-teacher]
//! ```
//!
//! The setup (learner sizes, the GP teacher on the committed demonstrations, the training loop's settings) is the
//! tests' own, `tests/common/mod.rs`.

#[path = "../tests/common/mod.rs"]
mod common;

use common::{Learner, run, show};

fn main() {
    let mut args = std::env::args().skip(1);
    let (mut learner, mut size, mut seed, mut epochs, mut guided) = (Learner::Sac, 10, 0, 30, true);
    let usage = "usage: sparse_reach_curves [--learner vpg|ppo|ddpg|sac|td3] [--size L] [--seed N] [--epochs N] \
                 [--no-teacher]";
    while let Some(a) = args.next() {
        let mut value = || {
            args.next()
                .unwrap_or_else(|| panic!("{a} needs a value; {usage}"))
        };
        match a.as_str() {
            "--learner" => {
                let v = value();
                learner = Learner::parse(&v).unwrap_or_else(|| panic!("--learner {v}: {usage}"));
            }
            "--size" => size = value().parse().expect(usage),
            "--seed" => seed = value().parse().expect(usage),
            "--epochs" => epochs = value().parse().expect(usage),
            "--no-teacher" => guided = false,
            _ => panic!("{a}: {usage}"),
        }
    }
    let t = std::time::Instant::now();
    let rs = run(learner, size, seed, guided, epochs);
    let teacher = if guided { "with TAG" } else { "alone" };
    show(
        &format!("{learner:?} {teacher}, L = {size}, seed {seed}"),
        &rs,
    );
    println!(
        "{:.1} s; last epoch's losses {:?}",
        t.elapsed().as_secs_f64(),
        rs.last().map(|r| &r.losses)
    );
}
