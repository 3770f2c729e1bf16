//! The learning loops at the paper preset's shapes, so that a regression in any of them shows:
//! TD3+BC (Hopper: obs 11, act 3, twin 256-256 critics and a 256-256 actor, batch 256; plain and
//! with Lapse's smoothing term), the reconstruction cGAN (64-64 generator and discriminator,
//! batch 256) and one PPO iteration (2,048 Hopper steps, 10 epochs of 32 minibatches). Each
//! sample runs a short training from scratch; the per-iteration cost is the time over the
//! iterations (setup included, which is small against them). `cargo bench --bench learning`.
use criterion::{Criterion, criterion_group, criterion_main};
use serl_algos::backbones::ppo::{self, PpoConfig};
use serl_algos::backbones::td3_bc::{self, Td3BcConfig, Transitions};
use serl_algos::lapse::offline::lapse_td3_bc;
use serl_algos::lapse::reconstruction::{self, ReconConfig};
use serl_envs::Kwargs;
use std::hint::black_box;
use std::time::Duration;

/// 5,000 deterministic pseudo-random Hopper-shaped transitions.
fn transitions() -> Transitions {
    let (n, od, ad) = (5000, 11, 3);
    let v = |k: usize, scale: f32| -> Vec<f32> {
        (0..k)
            .map(|i| (((i * 2654435761) % 1000) as f32 / 500.0 - 1.0) * scale)
            .collect()
    };
    Transitions {
        obs_dim: od,
        act_dim: ad,
        obs: v(n * od, 2.0),
        actions: v(n * ad + 7, 1.0)[7..].to_vec(),
        rewards: v(n + 3, 3.0)[3..].to_vec(),
        next_obs: v(n * od + 11, 2.0)[11..].to_vec(),
        terminals: (0..n)
            .map(|i| if i % 500 == 499 { 1.0 } else { 0.0 })
            .collect(),
    }
}

fn td3_bc_iterations(c: &mut Criterion) {
    let data = transitions();
    let mut g = c.benchmark_group("td3_bc_100_iterations");
    g.sample_size(10).measurement_time(Duration::from_secs(20));
    for (name, base) in [
        ("plain", Td3BcConfig::default()),
        ("lapse_smoothing", lapse_td3_bc()),
        // The `paper` preset's β = 0: behaviour cloning + smoothing, no critic trained.
        (
            "lapse_bc_alpha0",
            Td3BcConfig {
                alpha: 0.0,
                ..lapse_td3_bc()
            },
        ),
    ] {
        let cfg = Td3BcConfig {
            iterations: 100,
            ..base
        };
        g.bench_function(name, |b| {
            b.iter(|| black_box(td3_bc::train(&data, 1.0, &cfg, 100, &mut |_| {}).unwrap()))
        });
    }
    g.finish();
}

fn cgan_iterations(c: &mut Criterion) {
    let (n, nd, od) = (5000, 12, 11);
    let new: Vec<f64> = (0..n * nd)
        .map(|i| ((i * 7919) % 997) as f64 / 500.0 - 1.0)
        .collect();
    let old: Vec<f64> = (0..n * od)
        .map(|i| ((i * 104729) % 991) as f64 / 500.0 - 1.0)
        .collect();
    let cfg = ReconConfig {
        iterations: 100,
        batch_size: 256,
        ..ReconConfig::default()
    };
    let mut g = c.benchmark_group("cgan_100_iterations");
    g.sample_size(10).measurement_time(Duration::from_secs(15));
    g.bench_function("64-64_batch256", |b| {
        b.iter(|| {
            black_box(reconstruction::train(&new, &old, nd, od, &cfg, 100, &mut |_| {}).unwrap())
        })
    });
    g.finish();
}

fn ppo_iteration(c: &mut Criterion) {
    let cfg = PpoConfig {
        total_steps: 2048,
        ..PpoConfig::default()
    };
    let mut g = c.benchmark_group("ppo_one_iteration");
    g.sample_size(10).measurement_time(Duration::from_secs(20));
    g.bench_function("hopper_2048_steps", |b| {
        b.iter(|| black_box(ppo::train("Hopper-v5", &Kwargs::new(), &cfg, &mut |_| {}).unwrap()))
    });
    g.finish();
}

criterion_group!(benches, td3_bc_iterations, cgan_iterations, ppo_iteration);
criterion_main!(benches);
