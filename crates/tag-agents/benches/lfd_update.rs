//! One gradient step of each learning-from-demonstration baseline beside SAC's, at the sparse-reach size the
//! tables use (4-D states, 2-D actions, 64-64 networks, batch 64; discriminators 64-64 on 64 + 64 rows), on a
//! replay of uniform transitions and the committed L = 10 demonstrations.
//!
//! `RAYON_NUM_THREADS=1 cargo bench -p tag-agents --bench lfd_update` (figures in `docs/performance.md`).

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tag_agents::{
    AdversarialConfig, AdversarialCore, Agent, Bottleneck, DiscriminatorConfig, OffPolicy,
    OffPolicyCore, Sac, SacConfig, SacFd, SacFdConfig, Transition,
};
use tag_envs::Demonstrations;

const FILL: usize = 10_000;

fn fill<C: OffPolicyCore>(mut agent: OffPolicy<C>) -> OffPolicy<C> {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut v = |n: usize| -> Vec<f64> { (0..n).map(|_| rng.random_range(-1.0..1.0)).collect() };
    for i in 0..FILL {
        let t = Transition {
            obs: v(4),
            action: v(2),
            reward: v(1)[0],
            next_obs: v(4),
            terminated: i % 97 == 0,
            truncated: false,
            guided: false,
        };
        agent.observe(&t).unwrap();
    }
    for _ in 0..3 {
        agent.gradient_step().unwrap();
    }
    agent
}

fn sac_cfg() -> SacConfig {
    SacConfig {
        hidden: vec![64, 64],
        batch_size: 64,
        buffer_capacity: FILL,
        warmup_steps: 64,
        seed: 7,
        ..SacConfig::default()
    }
}

fn bench(c: &mut Criterion) {
    let demos = Demonstrations::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/demos/sparse-reach-L10.jsonl"),
    )
    .unwrap();
    let (low, high) = ([-1.0; 2], [1.0; 2]);
    let mut sac = fill(Sac::new(4, &low, &high, sac_cfg()).unwrap());
    c.bench_function("sac_gradient_step_sparse_reach_4x2_h64_b64", |b| {
        b.iter(|| black_box(sac.gradient_step().unwrap()))
    });
    let cfg = SacFdConfig {
        sac: sac_cfg(),
        ..SacFdConfig::default()
    };
    let mut fd = fill(SacFd::new(4, &low, &high, cfg, &demos).unwrap());
    c.bench_function("sacfd_gradient_step_sparse_reach_4x2_h64_b64", |b| {
        b.iter(|| black_box(fd.gradient_step().unwrap()))
    });
    for (name, kind) in [
        ("gail_sac", Bottleneck::None),
        ("vail_sac", Bottleneck::Variational),
    ] {
        let cfg = AdversarialConfig {
            sac: sac_cfg(),
            disc: DiscriminatorConfig {
                hidden: vec![64, 64],
                batch_size: 64,
                ..DiscriminatorConfig::default()
            },
        };
        let mut a = fill(AdversarialCore::learner(kind, 4, &low, &high, cfg, &demos).unwrap());
        c.bench_function(
            &format!("{name}_gradient_step_sparse_reach_4x2_h64_b64"),
            |b| b.iter(|| black_box(a.gradient_step().unwrap())),
        );
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
