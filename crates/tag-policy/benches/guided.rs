//! The cost of a guided decision (eq. 16) over the teacher's own advice: the budget is < 1 µs.
//!
//! `cargo bench -p tag-policy --bench guided`

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};
use tag_envs::Demonstrations;
use tag_policy::{GpTeacher, GpTeacherConfig, GuidedParams, GuidedPolicy, PolicyError, Teacher};

fn bench(c: &mut Criterion) {
    let p =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/demos/sparse-reach-L10.jsonl");
    let demos = Demonstrations::load(&p).unwrap();
    let mut teacher = GpTeacher::fit(&demos, &GpTeacherConfig::default()).unwrap();
    let s = demos.states()[3].clone();
    let mut action = vec![0.0; 2];
    c.bench_function("teacher_advice_only_L10", |b| {
        b.iter(|| teacher.advise_into(black_box(&s), &mut action).unwrap())
    });
    // β = 1 and a confident state: every decision consults the teacher and draws from the δ-box.
    let params = GuidedParams {
        beta: 1.0,
        t_gp: 0.04,
        t_r: 80.0,
        delta: vec![0.05],
    };
    let mut guided =
        GuidedPolicy::new(teacher.clone(), &params, vec![-1.0; 2], vec![1.0; 2], 0).unwrap();
    c.bench_function("guided_decision_teacher_path_L10", |b| {
        b.iter(|| {
            guided
                .decide(black_box(&s), 0.0, |_| Ok::<_, PolicyError>(vec![0.0, 0.0]))
                .unwrap()
        })
    });
    // κ ≥ T_r: the teacher is never asked; the cost is the gate alone plus the agent's closure.
    let mut gated = GuidedPolicy::new(teacher, &params, vec![-1.0; 2], vec![1.0; 2], 0).unwrap();
    c.bench_function("guided_decision_agent_path_L10", |b| {
        b.iter(|| {
            gated
                .decide(black_box(&s), 100.0, |_| {
                    Ok::<_, PolicyError>(vec![0.0, 0.0])
                })
                .unwrap()
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
