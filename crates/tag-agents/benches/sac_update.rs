//! One SAC gradient step (critics, actor and temperature Adam steps, Polyak) and one policy inference, at the
//! paper's MuJoCo size (batch 256) and at the sparse-reach size (batch 256 as PyTorch's script, and 64 as the
//! tables use); one DDPG and one TD3 step at both sizes (TD3's Stable-Baselines3 counterpart:
//! `sb3_td3_step.py`); one VPG and one PPO update on a full rollout of 1000 transitions
//! at both network sizes.
//!
//! `RAYON_NUM_THREADS=1 cargo bench -p tag-agents --bench sac_update`
//! (the PyTorch counterpart is `torch_sac_update.py` next to this file; figures in `docs/performance.md`).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::time::{Duration, Instant};

use tag_agents::{
    Agent, Ddpg, DdpgConfig, Ppo, PpoConfig, Sac, SacConfig, Td3, Td3Config, Transition, Vpg,
    VpgConfig,
};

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

fn sac(obs_dim: usize, act_dim: usize, hidden: usize, batch: usize) -> Sac {
    let cfg = SacConfig {
        hidden: vec![hidden, hidden],
        batch_size: batch,
        buffer_capacity: FILL,
        warmup_steps: batch,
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

fn ddpg_config(hidden: usize, batch: usize) -> DdpgConfig {
    DdpgConfig {
        hidden: vec![hidden, hidden],
        batch_size: batch,
        buffer_capacity: FILL,
        warmup_steps: batch,
        seed: 7,
        ..DdpgConfig::default()
    }
}

fn ddpg(obs_dim: usize, act_dim: usize, hidden: usize, batch: usize) -> Ddpg {
    let cfg = ddpg_config(hidden, batch);
    let mut d = Ddpg::new(obs_dim, &vec![-1.0; act_dim], &vec![1.0; act_dim], cfg).unwrap();
    fill(&mut d, obs_dim, act_dim, 11);
    for _ in 0..3 {
        d.gradient_step().unwrap();
    }
    d
}

/// TD3 at its defaults on DDPG's settings; its step alternates with and without the (delayed) actor, so a
/// timed step is the mean of the two, as Stable-Baselines3's.
fn td3(obs_dim: usize, act_dim: usize, hidden: usize, batch: usize) -> Td3 {
    let cfg = Td3Config {
        ddpg: ddpg_config(hidden, batch),
        ..Td3Config::default()
    };
    let mut d = Td3::new(obs_dim, &vec![-1.0; act_dim], &vec![1.0; act_dim], cfg).unwrap();
    fill(&mut d, obs_dim, act_dim, 11);
    for _ in 0..3 {
        d.gradient_step().unwrap();
    }
    d
}

/// (name, obs, act, hidden): the paper's MuJoCo size (Hopper/Walker-like 17-D, 6-D actions) and sparse-reach.
const SIZES: [(&str, usize, usize, usize); 2] = [
    ("paper_17x6_h256", 17, 6, 256),
    ("sparse_reach_4x2_h64", 4, 2, 64),
];

fn bench(c: &mut Criterion) {
    for (name, o, a, h) in SIZES {
        let mut s = sac(o, a, h, BATCH);
        c.bench_function(&format!("sac_gradient_step_{name}"), |b| {
            b.iter(|| black_box(s.gradient_step().unwrap()))
        });
        let state: Vec<f64> = (0..o).map(|i| (0.3 * i as f64).sin()).collect();
        c.bench_function(&format!("sac_act_deterministic_{name}"), |b| {
            b.iter(|| black_box(s.act_deterministic(black_box(&state)).unwrap()))
        });
        let mut d = ddpg(o, a, h, BATCH);
        c.bench_function(&format!("ddpg_gradient_step_{name}"), |b| {
            b.iter(|| black_box(d.gradient_step().unwrap()))
        });
        let mut t = td3(o, a, h, BATCH);
        c.bench_function(&format!("td3_gradient_step_{name}"), |b| {
            b.iter(|| black_box(t.gradient_step().unwrap()))
        });
    }
    // The tables' sparse-reach minibatch.
    let mut s = sac(4, 2, 64, 64);
    c.bench_function("sac_gradient_step_sparse_reach_4x2_h64_batch64", |b| {
        b.iter(|| black_box(s.gradient_step().unwrap()))
    });
    let mut d = ddpg(4, 2, 64, 64);
    c.bench_function("ddpg_gradient_step_sparse_reach_4x2_h64_batch64", |b| {
        b.iter(|| black_box(d.gradient_step().unwrap()))
    });
    let mut t = td3(4, 2, 64, 64);
    c.bench_function("td3_gradient_step_sparse_reach_4x2_h64_batch64", |b| {
        b.iter(|| black_box(t.gradient_step().unwrap()))
    });
}

/// One on-policy update on a full rollout (the rollout's collection is not timed).
fn on_policy(c: &mut Criterion) {
    const ROLLOUT: usize = 1000;
    fn time_updates<A: Agent>(
        agent: &mut A,
        obs_dim: usize,
        act_dim: usize,
        iters: u64,
        learn: fn(&mut A),
    ) -> Duration {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut total = Duration::ZERO;
        for _ in 0..iters {
            for i in 0..ROLLOUT {
                let obs: Vec<f64> = (0..obs_dim).map(|_| rng.random_range(-1.0..1.0)).collect();
                let action = agent.select_action(&obs).unwrap();
                let t = Transition {
                    obs,
                    action,
                    reward: rng.random_range(-1.0..1.0),
                    next_obs: (0..obs_dim).map(|_| rng.random_range(-1.0..1.0)).collect(),
                    terminated: i % 97 == 96,
                    truncated: i % 200 == 199,
                    guided: false,
                };
                assert_eq!(t.action.len(), act_dim);
                agent.observe(&t).unwrap();
            }
            let start = Instant::now();
            learn(agent);
            total += start.elapsed();
        }
        total
    }
    let mut g = c.benchmark_group("on_policy_update_rollout1000");
    g.sample_size(10);
    for (name, o, a, h) in SIZES {
        let low = vec![-1.0; a];
        let high = vec![1.0; a];
        let cfg = VpgConfig {
            hidden: vec![h, h],
            rollout_steps: ROLLOUT,
            seed: 7,
            ..VpgConfig::default()
        };
        let mut vpg = Vpg::new(o, &low, &high, cfg).unwrap();
        g.bench_function(format!("vpg_{name}"), |b| {
            b.iter_custom(|iters| {
                time_updates(&mut vpg, o, a, iters, |v| {
                    black_box(v.learn().unwrap());
                })
            })
        });
        let cfg = PpoConfig {
            hidden: vec![h, h],
            rollout_steps: ROLLOUT,
            seed: 7,
            ..PpoConfig::default()
        };
        let mut ppo = Ppo::new(o, &low, &high, cfg).unwrap();
        g.bench_function(format!("ppo_{name}"), |b| {
            b.iter_custom(|iters| {
                time_updates(&mut ppo, o, a, iters, |p| {
                    black_box(p.learn().unwrap());
                })
            })
        });
    }
    g.finish();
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

/// The matmuls of one SAC gradient step alone, at the shapes and operand layouts of the host path
/// (`tag_agents`' `host.rs`), on the product it runs (`kernels::matmul`: gemm, or the blocked kernel where it
/// takes the product) and on preallocated buffers: the step's arithmetic floor on this core, against which the
/// whole step's time is read (what is left is element-wise work, copies and sampling).
fn sac_step_matmuls(c: &mut Criterion) {
    /// (m, n, k, lhs strides, rhs strides) of one product dst = A · B, dst row-major.
    type Product = (usize, usize, usize, (usize, usize), (usize, usize));
    fn forward(sizes: &[usize], rows: usize, out: &mut Vec<Product>) {
        for l in 0..sizes.len() - 1 {
            let (fan_in, fan_out) = (sizes[l], sizes[l + 1]);
            out.push((rows, fan_out, fan_in, (fan_in, 1), (1, fan_in)));
        }
    }
    /// `input`: how many of the first layer's input columns get a gradient (none: `None`).
    fn backward(
        sizes: &[usize],
        rows: usize,
        grads: bool,
        input: Option<usize>,
        out: &mut Vec<Product>,
    ) {
        for l in (0..sizes.len() - 1).rev() {
            let (fan_in, fan_out) = (sizes[l], sizes[l + 1]);
            if grads {
                out.push((fan_out, fan_in, rows, (1, fan_out), (fan_in, 1)));
            }
            match (l, input) {
                (0, None) => {}
                (0, Some(cols)) => out.push((rows, cols, fan_out, (fan_out, 1), (fan_in, 1))),
                _ => out.push((rows, fan_in, fan_out, (fan_out, 1), (fan_in, 1))),
            }
        }
    }
    for (name, o, a, h) in SIZES {
        for batch in [BATCH, 64] {
            if name.starts_with("paper") && batch != BATCH {
                continue;
            }
            let actor = [o, h, h, 2 * a];
            let critic = [o + a, h, h, 1];
            let mut p = Vec::new();
            // Critic target: actor and both target critics on s′.
            forward(&actor, batch, &mut p);
            forward(&critic, batch, &mut p);
            forward(&critic, batch, &mut p);
            // Critic loss: both critics forward and backward to their parameters.
            for _ in 0..2 {
                forward(&critic, batch, &mut p);
                backward(&critic, batch, true, None, &mut p);
            }
            // Actor loss: actor and both critics on s, each critic back to its action columns on the rows
            // where it is the smaller (half of them, on random nets), the actor to its parameters.
            forward(&actor, batch, &mut p);
            forward(&critic, batch, &mut p);
            forward(&critic, batch, &mut p);
            backward(&critic, batch / 2, false, Some(a), &mut p);
            backward(&critic, batch - batch / 2, false, Some(a), &mut p);
            backward(&actor, batch, true, None, &mut p);
            // One buffer per operand, shared by every product: each product finds its operands in cache, so
            // this is the floor of the step's matmuls (the step itself reads some of its operands cold).
            let mut rng = ChaCha8Rng::seed_from_u64(3);
            let mut v = |len: usize| -> Vec<f32> {
                (0..len).map(|_| rng.random_range(-1.0..1.0)).collect()
            };
            let most = |f: fn(&Product) -> usize| p.iter().map(f).max().unwrap_or(0);
            let x = v(most(|q| q.0 * q.2));
            let y = v(most(|q| q.2 * q.1));
            let mut d = vec![0.0f32; most(|q| q.0 * q.1)];
            let label = if batch == BATCH {
                format!("anchor_sac_step_matmuls_{name}")
            } else {
                format!("anchor_sac_step_matmuls_{name}_batch{batch}")
            };
            c.bench_function(&label, |bch| {
                bch.iter(|| {
                    for &(m, n, k, sa, sb) in &p {
                        tag_agents::kernels::matmul((m, n, k), &mut d[..m * n], &x, sa, &y, sb);
                    }
                    black_box(&d);
                })
            });
        }
    }
}

criterion_group!(benches, bench, on_policy, anchors, sac_step_matmuls);
criterion_main!(benches);
