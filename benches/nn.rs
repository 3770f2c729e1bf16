//! Network speed: one Adam update of an MLP (11-64-64-3 tanh, batch 64; 17-256-256-6 relu,
//! batch 256) and batch-1 inference without autodiff. `cargo bench --bench nn`.
use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Tensor, TensorData};
use criterion::{Criterion, criterion_group, criterion_main};
use serl_algos::nn::{Activation, MlpConfig, device};
use std::hint::black_box;

fn update(c: &mut Criterion) {
    let mut g = c.benchmark_group("mlp_adam_update");
    for (sizes, act, batch) in [
        (vec![11, 64, 64, 3], Activation::Tanh, 64),
        (vec![17, 256, 256, 6], Activation::Relu, 256),
    ] {
        let dev = device().autodiff();
        let (i, o) = (sizes[0], *sizes.last().unwrap());
        let name = format!(
            "{}_batch{batch}",
            sizes
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .join("-")
        );
        let mut mlp =
            Some(MlpConfig::new(sizes, act).init(&dev, &mut rand::SeedableRng::seed_from_u64(0)));
        let mut opt = AdamConfig::new().init();
        let x = Tensor::<2>::from_data(TensorData::new(vec![0.1f32; batch * i], [batch, i]), &dev);
        let y = Tensor::<2>::from_data(TensorData::new(vec![0.2f32; batch * o], [batch, o]), &dev);
        g.bench_function(name, |b| {
            b.iter(|| {
                let m = mlp.take().unwrap();
                let d = m.forward(x.clone()) - y.clone();
                let loss = (d.clone() * d).mean();
                let grads = GradientsParams::from_grads(loss.backward(), &m);
                mlp = Some(opt.step(3e-4, m, grads));
            })
        });
    }
    g.finish();
}

fn inference(c: &mut Criterion) {
    let dev = device();
    let mlp = MlpConfig::new(vec![17, 64, 64, 6], Activation::Tanh)
        .init(
            &device().autodiff(),
            &mut rand::SeedableRng::seed_from_u64(0),
        )
        .valid();
    let x: Vec<f32> = (0..17).map(|i| i as f32 * 0.05).collect();
    c.bench_function("mlp_inference_batch1_17-64-64-6", |b| {
        b.iter(|| black_box(mlp.forward_one(black_box(&x), &dev)))
    });
}

criterion_group!(benches, update, inference);
criterion_main!(benches);
