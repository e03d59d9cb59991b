//! The local GP teacher (`GpTeacherConfig::local`) against the exact one on the committed sparse-reach
//! demonstrations, on the states a guided run visits: how often eq. 16's gate σ²(s) < T_gp decides differently,
//! and how far the advised actions are apart where both advise.

use std::path::PathBuf;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tag_envs::{ActionBox, Demonstrations, Env, sparse_reach};
use tag_gp::LocalConfig;
use tag_policy::{GpTeacher, GpTeacherConfig, Teacher};

/// The paper's T_gp on sparse-reach (Section V-A-2).
const T_GP: f64 = 0.04;

fn demos(size: u32) -> Demonstrations {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join(format!("../../data/demos/sparse-reach-L{size}.jsonl"));
    Demonstrations::load(&p).unwrap()
}

/// States of 20 episodes in which each step takes the exact teacher's action with probability β = 0.5 and a
/// uniform action otherwise (the guided policy's ξ < β gate, eq. 16, with an agent that has learnt nothing).
fn visited_states(teacher: &mut GpTeacher, size: u32) -> Vec<Vec<f64>> {
    let mut env = sparse_reach(size).unwrap();
    let bx = ActionBox::of(env.action_space()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(u64::from(size));
    let mut states = Vec::new();
    for ep in 0..20 {
        let mut obs = env.reset(Some(1000 + ep)).unwrap();
        loop {
            states.push(obs.clone());
            let mut a = if rng.random::<f64>() < 0.5 {
                teacher.advise(&obs).unwrap().unwrap().0
            } else {
                (0..bx.dim()).map(|_| rng.random_range(-1.0..1.0)).collect()
            };
            bx.clip(&mut a);
            let step = env.step(&a).unwrap();
            if step.done() {
                break;
            }
            obs = step.obs;
        }
    }
    states
}

fn local(leaf_size: usize, overlap: usize) -> GpTeacherConfig {
    GpTeacherConfig {
        local: Some(LocalConfig {
            leaf_size,
            overlap,
            ..LocalConfig::default()
        }),
        ..GpTeacherConfig::default()
    }
}

/// With the default leaf size (128 ≥ the 50 committed pairs) the local teacher is the exact teacher, bit for
/// bit. Forced into leaves of ≤ 16 pairs (overlap 7: 20 leaves), far below the regime it is meant for (n ≫
/// leaf_size), its σ² is never below the exact σ² and the gate still decides as the exact one on most visited
/// states; where it differs, the local teacher withholds advice the exact one would give.
#[test]
fn local_teacher_decides_as_the_exact_teacher_on_visited_states() {
    for size in [10, 30, 50] {
        let d = demos(size);
        let mut exact = GpTeacher::fit(&d, &GpTeacherConfig::default()).unwrap();
        let mut one_leaf = GpTeacher::fit(&d, &local(128, 32)).unwrap();
        let mut small = GpTeacher::fit(&d, &local(16, 7)).unwrap();
        assert_eq!(one_leaf.local().unwrap().n_leaves(), 1);
        assert_eq!(small.local().unwrap().n_leaves(), 20);
        let states = visited_states(&mut exact, size);
        let (mut differ, mut worst_da, mut sum_da, mut both) = (0usize, 0.0f64, 0.0, 0usize);
        for s in &states {
            let (fa, va) = exact.advise(s).unwrap().unwrap();
            let (fb, vb) = one_leaf.advise(s).unwrap().unwrap();
            assert_eq!((va.to_bits(), &fa), (vb.to_bits(), &fb));
            let (fc, vc) = small.advise(s).unwrap().unwrap();
            assert!(vc >= va - 1e-12, "L={size}: local σ² {vc} < exact {va}");
            if (va < T_GP) != (vc < T_GP) {
                differ += 1;
            }
            if va < T_GP && vc < T_GP {
                let da = fa
                    .iter()
                    .zip(&fc)
                    .map(|(a, c)| (a - c).abs())
                    .fold(0.0, f64::max);
                worst_da = worst_da.max(da);
                sum_da += da;
                both += 1;
            }
        }
        let share = differ as f64 / states.len() as f64;
        eprintln!(
            "L={size}: {} visited states, gate differs on {differ} ({:.2} %); where both advise ({both}) |Δf| mean \
             {:.4}, max {worst_da:.4}",
            states.len(),
            100.0 * share,
            sum_da / both.max(1) as f64
        );
        // Measured: 0.82 %, 11.28 % and 9.96 % at L = 10, 30 and 50 (docs/gp.md).
        assert!(
            share <= 0.15,
            "L={size}: the gate differs on {:.1} % of states (at most 15 % expected)",
            100.0 * share
        );
    }
}
