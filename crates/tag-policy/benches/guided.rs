//! The cost of a guided decision (eq. 16) over the teacher's own advice (the budget is < 1 µs), and the GP
//! teacher's advice at Table IV's size, in full and stopped once the gate is settled (`advise_gated`).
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

/// Table IV's Hopper teacher size: the 1000 committed pairs (11-D states, 3 action components, one GP each,
/// Matérn 3/2 ARD). The hyperparameters are held (l = 1, σ_n² = 10⁻³) rather than fitted, which takes a minute
/// and does not change what an advice costs: one kernel row and one triangular solve on a 1000 × 1000 factor
/// per component.
fn hopper(c: &mut Criterion) {
    use tag_gp::{Family, FitOptions, Noise};
    use tag_policy::KernelConfig;
    const T_GP: f64 = 0.0025;
    let p =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/demos/delayed-hopper-v5.jsonl");
    let demos = Demonstrations::load(&p).unwrap();
    let cfg = GpTeacherConfig {
        kernel: KernelConfig {
            family: Family::Matern32,
            ard: true,
            ..KernelConfig::default()
        },
        noise: Noise::Fixed(1e-3),
        fit: FitOptions {
            optimize: false,
            ..FitOptions::default()
        },
        ..GpTeacherConfig::default()
    };
    let mut teacher = GpTeacher::fit(&demos, &cfg).unwrap();
    let on_demo = demos.states()[500].clone();
    // The same state with every velocity 1 higher: far from the demonstrations, so σ²(s) ≥ T_gp.
    let off: Vec<f64> = on_demo
        .iter()
        .enumerate()
        .map(|(i, &x)| if i >= 5 { x + 1.0 } else { x })
        .collect();
    let mut action = vec![0.0; 3];
    let v_on = teacher.advise_into(&on_demo, &mut action).unwrap().unwrap();
    let v_off = teacher.advise_into(&off, &mut action).unwrap().unwrap();
    assert!(v_on < T_GP && v_off >= T_GP, "σ² on {v_on}, off {v_off}");
    for (name, s) in [("confident", &on_demo), ("unsure", &off)] {
        c.bench_function(&format!("teacher_advice_hopper1000_{name}_full"), |b| {
            b.iter(|| teacher.advise_into(black_box(s), &mut action).unwrap())
        });
        c.bench_function(&format!("teacher_advice_hopper1000_{name}_gated"), |b| {
            b.iter(|| {
                teacher
                    .advise_gated(black_box(s), T_GP, &mut action)
                    .unwrap()
            })
        });
    }
}

criterion_group!(benches, bench, hopper);
criterion_main!(benches);
