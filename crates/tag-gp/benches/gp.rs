//! Criterion benches of the hot paths of `tag-gp`, on the same work as `benches/sklearn_bench.py`:
//! fitting (n = 1000, 17-D, 6 outputs, RBF + fitted noise, 10 L-BFGS iterations; n = 50, 4-D, 2 outputs) and
//! advice for one state and for a batch.
//!
//! `cargo bench -p tag-gp --bench gp`; `RAYON_NUM_THREADS=1` for one thread.

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use nalgebra::DMatrix;
use std::hint::black_box;
use tag_gp::{
    FitOptions, GpParams, LocalConfig, LocalGp, MultiOutputGp, Noise, OutputMode, StationaryKernel,
    TeacherWorkspace,
};

/// The data set of `sklearn_bench.py`: x_id = sin(0.1·i·(d+1) + 0.7·d), y_ic = sin(Σ_d x_id·(c+1)/dim).
pub fn data(n: usize, dim: usize, m: usize) -> (DMatrix<f64>, DMatrix<f64>) {
    let x = DMatrix::from_fn(n, dim, |i, d| {
        (0.1 * i as f64 * (d + 1) as f64 + 0.7 * d as f64).sin()
    });
    let y = DMatrix::from_fn(n, m, |i, c| {
        let s: f64 = (0..dim).map(|d| x[(i, d)]).sum();
        (s * (c + 1) as f64 / dim as f64).sin()
    });
    (x, y)
}

fn params(max_iters: u64) -> GpParams {
    GpParams::new(StationaryKernel::squared_exponential(1.0).unwrap())
        .noise(Noise::Fitted {
            init: 1e-2,
            bounds: (1e-5, 1e5),
        })
        .fit_options(FitOptions {
            max_iters,
            ..FitOptions::default()
        })
}

fn bench_fit(c: &mut Criterion) {
    let mut g = c.benchmark_group("fit");
    g.sample_size(10);
    let (x, y) = data(1000, 17, 6);
    g.bench_function("n1000_d17_m6_shared_10iter", |b| {
        b.iter(|| MultiOutputGp::fit(&params(10), OutputMode::Shared, black_box(&x), &y).unwrap())
    });
    g.bench_function("n1000_d17_m6_per_output_10iter", |b| {
        b.iter(|| {
            MultiOutputGp::fit(&params(10), OutputMode::PerOutput, black_box(&x), &y).unwrap()
        })
    });
    let (x, y) = data(50, 4, 2);
    g.bench_function("n50_d4_m2_shared_10iter", |b| {
        b.iter(|| MultiOutputGp::fit(&params(10), OutputMode::Shared, black_box(&x), &y).unwrap())
    });
    g.finish();
}

fn bench_advice(c: &mut Criterion) {
    let mut g = c.benchmark_group("advice");
    for (n, dim, m) in [(1000, 17, 6), (50, 4, 2)] {
        let (x, y) = data(n, dim, m);
        let q: Vec<f64> = (0..dim).map(|d| (0.33 * d as f64 + 0.1).cos()).collect();
        for mode in [OutputMode::Shared, OutputMode::PerOutput] {
            let model = MultiOutputGp::fit(&params(10), mode, &x, &y).unwrap();
            let mut ws = TeacherWorkspace::default();
            let (mut mean, mut var) = (vec![0.0; m], vec![0.0; m]);
            g.bench_function(format!("one_state_n{n}_d{dim}_m{m}_{mode:?}"), |b| {
                b.iter(|| {
                    model
                        .advise_into(black_box(&q), &mut ws, &mut mean, &mut var)
                        .unwrap()
                })
            });
        }
        if n == 1000 {
            let model = MultiOutputGp::fit(&params(10), OutputMode::Shared, &x, &y).unwrap();
            let qs = DMatrix::from_fn(1000, dim, |i, d| {
                (0.05 * i as f64 * (d + 2) as f64 + 0.3).sin()
            });
            g.sample_size(20);
            g.bench_function("batch1000_n1000_d17_m6_Shared", |b| {
                b.iter_batched(
                    || qs.clone(),
                    |qs| model.advise_batch(&qs).unwrap(),
                    BatchSize::LargeInput,
                )
            });
        }
    }
    g.finish();
}

/// One advice of the local model (`LocalGp`, leaves of ≤ 128 points, and ≤ 64 at n = 1000) at n = 1000 and
/// n = 100 000, 17-D, 6 outputs (the names give the query's leaf size), beside the exact model's at n = 1000 (`advice/one_state_n1000_*`). Hyperparameters fixed (the
/// fit is not what is measured; the exact model at n = 100 000 would need an 80 GB Gram matrix).
fn bench_local_advice(c: &mut Criterion) {
    let mut g = c.benchmark_group("local_advice");
    let (dim, m) = (17, 6);
    let fixed = GpParams::new(StationaryKernel::squared_exponential(1.0).unwrap())
        .noise(Noise::Fixed(1e-2))
        .fit_options(FitOptions {
            optimize: false,
            ..FitOptions::default()
        });
    let q: Vec<f64> = (0..dim).map(|d| (0.33 * d as f64 + 0.1).cos()).collect();
    let small = LocalConfig {
        leaf_size: 64,
        overlap: 16,
        ..LocalConfig::default()
    };
    for (n, cfg) in [
        (1000, LocalConfig::default()),
        (1000, small),
        (100_000, LocalConfig::default()),
    ] {
        let (x, y) = data(n, dim, m);
        for mode in [OutputMode::Shared, OutputMode::PerOutput] {
            let model = LocalGp::fit(&fixed, mode, &x, &y, cfg).unwrap();
            let mut ws = TeacherWorkspace::default();
            let (mut mean, mut var) = (vec![0.0; m], vec![0.0; m]);
            let leaf = model.leaf_of(&q).unwrap().gps()[0].n_train();
            let name = format!(
                "one_state_n{n}_d{dim}_m{m}_{mode:?}_leaf{}_of{}",
                cfg.leaf_size, leaf
            );
            g.bench_function(name, |b| {
                b.iter(|| {
                    model
                        .advise_into(black_box(&q), &mut ws, &mut mean, &mut var)
                        .unwrap()
                })
            });
        }
    }
    g.finish();
}

/// The floor of an exact single-state variance at n = 1000: streaming the n(n+1)/2 = 500 500 doubles (4 MB) of
/// the Cholesky factor once, which forward substitution must do.
fn bench_anchor(c: &mut Criterion) {
    let n = 1000;
    let l: Vec<f64> = (0..n * (n + 1) / 2)
        .map(|i| (i % 13) as f64 * 0.1)
        .collect();
    // l · l reads the 4 MB once.
    c.bench_function("anchor/stream_dot_4MB", |b| {
        b.iter(|| tag_gp::simd::dot(black_box(&l), black_box(&l)))
    });
}

criterion_group!(
    benches,
    bench_anchor,
    bench_fit,
    bench_advice,
    bench_local_advice
);
criterion_main!(benches);
