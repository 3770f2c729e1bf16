//! One criterion bench per vector evolution operator on a 17-dim observation (HalfCheetah-v5's),
//! and the whole `paper` stage-5 chain. Goal: each operator ≤ 1 µs. Results in docs/performance.md.
use criterion::{Criterion, criterion_group, criterion_main};
use rand::SeedableRng;
use rand::rngs::StdRng;
use serl_envs::{Env, Obs, make};
use serl_evolutions::vector::{
    AddSensors, LinearMap, OfficialPhysics, PairMode, RemoveSensors, Rotate, UnitScale,
};
use serl_evolutions::{Context, Evolution, Layout, Schedule, StagedEnv};
use std::hint::black_box;

fn ops(c: &mut Criterion) {
    let mut env = make("HalfCheetah-v5").unwrap();
    env.reset(Some(0)).unwrap();
    let l = Layout::of_env(env.as_ref());
    assert_eq!(l.dim(), 17);
    let mut rng = StdRng::seed_from_u64(0);
    let mut ops: Vec<Box<dyn Evolution>> = vec![
        Box::new(RemoveSensors::new(&l, &["qpos/bshin".into(), "qvel/bshin".into()]).unwrap()),
        Box::new(AddSensors::new(&l, env.sensor_panel(), &["xpos/fshin".into()]).unwrap()),
        Box::new(Rotate::new(&l, 30.0, 5.0, 1.0, &PairMode::Physical, &mut rng).unwrap()),
        Box::new(Rotate::new(&l, 30.0, 5.0, 1.0, &PairMode::Consecutive, &mut rng).unwrap()),
        Box::new(LinearMap::new(&l, None, 0.01, 10.0, &mut rng).unwrap()),
        Box::new(UnitScale::new(&l, &[("*".into(), 3.281)]).unwrap()),
        Box::new(OfficialPhysics::new(&l, &l, "HalfCheetah-v5", 4).unwrap()),
    ];
    let x = Obs::Vector((0..17).map(|i| i as f64 * 0.1 - 0.8).collect());
    let mut g = c.benchmark_group("vector_op_17");
    for (k, op) in ops.iter_mut().enumerate() {
        let name = format!("{}_{k}", op.kind());
        g.bench_function(name, |b| {
            b.iter(|| {
                black_box(
                    op.apply(
                        black_box(&x),
                        Context {
                            env: env.as_ref(),
                            raw: &x,
                        },
                        &mut rng,
                    )
                    .unwrap(),
                )
            })
        });
    }
    g.finish();
}

fn chain(c: &mut Criterion) {
    let env = make("HalfCheetah-v5").unwrap();
    let sched = Schedule::named("paper", env.as_ref()).unwrap();
    let chain = sched.build(env.as_ref(), 0).unwrap();
    let mut staged = StagedEnv::new(env, chain, 5, 0).unwrap();
    let mut raw = make("HalfCheetah-v5").unwrap();
    staged.reset(Some(0)).unwrap();
    raw.reset(Some(0)).unwrap();
    let a = serl_envs::Action::Continuous(vec![0.1; 6]);
    let mut g = c.benchmark_group("staged_env_step");
    fn step(env: &mut dyn Env, a: &serl_envs::Action) -> f64 {
        let s = env.step(a).unwrap();
        if s.done() {
            env.reset(None).unwrap();
        }
        s.reward
    }
    g.bench_function("halfcheetah_raw", |b| {
        b.iter(|| black_box(step(raw.as_mut(), &a)))
    });
    g.bench_function("halfcheetah_paper_stage5", |b| {
        b.iter(|| black_box(step(&mut staged, &a)))
    });
    g.finish();
}

criterion_group!(benches, ops, chain);
criterion_main!(benches);
