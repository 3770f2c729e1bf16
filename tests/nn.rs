//! Networks: shapes, orthogonal init, IBP soundness (brute force) and tightness, versioned
//! checkpoints (bit-exact round trip, refusal of mismatches), and a gradient step that learns.
use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Tensor, TensorData};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serl_algos::nn::{Activation, Bounds, MlpConfig, device, load_mlp, save_mlp};

fn tmp(name: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("serl-bench-nn-{}-{name}", std::process::id()))
}

#[test]
fn shapes_and_orthogonal_init() {
    let dev = device();
    let cfg = MlpConfig::new(vec![11, 64, 64, 3], Activation::Tanh).orthogonal(0.01);
    let mlp = cfg.init(&dev, &mut rand::SeedableRng::seed_from_u64(0));
    assert_eq!(mlp.sizes(), vec![11, 64, 64, 3]);
    let y = mlp.forward(Tensor::<2>::zeros([5, 11], &dev));
    assert_eq!(y.dims(), [5, 3]);
    let w = mlp.weights();
    // Hidden 64×64 layer: WᵀW = 2 I (gain √2); biases zero; output gain 0.01.
    let (w1, b1) = &w[1];
    for a in 0..64 {
        for c in 0..64 {
            let dot: f64 = (0..64)
                .map(|i| w1[i * 64 + a] as f64 * w1[i * 64 + c] as f64)
                .sum();
            let want = if a == c { 2.0 } else { 0.0 };
            assert!((dot - want).abs() < 1e-4, "column {a}·{c} = {dot}");
        }
    }
    assert!(b1.iter().all(|b| *b == 0.0));
    let out_norm: f64 = w[2]
        .0
        .iter()
        .map(|v| (*v as f64).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(out_norm < 0.05, "output layer gain 0.01: norm {out_norm}");
}

#[test]
fn ibp_bounds_contain_every_sampled_output() {
    let dev = device();
    let mut rng = StdRng::seed_from_u64(0);
    for act in [Activation::Tanh, Activation::Relu] {
        let mlp = MlpConfig::new(vec![6, 32, 32, 4], act)
            .init(&dev, &mut rand::SeedableRng::seed_from_u64(0));
        for trial in 0..5 {
            let x: Vec<f64> = (0..6).map(|_| rng.random_range(-2.0..2.0)).collect();
            let eps = [0.001, 0.01, 0.05, 0.1, 0.3][trial];
            let b = mlp.ibp(&Bounds::ball(&x, eps));
            for _ in 0..400 {
                // Include the box's corners, where extremes of a linear layer lie.
                let s: Vec<f32> = x
                    .iter()
                    .map(|c| {
                        (c + eps
                            * if rng.random::<bool>() {
                                rng.random_range(-1.0..=1.0)
                            } else if rng.random::<bool>() {
                                1.0
                            } else {
                                -1.0
                            }) as f32
                    })
                    .collect();
                let y = mlp.forward_one(&s, &dev);
                for (j, (&v, (&lo, &hi))) in y.iter().zip(b.lower.iter().zip(&b.upper)).enumerate()
                {
                    let tol = 1e-5 * (1.0 + hi.abs().max(lo.abs()));
                    let v = v as f64;
                    assert!(
                        v >= lo - tol && v <= hi + tol,
                        "{act:?} eps {eps}: y[{j}] = {v} outside [{lo}, {hi}]"
                    );
                }
            }
            assert!(b.lower.iter().zip(&b.upper).all(|(l, u)| l <= u));
        }
    }
}

#[test]
fn ibp_is_tight_for_a_single_linear_layer() {
    let dev = device();
    let mlp = MlpConfig::new(vec![5, 3], Activation::Relu)
        .init(&dev, &mut rand::SeedableRng::seed_from_u64(0));
    let (w, _) = &mlp.weights()[0];
    let x = [0.3, -0.2, 0.5, 1.0, -1.5];
    let eps = 0.25;
    let b = mlp.ibp(&Bounds::ball(&x, eps));
    for j in 0..3 {
        // The corner x + eps·sign(W[:, j]) reaches the upper bound, the opposite corner the lower.
        let up: Vec<f32> = (0..5)
            .map(|i| (x[i] + eps * (w[i * 3 + j] as f64).signum()) as f32)
            .collect();
        let lo: Vec<f32> = (0..5)
            .map(|i| (x[i] - eps * (w[i * 3 + j] as f64).signum()) as f32)
            .collect();
        let (yu, yl) = (
            mlp.forward_one(&up, &dev)[j] as f64,
            mlp.forward_one(&lo, &dev)[j] as f64,
        );
        assert!(
            (yu - b.upper[j]).abs() < 1e-5,
            "upper {j}: reached {yu}, bound {}",
            b.upper[j]
        );
        assert!(
            (yl - b.lower[j]).abs() < 1e-5,
            "lower {j}: reached {yl}, bound {}",
            b.lower[j]
        );
    }
}

#[test]
fn checkpoints_round_trip_bit_exactly_and_refuse_mismatches() {
    let dev = device();
    let cfg = MlpConfig::new(vec![17, 64, 64, 6], Activation::Tanh).orthogonal(0.01);
    let mlp = cfg.init(&dev, &mut rand::SeedableRng::seed_from_u64(0));
    let p = tmp("policy.mlp");
    save_mlp(&p, "ppo/policy_mean", &cfg, &mlp).unwrap();
    let back = load_mlp(&p, "ppo/policy_mean", &cfg, &dev).unwrap();
    assert_eq!(back.weights(), mlp.weights());
    let x: Vec<f32> = (0..17).map(|i| i as f32 * 0.1).collect();
    assert_eq!(back.forward_one(&x, &dev), mlp.forward_one(&x, &dev));

    let other = MlpConfig::new(vec![11, 64, 64, 3], Activation::Tanh);
    let e = load_mlp(&p, "ppo/policy_mean", &other, &dev)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("holds a 17-64-64-6 Tanh network, this run expects 11-64-64-3 Tanh"),
        "{e}"
    );
    let e = load_mlp(&p, "ppo/value", &cfg, &dev)
        .unwrap_err()
        .to_string();
    assert!(e.contains("expected `ppo/value`"), "{e}");
    // Truncated, corrupt and foreign files.
    let bytes = std::fs::read(&p).unwrap();
    let q = tmp("cut.mlp");
    std::fs::write(&q, &bytes[..bytes.len() - 10]).unwrap();
    assert!(
        load_mlp(&q, "ppo/policy_mean", &cfg, &dev)
            .unwrap_err()
            .to_string()
            .contains("truncated or corrupt")
    );
    std::fs::write(&q, b"PK\x03\x04 something else").unwrap();
    assert!(
        load_mlp(&q, "ppo/policy_mean", &cfg, &dev)
            .unwrap_err()
            .to_string()
            .contains("bad magic")
    );
    let mut v = bytes.clone();
    let s = String::from_utf8_lossy(&v[12..40]).to_string();
    assert!(s.contains("\"version\":1"), "{s}");
    let at = v.windows(11).position(|w| w == b"\"version\":1").unwrap() + 10;
    v[at] = b'7';
    std::fs::write(&q, &v).unwrap();
    let e = load_mlp(&q, "ppo/policy_mean", &cfg, &dev)
        .unwrap_err()
        .to_string();
    assert!(e.contains("format version 7"), "{e}");
    assert!(
        load_mlp(&tmp("missing.mlp"), "x", &cfg, &dev)
            .unwrap_err()
            .to_string()
            .contains("cannot read")
    );
}

#[test]
fn adam_steps_fit_a_function_and_inference_needs_no_autodiff() {
    let dev = device().autodiff();
    let cfg = MlpConfig::new(vec![1, 32, 32, 1], Activation::Tanh);
    let mut mlp = cfg.init(&dev, &mut rand::SeedableRng::seed_from_u64(0));
    let mut opt = AdamConfig::new().init();
    let xs: Vec<f32> = (0..64).map(|i| -3.0 + 6.0 * i as f32 / 63.0).collect();
    let ys: Vec<f32> = xs.iter().map(|x| x.sin()).collect();
    let x = Tensor::<2>::from_data(TensorData::new(xs.clone(), [64, 1]), &dev);
    let y = Tensor::<2>::from_data(TensorData::new(ys, [64, 1]), &dev);
    let loss_of = |m: &serl_algos::nn::Mlp| {
        let d = m.forward(x.clone()) - y.clone();
        (d.clone() * d).mean()
    };
    let first: f32 = loss_of(&mlp).into_scalar();
    for _ in 0..300 {
        let loss = loss_of(&mlp);
        let grads = GradientsParams::from_grads(loss.backward(), &mlp);
        mlp = opt.step(3e-3, mlp, grads);
    }
    let last: f32 = loss_of(&mlp).into_scalar();
    assert!(last < first / 5.0, "loss {first} -> {last}");
    // Acting: the same weights without the autodiff graph.
    let plain = mlp.valid();
    let a = plain.forward_one(&[0.5], &device());
    assert!((a[0] - 0.5f32.sin()).abs() < 0.2, "{a:?}");
}
