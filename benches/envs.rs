//! Env-step throughput per task (random actions, resets included), the arcade games per frame and
//! behind the ALE stack (AtariPreprocessing 84², 4 stacked frames: 4 frames per agent step), and
//! the vector env on one and two worker threads. `cargo bench --bench envs`; figures are recorded
//! in docs/performance.md and docs/games/README.md.
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rand::SeedableRng;
use rand::rngs::StdRng;
use serl_envs::vector::{AutoresetMode, VectorEnv};
use serl_envs::wrappers::{AtariConfig, AtariPreprocessing, FrameStackObservation};
use serl_envs::{Action, Env, Kwargs, make};
use std::hint::black_box;

const STEPS: u64 = 1000;

fn tasks(c: &mut Criterion) {
    let mut g = c.benchmark_group("env_step");
    g.throughput(Throughput::Elements(STEPS));
    g.sample_size(20);
    for id in ["Hopper-v5", "HalfCheetah-v5", "Walker2d-v5", "Ant-v5"] {
        let mut env = make(id).unwrap();
        let space = env.action_space().clone();
        let mut rng = StdRng::seed_from_u64(0);
        env.reset(Some(0)).unwrap();
        g.bench_function(id, |b| {
            b.iter(|| {
                for _ in 0..STEPS {
                    let s = env.step(&space.sample_action(&mut rng)).unwrap();
                    if s.done() {
                        env.reset(None).unwrap();
                    }
                    black_box(s.reward);
                }
            })
        });
    }
    g.finish();
}

/// `STEPS` random steps of `env`, resetting at episode ends.
fn run(env: &mut dyn Env, rng: &mut StdRng) {
    let space = env.action_space().clone();
    for _ in 0..STEPS {
        let s = env.step(&space.sample_action(rng)).unwrap();
        if s.done() {
            env.reset(None).unwrap();
        }
        black_box(s.reward);
    }
}

fn games(c: &mut Criterion) {
    let mut g = c.benchmark_group("arcade");
    g.throughput(Throughput::Elements(STEPS));
    g.sample_size(10);
    for id in ["pong", "freeway", "bankheist", "roadrunner"] {
        let mut rng = StdRng::seed_from_u64(0);
        let mut env = make(id).unwrap();
        env.reset(Some(0)).unwrap();
        g.bench_function(format!("{id}_frames"), |b| {
            b.iter(|| run(env.as_mut(), &mut rng))
        });
        let inner = AtariPreprocessing::new(make(id).unwrap(), AtariConfig::default()).unwrap();
        let mut stack = FrameStackObservation::new(inner, 4).unwrap();
        stack.reset(Some(0)).unwrap();
        g.bench_function(format!("{id}_ale_agent_steps"), |b| {
            b.iter(|| run(&mut stack, &mut rng))
        });
    }
    g.finish();
}

fn vector(c: &mut Criterion) {
    let mut g = c.benchmark_group("vector_env_hopper_16_envs");
    g.throughput(Throughput::Elements(16 * 100));
    g.sample_size(20);
    for workers in [1, 2] {
        let mut v = VectorEnv::make(
            "Hopper-v5",
            &Kwargs::new(),
            16,
            workers,
            AutoresetMode::NextStep,
        )
        .unwrap();
        let space = v.single_action_space().clone();
        let mut rng = StdRng::seed_from_u64(0);
        v.reset(Some(0)).unwrap();
        g.bench_function(format!("{workers}_workers"), |b| {
            b.iter(|| {
                for _ in 0..100 {
                    let actions: Vec<Action> =
                        (0..16).map(|_| space.sample_action(&mut rng)).collect();
                    black_box(v.step(&actions).unwrap());
                }
            })
        });
    }
    g.finish();
}

criterion_group!(benches, tasks, games, vector);
criterion_main!(benches);
