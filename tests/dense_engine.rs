//! nn::dense, the hand-written engine of the hot loops, against burn's autodiff on the same
//! weights: outputs, parameter and input gradients of a weighted-sum loss, Adam steps, Polyak
//! averaging and the conversion both ways. burn is the reference: the engine must be the same
//! network, trained the same way.
use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Tensor, TensorData};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
mod support;
use serl_algos::nn::{Activation, Adam, Dense, Mlp, MlpConfig, Tape, device};
use support::close;

fn random(n: usize, rng: &mut StdRng) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-1.5f32..1.5)).collect()
}

/// (∂W, ∂b) of one layer.
type LayerGrads = (Vec<f32>, Vec<f32>);

/// burn's gradients of L = Σ y ⊙ c for the input `x` `[rows, in]`: per layer (∂W, ∂b), and ∂x.
fn burn_grads(mlp: &Mlp, x: &[f32], c: &[f32], rows: usize) -> (Vec<LayerGrads>, Vec<f32>) {
    let dev = device().autodiff();
    let sizes = mlp.sizes();
    let net = Mlp::from_weights(&sizes, mlp.activation(), mlp.weights(), &dev);
    let xt =
        Tensor::<2>::from_data(TensorData::new(x.to_vec(), [rows, sizes[0]]), &dev).require_grad();
    let ct = Tensor::<2>::from_data(
        TensorData::new(c.to_vec(), [rows, *sizes.last().unwrap()]),
        &dev,
    );
    let grads = (net.forward(xt.clone()) * ct).sum().backward();
    let vec = |t: Tensor<2>| t.into_data().try_to_vec::<f32>().unwrap();
    let layers = net
        .layers
        .iter()
        .map(|l| {
            let gw = l
                .weight
                .grad(&grads)
                .unwrap()
                .into_data()
                .try_to_vec::<f32>()
                .unwrap();
            let b = l.bias.as_ref().unwrap();
            let gb = b
                .grad(&grads)
                .unwrap()
                .into_data()
                .try_to_vec::<f32>()
                .unwrap();
            (gw, gb)
        })
        .collect();
    (layers, vec(xt.grad(&grads).unwrap()))
}

#[test]
fn forward_and_gradients_equal_burns() {
    let mut rng = StdRng::seed_from_u64(3);
    // Small layers, and layers with full 64-output blocks, their tails and input rows past the
    // last four (the batch-1 loop's paths).
    for sizes in [vec![6, 9, 8, 3], vec![10, 130, 70, 3]] {
        let (i0, out) = (sizes[0], *sizes.last().unwrap());
        for activation in [Activation::Relu, Activation::Tanh] {
            for rows in [1, 5, 37] {
                let mlp = MlpConfig::new(sizes.clone(), activation).init(&device(), &mut rng);
                check_against_burn(
                    &mlp,
                    &random(rows * i0, &mut rng),
                    &random(rows * out, &mut rng),
                    rows,
                );
            }
        }
    }
}

/// Outputs and gradients of `mlp` on `x` `[rows, in]` for L = Σ y ⊙ c, engine against burn.
fn check_against_burn(mlp: &Mlp, x: &[f32], c: &[f32], rows: usize) {
    let (i0, out) = (mlp.sizes()[0], *mlp.sizes().last().unwrap());
    let dense = Dense::from_mlp(mlp);
    let input = Tensor::<2>::from_data(TensorData::new(x.to_vec(), [rows, i0]), &device());
    let burn_y = mlp.forward(input).into_data().try_to_vec::<f32>().unwrap();
    let mut tape = Tape::default();
    dense.forward_tape(x, rows, &mut tape);
    close(tape.output(), &burn_y, 1e-5, "forward");
    close(
        &dense.forward(x, rows),
        &burn_y,
        1e-5,
        "forward without tape",
    );
    close(
        &dense.forward_one(&x[..i0]),
        &burn_y[..out],
        1e-5,
        "forward_one",
    );

    let (want_layers, want_dx) = burn_grads(mlp, x, c, rows);
    let mut grads = dense.zeros_like();
    let dx = dense.backward(&tape, c, Some(&mut grads), true).unwrap();
    close(&dx, &want_dx, 1e-5, "input gradient");
    for (k, (gw, gb)) in want_layers.iter().enumerate() {
        close(&grads.w[k], gw, 1e-5, &format!("∂W{k}"));
        close(&grads.b[k], gb, 1e-5, &format!("∂b{k}"));
    }
    // A second backward accumulates; without `input_grad` nothing is returned.
    assert!(dense.backward(&tape, c, Some(&mut grads), false).is_none());
    let doubled: Vec<f32> = want_layers[0].0.iter().map(|g| 2.0 * g).collect();
    close(&grads.w[0], &doubled, 1e-5, "accumulated ∂W0");
}

#[test]
fn adam_steps_equal_burns_adam() {
    let mut rng = StdRng::seed_from_u64(8);
    let cfg = MlpConfig::new(vec![4, 16, 2], Activation::Relu);
    let mlp = cfg.init(&device(), &mut rng);
    let (rows, x, c) = (12, random(12 * 4, &mut rng), random(12 * 2, &mut rng));
    // burn: three steps of Σ y ⊙ c at lr 1e-2.
    let dev = device().autodiff();
    let mut net = Mlp::from_weights(&mlp.sizes(), mlp.activation(), mlp.weights(), &dev);
    let mut opt = AdamConfig::new().init();
    let xt = Tensor::<2>::from_data(TensorData::new(x.clone(), [rows, 4]), &dev);
    let ct = Tensor::<2>::from_data(TensorData::new(c.clone(), [rows, 2]), &dev);
    for _ in 0..3 {
        let loss = (net.forward(xt.clone()) * ct.clone()).sum();
        let grads = GradientsParams::from_grads(loss.backward(), &net);
        net = opt.step(1e-2, net, grads);
    }
    // The engine: the same three steps.
    let mut dense = Dense::from_mlp(&mlp);
    let mut adam = Adam::new(&dense);
    let mut tape = Tape::default();
    for _ in 0..3 {
        let mut grads = dense.zeros_like();
        dense.forward_tape(&x, rows, &mut tape);
        dense.backward(&tape, &c, Some(&mut grads), false);
        adam.step(1e-2, &mut dense, &grads);
    }
    let moved = (dense.w[1].iter().zip(&mlp.weights()[1].0))
        .map(|(a, b)| (a - b).abs())
        .fold(0f32, f32::max);
    assert!(
        moved > 1e-2,
        "Adam moved the output weights by {moved} at most"
    );
    for (k, (w, b)) in net.valid().weights().iter().enumerate() {
        close(&dense.w[k], w, 1e-5, &format!("W{k} after 3 steps"));
        close(&dense.b[k], b, 1e-5, &format!("b{k} after 3 steps"));
    }
}

#[test]
fn polyak_and_conversion_match_the_burn_network() {
    let mut rng = StdRng::seed_from_u64(1);
    let cfg = MlpConfig::new(vec![3, 5, 2], Activation::Tanh);
    let (a, b) = (cfg.init(&device(), &mut rng), cfg.init(&device(), &mut rng));
    let (mut da, db) = (Dense::from_mlp(&a), Dense::from_mlp(&b));
    assert_eq!(Dense::from_mlp(&da.to_mlp(&device())), da, "round trip");
    let mut ta = a.clone();
    ta.polyak_from(&b, 0.25);
    da.polyak_from(&db, 0.25);
    for (k, (w, bias)) in ta.weights().iter().enumerate() {
        close(&da.w[k], w, 1e-7, "Polyak W");
        close(&da.b[k], bias, 1e-7, "Polyak b");
    }
}
