//! One SAC gradient step (critics, actor and temperature Adam steps, Polyak) and one policy inference, at the
//! paper's MuJoCo size and at the sparse-reach size; one DDPG step at the paper size for reference.
//!
//! `RAYON_NUM_THREADS=1 cargo bench -p tag-agents --bench sac_update`
//! (the PyTorch counterpart is `torch_sac_update.py` next to this file; figures in `docs/performance.md`).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tag_agents::{Agent, Ddpg, DdpgConfig, Sac, SacConfig, Transition};

/// Transitions in the replay buffer before timing (uniform random states, actions and rewards).
const FILL: usize = 10_000;
const BATCH: usize = 256;

fn fill(agent: &mut impl Agent, obs_dim: usize, act_dim: usize, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut v = |n: usize| -> Vec<f64> { (0..n).map(|_| rng.random_range(-1.0..1.0)).collect() };
    for i in 0..FILL {
        let t = Transition {
            obs: v(obs_dim),
            action: v(act_dim),
            reward: v(1)[0],
            next_obs: v(obs_dim),
            terminated: i % 97 == 0,
            truncated: false,
            guided: false,
        };
        agent.observe(&t).unwrap();
    }
}

fn sac(obs_dim: usize, act_dim: usize, hidden: usize) -> Sac {
    let cfg = SacConfig {
        hidden: vec![hidden, hidden],
        batch_size: BATCH,
        buffer_capacity: FILL,
        warmup_steps: BATCH,
        seed: 7,
        ..SacConfig::default()
    };
    let mut s = Sac::new(obs_dim, &vec![-1.0; act_dim], &vec![1.0; act_dim], cfg).unwrap();
    fill(&mut s, obs_dim, act_dim, 11);
    // A few steps so that Adam's moments and α are not at their initial values.
    for _ in 0..3 {
        s.gradient_step().unwrap();
    }
    s
}

fn bench(c: &mut Criterion) {
    // (name, obs, act, hidden): the paper's MuJoCo size (Hopper/Walker-like 17-D, 6-D actions) and sparse-reach.
    for (name, o, a, h) in [
        ("paper_17x6_h256", 17, 6, 256),
        ("sparse_reach_4x2_h64", 4, 2, 64),
    ] {
        let mut s = sac(o, a, h);
        c.bench_function(&format!("sac_gradient_step_{name}"), |b| {
            b.iter(|| black_box(s.gradient_step().unwrap()))
        });
        let state: Vec<f64> = (0..o).map(|i| (0.3 * i as f64).sin()).collect();
        c.bench_function(&format!("sac_act_deterministic_{name}"), |b| {
            b.iter(|| black_box(s.act_deterministic(black_box(&state)).unwrap()))
        });
    }

    let (o, a) = (17, 6);
    let cfg = DdpgConfig {
        batch_size: BATCH,
        buffer_capacity: FILL,
        warmup_steps: BATCH,
        seed: 7,
        ..DdpgConfig::default()
    };
    let mut d = Ddpg::new(o, &vec![-1.0; a], &vec![1.0; a], cfg).unwrap();
    fill(&mut d, o, a, 11);
    for _ in 0..3 {
        d.gradient_step().unwrap();
    }
    c.bench_function("ddpg_gradient_step_paper_17x6_h256", |b| {
        b.iter(|| black_box(d.gradient_step().unwrap()))
    });
}

/// The floor: candle's matmul alone on the update's shapes (16 of the 256 × 256 × 256 products make up most of
/// the paper-size step's ≈ 0.6 GFLOP).
fn anchors(c: &mut Criterion) {
    use candle_core::{Device, Tensor};
    for (m, k, n) in [(256, 256, 256), (256, 64, 64)] {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut v =
            |len: usize| -> Vec<f32> { (0..len).map(|_| rng.random_range(-1.0..1.0)).collect() };
        let a = Tensor::from_vec(v(m * k), (m, k), &Device::Cpu).unwrap();
        let b = Tensor::from_vec(v(k * n), (k, n), &Device::Cpu).unwrap();
        c.bench_function(&format!("anchor_candle_matmul_{m}x{k}x{n}"), |bch| {
            bch.iter(|| black_box(a.matmul(&b).unwrap()))
        });
        // The layouts the layer uses: x Wᵀ (forward, W stored [out, in]) and gᵀ x (∂W).
        let bt = b.t().unwrap().contiguous().unwrap();
        c.bench_function(
            &format!("anchor_candle_matmul_{m}x{k}x{n}_rhs_transposed"),
            |bch| bch.iter(|| black_box(a.matmul(&bt.t().unwrap()).unwrap())),
        );
        let at = a.t().unwrap().contiguous().unwrap();
        c.bench_function(
            &format!("anchor_candle_matmul_{m}x{k}x{n}_lhs_transposed"),
            |bch| bch.iter(|| black_box(at.t().unwrap().matmul(&b).unwrap())),
        );
    }
}

criterion_group!(benches, bench, anchors);
criterion_main!(benches);
