//! The appendix guidelines run on sparse-reach and give the tables `docs/guidelines.md` records.

use std::path::PathBuf;

use tag_envs::{Demonstrations, SparseReachExpert, sparse_reach};
use tag_policy::guidelines::{self, DatasetSizeConfig};
use tag_policy::{GpTeacher, GpTeacherConfig, GuidedParams};

#[test]
fn dataset_size_guideline_tabulates_the_guided_ratio() {
    let mut env = sparse_reach(10).unwrap();
    let cfg = DatasetSizeConfig {
        teacher: GpTeacherConfig::default(),
        guided: GuidedParams::paper_sparse_reach(0.05),
        ratio_threshold: 0.2,
        max_trajectories: 4,
        steps: 1000,
        seed: 0,
        run_all: true,
    };
    let rows = guidelines::dataset_size_guideline(&mut env, &mut SparseReachExpert, &cfg).unwrap();
    assert_eq!(rows.len(), 4);
    // One trajectory, one action: the GP fits a constant and is confident everywhere — guided ≈ β of the time.
    assert!(rows[0].degenerate, "{:?}", rows[0]);
    assert!((rows[0].guided_ratio - 0.5).abs() < 0.05, "{:?}", rows[0]);
    for w in rows.windows(2) {
        assert!(w[1].pairs > w[0].pairs);
    }
    for r in &rows[1..] {
        assert!(
            !r.degenerate && (0.0..0.2).contains(&r.guided_ratio),
            "{r:?}"
        );
    }
    // Without run_all the search stops at the first non-degenerate row over the threshold, or runs to the end.
    let stop = DatasetSizeConfig {
        run_all: false,
        ..cfg
    };
    let rows2 =
        guidelines::dataset_size_guideline(&mut env, &mut SparseReachExpert, &stop).unwrap();
    assert_eq!(rows2.len(), 4, "no non-degenerate m reaches 20 % here");
}

#[test]
fn t_gp_guideline_finds_the_failing_noise_level() {
    let p =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/demos/sparse-reach-L50.jsonl");
    let demos = Demonstrations::load(&p).unwrap();
    let mut teacher = GpTeacher::fit(&demos, &GpTeacherConfig::default()).unwrap();
    let mut env = sparse_reach(50).unwrap();
    let reference = guidelines::Reference::first_episode(&demos).unwrap();
    let levels = [0.0, 0.01, 1.0];
    let rows =
        guidelines::t_gp_guideline(&mut env, &mut teacher, &reference, None, &levels, 0.9, 0)
            .unwrap();
    // A scale of 1 in every dimension is no scale; a scale of the wrong length is refused.
    let ones = vec![1.0; demos.state_dim];
    let scaled = guidelines::t_gp_guideline(
        &mut env,
        &mut teacher,
        &reference,
        Some(&ones),
        &levels,
        0.9,
        0,
    )
    .unwrap();
    assert_eq!(scaled, rows);
    let short = guidelines::t_gp_guideline(
        &mut env,
        &mut teacher,
        &reference,
        Some(&[1.0]),
        &levels,
        0.9,
        0,
    );
    assert!(short.unwrap_err().to_string().contains("noise scale"));
    // Noise-free, the teacher reproduces episode 0 of the demonstrations and is confident on it.
    let demo_return = demos.episodes[0].episode_return();
    assert!(
        rows[0].success && (rows[0].episode_return - demo_return).abs() < 1.0,
        "{:?} vs {demo_return}",
        rows[0]
    );
    assert!(rows[0].max_sigma2 < 1e-3);
    assert!(rows[1].success && rows[1].mean_sigma2 > rows[0].mean_sigma2);
    // Noise of one arena width: the teacher is lost.
    let last = rows.last().unwrap();
    assert!(
        !last.success && last.noise == 1.0 && last.mean_sigma2 > 0.5,
        "{last:?}"
    );
    assert_eq!(guidelines::t_gp_upper_bound(&rows), Some(last.mean_sigma2));
}
