//! The DQN Q-network's speed (`algos/src/nn/conv.rs`): the default CNN on 42×42×4 frames
//! (16@4s2 → 32@3s2 → 256 → 7), batch 32 — forward, forward + backward, and RADIAL's IBP pass with
//! its backward — against the anchor measured in the same run: the same batch through the
//! 7056-256-256-7 ReLU MLP the CNN replaced (`nn::dense`); and `--dqn-preset small`'s network
//! on Pong's 56 × 32 frames with its convolutions direct or as im2col. `cargo bench --bench conv`.
use criterion::{Criterion, criterion_group, criterion_main};
use serl_algos::backbones::dqn::{DqnConfig, dueling_matrix};
use serl_algos::nn::conv::{ConvNet, ConvSpec, ConvTape, IbpTape, set_direct_convolutions};
use serl_algos::nn::{Activation, Dense, MlpConfig, Tape, device};
use std::hint::black_box;

fn q_network(c: &mut Criterion) {
    let cfg = DqnConfig::default();
    let (batch, a) = (32, 6);
    let net = ConvNet::new((42, 42, 4), &cfg.conv, &cfg.hidden, a + 1, 0).unwrap();
    let x: Vec<f32> = (0..batch * net.input_size())
        .map(|i| ((i * 7919) % 255) as f32 / 255.0)
        .collect();
    let mut g = c.benchmark_group("dqn_q_network_batch32");
    let mlp = Dense::from_mlp(
        &MlpConfig::new(vec![7056, 256, 256, a + 1], Activation::Relu)
            .init(&device(), &mut rand::SeedableRng::seed_from_u64(0)),
    );
    let mut tape = Tape::default();
    g.bench_function("anchor_mlp_7056_256_256_forward", |b| {
        b.iter(|| {
            mlp.forward_tape(black_box(&x), batch, &mut tape);
            black_box(tape.output()[0])
        })
    });
    let mut ct = ConvTape::default();
    g.bench_function("cnn_forward", |b| {
        b.iter(|| {
            net.forward_tape(black_box(&x), batch, &mut ct);
            black_box(ct.output()[0])
        })
    });
    let mut grads = net.zeros_like();
    let dy = vec![0.01f32; batch * (a + 1)];
    g.bench_function("cnn_forward_backward", |b| {
        b.iter(|| {
            net.forward_tape(black_box(&x), batch, &mut ct);
            net.backward(&ct, &dy, Some(&mut grads), false);
        })
    });
    let (lo, hi): (Vec<f32>, Vec<f32>) = x.iter().map(|v| (v - 0.01, v + 0.01)).unzip();
    let comb = dueling_matrix(a);
    let dq = vec![0.01f32; batch * a];
    // A fresh tape per call (the code before 2026-12-17) against one tape reused from call to
    // call, as RADIAL-DQN's learner does now.
    g.bench_function("cnn_ibp_forward_backward_fresh_tape", |b| {
        b.iter(|| {
            let mut t = net.ibp_tape(black_box(&lo), &hi, batch, Some((&comb, a)));
            net.ibp_backward(&mut t, &dq, &dq, &mut grads);
        })
    });
    let mut t = IbpTape::default();
    g.bench_function("cnn_ibp_forward", |b| {
        b.iter(|| {
            net.ibp_tape_into(black_box(&lo), &hi, batch, Some((&comb, a)), &mut t);
            black_box(t.bounds().0[0])
        })
    });
    g.bench_function("cnn_ibp_forward_backward", |b| {
        b.iter(|| {
            net.ibp_tape_into(black_box(&lo), &hi, batch, Some((&comb, a)), &mut t);
            net.ibp_backward(&mut t, &dq, &dq, &mut grads);
        })
    });
    g.finish();
}

/// `--dqn-preset small`'s network (16@4s2 → 16@3s2 → 256 → 4) on Pong's 56 × 32 × 4 frames,
/// 8 rows (one of its update's two shards): the forward pass and the forward + backward pass
/// with the convolutions computed directly (`nn::direct_conv`, the default where it applies)
/// and as im2col and gemm (the anchor, in the same run; the same bits).
fn small_preset_network(c: &mut Criterion) {
    let conv = |kernel| ConvSpec {
        channels: 16,
        kernel,
        stride: 2,
    };
    let net = ConvNet::new((56, 32, 4), &[conv(4), conv(3)], &[256], 4, 0).unwrap();
    let rows = 8;
    let x: Vec<f32> = (0..rows * net.input_size())
        .map(|i| ((i * 7919) % 255) as f32 / 255.0)
        .collect();
    let dy = vec![0.01f32; rows * 4];
    let mut g = c.benchmark_group("dqn_small_preset_56x32_rows8");
    let (mut ct, mut grads) = (ConvTape::default(), net.zeros_like());
    for (name, direct) in [("im2col", false), ("direct", true)] {
        set_direct_convolutions(direct);
        g.bench_function(format!("{name}_forward"), |b| {
            b.iter(|| {
                net.forward_tape(black_box(&x), rows, &mut ct);
                black_box(ct.output()[0])
            })
        });
        g.bench_function(format!("{name}_forward_backward"), |b| {
            b.iter(|| {
                net.forward_tape(black_box(&x), rows, &mut ct);
                net.backward(&ct, &dy, Some(&mut grads), false);
            })
        });
    }
    set_direct_convolutions(true);
    g.finish();
}

criterion_group!(benches, q_network, small_preset_network);
criterion_main!(benches);
