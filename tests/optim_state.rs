//! Optimiser-state checkpoints: a network and its Adam state saved after some steps and loaded
//! back take exactly the steps the uninterrupted run takes; without the saved state they do not;
//! foreign, corrupt or mismatched files are refused.
use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Tensor, TensorData};
use rand::SeedableRng;
use rand::rngs::StdRng;
use serl_algos::nn::{
    Activation, Mlp, MlpConfig, device, load_mlp, load_optimizer, save_mlp, save_optimizer,
};

fn batch(k: usize) -> (Tensor<2>, Tensor<2>) {
    let d = device().autodiff();
    let x: Vec<f32> = (0..32 * 4)
        .map(|i| ((i * 7 + k * 13) % 17) as f32 / 17.0 - 0.5)
        .collect();
    let y: Vec<f32> = x
        .chunks(4)
        .map(|r| r[0] * 2.0 - r[1] + r[2] * r[3])
        .collect();
    (
        Tensor::from_data(TensorData::new(x, [32, 4]), &d),
        Tensor::from_data(TensorData::new(y, [32, 1]), &d),
    )
}

fn step(net: Mlp, opt: &mut ModuleOptimizer, k: usize) -> Mlp {
    let (x, y) = batch(k);
    let loss = (net.forward(x) - y).powi_scalar(2).mean();
    let grads = GradientsParams::from_grads(loss.backward(), &net);
    opt.step(1e-2, net, grads)
}

fn weights(net: &Mlp) -> Vec<(Vec<f32>, Vec<f32>)> {
    net.valid().weights()
}

#[test]
fn a_resumed_optimiser_takes_the_same_steps() {
    let cfg = MlpConfig::new(vec![4, 16, 16, 1], Activation::Tanh);
    let mut net = cfg.init(&device().autodiff(), &mut StdRng::seed_from_u64(0));
    let mut opt = AdamConfig::new().init();
    for k in 0..5 {
        net = step(net, &mut opt, k);
    }
    let dir = std::env::temp_dir().join(format!("serl-bench-optim-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    save_mlp(&dir.join("net.mlp"), "test/net", &cfg, &net.valid()).unwrap();
    save_optimizer(&dir.join("net.optim"), "test/net", &opt, &net.param_ids()).unwrap();
    // The uninterrupted run.
    let mut a = net.clone();
    for k in 5..10 {
        a = step(a, &mut opt, k);
    }
    // Resumed from the files.
    let loaded = load_mlp(&dir.join("net.mlp"), "test/net", &cfg, &device().autodiff()).unwrap();
    let n = loaded.param_ids().len();
    let (mut opt2, ids) = load_optimizer(
        &dir.join("net.optim"),
        "test/net",
        AdamConfig::new().init(),
        n,
    )
    .unwrap();
    let mut b = loaded.with_param_ids(&ids).unwrap();
    for k in 5..10 {
        b = step(b, &mut opt2, k);
    }
    assert_eq!(weights(&a), weights(&b), "resumed steps differ");
    // A fresh optimiser (no saved moments) takes other steps.
    let mut c = load_mlp(&dir.join("net.mlp"), "test/net", &cfg, &device().autodiff()).unwrap();
    let mut fresh = AdamConfig::new().init();
    for k in 5..10 {
        c = step(c, &mut fresh, k);
    }
    assert_ne!(weights(&a), weights(&c));
    // Refusals.
    let fresh = || AdamConfig::new().init();
    let e = load_optimizer(&dir.join("net.optim"), "other/net", fresh(), n)
        .err()
        .unwrap();
    assert!(e.to_string().contains("other/net"), "{e}");
    let e = load_optimizer(&dir.join("net.optim"), "test/net", fresh(), n + 2)
        .err()
        .unwrap();
    assert!(e.to_string().contains("parameters"), "{e}");
    let e = load_optimizer(&dir.join("net.mlp"), "test/net", fresh(), n)
        .err()
        .unwrap();
    assert!(e.to_string().contains("magic"), "{e}");
    let mut bytes = std::fs::read(dir.join("net.optim")).unwrap();
    bytes.truncate(bytes.len() / 2);
    std::fs::write(dir.join("cut.optim"), bytes).unwrap();
    assert!(load_optimizer(&dir.join("cut.optim"), "test/net", fresh(), n).is_err());
    assert!(
        cfg.init(&device(), &mut StdRng::seed_from_u64(1))
            .with_param_ids(&ids[..2])
            .is_err()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The plain-buffer engine's Adam ([`serl_algos::nn::save_adam`]): saved after three steps and
/// loaded back, it takes bit for bit the steps of the optimiser never saved; a file for other
/// shapes or of another kind is refused.
#[test]
fn a_resumed_dense_adam_takes_the_same_steps() {
    use serl_algos::nn::{Adam, Dense, load_adam, save_adam};
    let mlp = MlpConfig::new(vec![4, 8, 1], Activation::Tanh)
        .init(&device(), &mut StdRng::seed_from_u64(2));
    let mut net = Dense::from_mlp(&mlp);
    let mut grads = net.zeros_like();
    let mut opt = Adam::new(&net);
    let step = |net: &mut Dense, opt: &mut Adam, grads: &mut Dense, k: usize| {
        grads.params_mut().enumerate().for_each(|(t, g)| {
            g.iter_mut()
                .enumerate()
                .for_each(|(i, x)| *x = ((i * 5 + t * 3 + k * 7) % 11) as f32 / 11.0 - 0.5)
        });
        opt.step(1e-2, net, grads);
    };
    for k in 0..3 {
        step(&mut net, &mut opt, &mut grads, k);
    }
    let dir = std::env::temp_dir().join(format!("serl-adam-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("q.adam");
    save_adam(&path, "test/q", &opt).unwrap();
    let lengths: Vec<usize> = net.params().map(Vec::len).collect();
    let mut resumed = load_adam(&path, "test/q", &lengths).unwrap();
    let mut net2 = net.clone();
    let mut fresh = Adam::new(&net);
    let mut net3 = net.clone();
    for k in 3..6 {
        step(&mut net, &mut opt, &mut grads, k);
        step(&mut net2, &mut resumed, &mut grads, k);
        step(&mut net3, &mut fresh, &mut grads, k);
    }
    assert_eq!(net, net2, "a resumed Adam takes the same steps");
    assert_ne!(net, net3, "without the saved moments the steps differ");
    let other = load_adam(&path, "test/other", &lengths)
        .unwrap_err()
        .to_string();
    assert!(other.contains("expected `test/other`"), "{other}");
    let shapes = load_adam(&path, "test/q", &[1, 2]).unwrap_err().to_string();
    assert!(shapes.contains("lengths"), "{shapes}");
    std::fs::remove_dir_all(&dir).ok();
}
