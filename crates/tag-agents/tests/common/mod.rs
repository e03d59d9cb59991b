//! What the sparse-reach TAG tests share: the paper's guided policy around the GP teacher fitted on the
//! committed demonstrations.

use std::path::Path;

use tag_envs::Demonstrations;
use tag_policy::{GpTeacher, GpTeacherConfig, GuidedParams, GuidedPolicy};

/// The GP teacher (`GpTeacherConfig::default()`) fitted on `data/demos/sparse-reach-L{size}.jsonl`, inside a
/// guided policy with the paper's β = 0.5, T_gp = 0.04, T_r = 80 and our δ = 0.1, its ξ stream seeded with
/// `seed`. The fit runs on one rayon thread: with more, tag-gp's fit is not bit-reproducible from run to run
/// (measured 01:09 UTC 2026-12-13), and a seed must fix the whole run.
pub fn sparse_reach_guide(size: u32, seed: u64) -> GuidedPolicy<GpTeacher> {
    let demos = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(format!("../../data/demos/sparse-reach-L{size}.jsonl"));
    let demos = Demonstrations::load(&demos).unwrap();
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let teacher = one
        .install(|| GpTeacher::fit(&demos, &GpTeacherConfig::default()))
        .unwrap();
    GuidedPolicy::new(
        teacher,
        &GuidedParams::paper_sparse_reach(0.1),
        vec![-1.0; 2],
        vec![1.0; 2],
        seed,
    )
    .unwrap()
}
