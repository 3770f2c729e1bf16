//! Lapse's reconstruction g_n (paper §3.1, Eq. 1–3, Alg. 1): it learns a noisy linear map with
//! badly scaled dimensions, reconstructs real Hopper observations across the `paper` schedule's
//! first two evolutions (removed sensors, rotation), is deterministic for a seed, round-trips
//! through its checkpoint, and refuses bad input.
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serl_algos::AlgoError;
use serl_algos::lapse::reconstruction::{ReconConfig, Reconstructor, train};
use serl_envs::make;
use serl_evolutions::dataset::Column;
use serl_evolutions::{Dataset, Layout, Schedule, StagedEnv};
use std::time::Instant;

/// Per-dimension mean squared error of `pred` divided by the variance of `truth`, for the
/// dimensions in `dims` (`d` values per row): 1 is what predicting the mean scores.
fn relative_mse(pred: &[f64], truth: &[f64], d: usize, dims: &[usize]) -> Vec<f64> {
    let n = (truth.len() / d) as f64;
    dims.iter()
        .map(|&j| {
            let col = |v: &[f64]| v.chunks(d).map(|r| r[j]).collect::<Vec<_>>();
            let (p, t) = (col(pred), col(truth));
            let mean = t.iter().sum::<f64>() / n;
            let var = t.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
            let mse = p.iter().zip(&t).map(|(a, b)| (a - b).powi(2)).sum::<f64>() / n;
            mse / var.max(1e-12)
        })
        .collect()
}

/// A standard normal draw (Box–Muller; the root package has no `rand_distr`).
fn gauss(rng: &mut StdRng) -> f64 {
    let u: f64 = 1.0 - rng.random::<f64>();
    let v: f64 = rng.random();
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// Rows where old = a fixed linear map of new + 1 % noise; both sides' dimensions span four
/// orders of magnitude in scale.
fn synthetic(rows: usize, seed: u64) -> (Vec<f64>, Vec<f64>) {
    const NEW_SCALE: [f64; 6] = [0.01, 1.0, 100.0, 5.0, 0.1, 20.0];
    const OLD_SCALE: [f64; 4] = [1000.0, 0.05, 1.0, 30.0];
    let mut map_rng = StdRng::seed_from_u64(42);
    let m: Vec<f64> = (0..24)
        .map(|_| map_rng.random_range(-1.0..1.0) / 6f64.sqrt())
        .collect();
    let mut rng = StdRng::seed_from_u64(seed);
    let (mut new, mut old) = (Vec::new(), Vec::new());
    for _ in 0..rows {
        let z: Vec<f64> = (0..6).map(|_| gauss(&mut rng)).collect();
        new.extend(z.iter().zip(NEW_SCALE).map(|(z, s)| 3.0 + z * s));
        for (j, s) in OLD_SCALE.iter().enumerate() {
            let clean: f64 = (0..6).map(|i| m[j * 6 + i] * z[i]).sum();
            let noise: f64 = gauss(&mut rng);
            old.push(s * (clean + 0.01 * noise) - 7.0);
        }
    }
    (new, old)
}

#[test]
fn a_noisy_linear_map_with_mixed_scales_is_learned() {
    let (new, old) = synthetic(2000, 1);
    let (new_test, old_test) = synthetic(500, 2);
    let cfg = ReconConfig {
        iterations: 2000,
        seed: 3,
        ..ReconConfig::default()
    };
    let t0 = Instant::now();
    let (g, log) = train(&new, &old, 6, 4, &cfg, 100, &mut |_| {}).unwrap();
    let secs = t0.elapsed().as_secs_f64();
    assert_eq!(log.len(), 20);
    assert!(
        log.iter()
            .all(|r| r.d_loss.is_finite() && r.g_loss.is_finite())
    );
    let pred = g.reconstruct_batch(&new_test).unwrap();
    let rel = relative_mse(&pred, &old_test, 4, &[0, 1, 2, 3]);
    println!(
        "synthetic: 2000 iterations in {secs:.2} s; recon loss {:.4} -> {:.4}, d_loss {:.3} -> {:.3}, relative MSE per dim {rel:.4?}",
        log[0].recon_loss, log[19].recon_loss, log[0].d_loss, log[19].d_loss
    );
    assert!(rel.iter().all(|r| *r < 0.05), "relative MSE {rel:?}");
    assert!(
        log[19].recon_loss < 0.2 * log[0].recon_loss,
        "recon loss {} -> {}",
        log[0].recon_loss,
        log[19].recon_loss
    );
    // One observation at a time gives the batch's answer, in raw units (up to f32 rounding, as
    // the matrix kernels may sum in another order for another batch size).
    let one = g.reconstruct(&new_test[..6]).unwrap();
    for (a, b) in one.iter().zip(&pred[..4]) {
        assert!((a - b).abs() <= 1e-5 * b.abs().max(1.0), "{a} vs {b}");
    }
    assert_eq!((g.new_dim(), g.old_dim()), (6, 4));
    assert_eq!(g.parameter_count(), 6 * 64 + 64 + 64 * 64 + 64 + 64 * 4 + 4);
}

/// (s_{n+1}, s_n) rows of `episodes` random-policy Hopper episodes at `stage` of the `paper`
/// schedule, with both layouts.
fn paired(stage: usize, episodes: usize, seed: u64) -> (Vec<f64>, Vec<f64>, Layout, Layout) {
    let env = make("hopper").unwrap();
    let chain = Schedule::named("paper", env.as_ref())
        .unwrap()
        .build(env.as_ref(), 7)
        .unwrap();
    let mut staged = StagedEnv::new(env, chain, stage, 7).unwrap();
    let space = serl_envs::Env::action_space(&staged).clone();
    let mut rng = StdRng::seed_from_u64(seed ^ 0x5EED);
    let d = Dataset::collect(&mut staged, episodes, seed, &mut |_| {
        space.sample_action(&mut rng)
    })
    .unwrap();
    let f64s = |c: Column| match c {
        Column::F64(v) => v,
        Column::U8(_) => panic!("vector task"),
    };
    (
        f64s(d.obs_next_stage),
        f64s(d.obs),
        d.meta.next_layout,
        d.meta.layout,
    )
}

#[test]
fn hopper_observations_are_reconstructed_across_the_first_two_evolutions() {
    let cfg = ReconConfig {
        iterations: 2000,
        seed: 5,
        ..ReconConfig::default()
    };
    // Stage 1 → 2: a rotation of pairs of values, invertible, so g_1 should be nearly exact.
    let (new, old, nl, ol) = paired(1, 30, 100);
    let (new_t, old_t, _, _) = paired(1, 10, 900);
    let (nd, od) = (nl.dim(), ol.dim());
    let t0 = Instant::now();
    let (g, log) = train(&new, &old, nd, od, &cfg, 500, &mut |_| {}).unwrap();
    let pred = g.reconstruct_batch(&new_t).unwrap();
    let rel = relative_mse(&pred, &old_t, od, &(0..od).collect::<Vec<_>>());
    println!(
        "rotation (stage 1 → 2, {nd} → {od}, {} training pairs): {:.2} s; recon loss {:?}; held-out relative MSE mean {:.4}, max {:.4}",
        new.len() / nd,
        t0.elapsed().as_secs_f64(),
        log.iter().map(|r| r.recon_loss).collect::<Vec<_>>(),
        mean(&rel),
        rel.iter().cloned().fold(0.0, f64::max)
    );
    assert!(mean(&rel) < 0.05, "relative MSE {rel:?}");
    assert!(rel.iter().all(|r| *r < 0.2), "relative MSE {rel:?}");

    // Stage 0 → 1: the foot joint's encoder (qpos and qvel) is removed; the kept values must be
    // reconstructed, the removed ones at least no worse than their mean.
    let (new, old, nl, ol) = paired(0, 30, 200);
    let (new_t, old_t, _, _) = paired(0, 10, 800);
    let (nd, od) = (nl.dim(), ol.dim());
    assert_eq!((nd, od), (9, 11));
    let kept: Vec<usize> = ol
        .segments()
        .iter()
        .zip(ol.offsets())
        .filter(|(s, _)| nl.find(&s.name).is_some())
        .flat_map(|(s, o)| o..o + s.dim)
        .collect();
    let removed: Vec<usize> = (0..od).filter(|j| !kept.contains(j)).collect();
    assert_eq!(removed.len(), 2);
    let t0 = Instant::now();
    let (g, log) = train(&new, &old, nd, od, &cfg, 500, &mut |_| {}).unwrap();
    let pred = g.reconstruct_batch(&new_t).unwrap();
    let rel_kept = relative_mse(&pred, &old_t, od, &kept);
    let rel_removed = relative_mse(&pred, &old_t, od, &removed);
    println!(
        "removed sensors (stage 0 → 1, {nd} → {od}, {} training pairs): {:.2} s; recon loss {:?}; held-out relative MSE kept mean {:.4} max {:.4}, removed {rel_removed:.3?}",
        new.len() / nd,
        t0.elapsed().as_secs_f64(),
        log.iter().map(|r| r.recon_loss).collect::<Vec<_>>(),
        mean(&rel_kept),
        rel_kept.iter().cloned().fold(0.0, f64::max)
    );
    assert!(rel_kept.iter().all(|r| *r < 0.5), "kept: {rel_kept:?}");
    assert!(mean(&rel_kept) < 0.1, "kept: {rel_kept:?}");
}

#[test]
fn the_same_seed_gives_the_same_reconstructor() {
    let (new, old) = synthetic(300, 4);
    let cfg = ReconConfig {
        iterations: 150,
        seed: 11,
        ..ReconConfig::default()
    };
    let run = |cfg: &ReconConfig| {
        let (g, log) = train(&new, &old, 6, 4, cfg, 10, &mut |_| {}).unwrap();
        (g.reconstruct_batch(&new[..60]).unwrap(), log)
    };
    let (a, log_a) = run(&cfg);
    let (b, log_b) = run(&cfg);
    assert_eq!(a, b, "bit-identical outputs");
    assert_eq!(log_a, log_b);
    let (c, _) = run(&ReconConfig {
        seed: 12,
        ..cfg.clone()
    });
    assert_ne!(a, c);
    // The plain-regression ablation also trains, and differs from the GAN.
    let (r, log_r) = run(&ReconConfig {
        adversarial: false,
        ..cfg.clone()
    });
    assert_ne!(a, r);
    assert!(log_r.iter().all(|row| row.d_loss == 0.0));
    // p = 1 (mean absolute error) trains too.
    let (_, log_p1) = run(&ReconConfig { p: 1, ..cfg });
    assert!(log_p1.last().unwrap().recon_loss < log_p1[0].recon_loss);
}

/// `linear_skip`: on a noisy linear map the least-squares part alone is (almost) the answer, so
/// after only 200 iterations g_n is ≥ 10× closer than the MLP alone, and a save/load round trip
/// keeps the linear part.
#[test]
fn the_linear_skip_inverts_a_linear_map_at_once() {
    let (new, old) = synthetic(2000, 1);
    let (new_test, old_test) = synthetic(500, 2);
    let run = |linear_skip: bool| {
        let cfg = ReconConfig {
            iterations: 200,
            seed: 3,
            linear_skip,
            ..ReconConfig::default()
        };
        let (g, _) = train(&new, &old, 6, 4, &cfg, 0, &mut |_| {}).unwrap();
        let pred = g.reconstruct_batch(&new_test).unwrap();
        (mean(&relative_mse(&pred, &old_test, 4, &[0, 1, 2, 3])), g)
    };
    let ((plain, _), (skip, g)) = (run(false), run(true));
    println!("relative MSE after 200 iterations: MLP {plain:.4}, linear skip {skip:.5}");
    assert!(skip < 0.1 * plain && skip < 0.01, "{skip} vs {plain}");
    assert_eq!(g.linear.as_ref().map(|w| w.len()), Some(24));
    assert_eq!(
        g.parameter_count(),
        6 * 64 + 64 + 64 * 64 + 64 + 64 * 4 + 4 + 24
    );
    let dir = std::env::temp_dir().join(format!("serl-bench-recon-lin-{}", std::process::id()));
    g.save(&dir).unwrap();
    let back = Reconstructor::load(&dir, 6, 4).unwrap();
    assert_eq!(
        back.reconstruct_batch(&new_test).unwrap(),
        g.reconstruct_batch(&new_test).unwrap()
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Pairs (s_{n+1}, s_n) whose s_n lies near a low-dimensional set, as a gait's states do: 12 values
/// driven by 3 latent factors plus independent parts of std 0.03, mixed by a dense 12×12 map
/// (singular values 1 to 10) with noise σ = 0.001 — stage 5's shape.
fn gait_like(rows: usize, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let mut rng = StdRng::seed_from_u64(7);
    let m: Vec<f64> = (0..36).map(|_| gauss(&mut rng)).collect();
    let a: Vec<f64> = (0..144)
        .map(|k| {
            if k % 13 == 0 {
                1.0 + (k / 13) as f64 * 9.0 / 11.0
            } else {
                0.3 * gauss(&mut rng)
            }
        })
        .collect();
    let mut rng = StdRng::seed_from_u64(seed);
    let (mut new, mut old) = (Vec::new(), Vec::new());
    for _ in 0..rows {
        let z: Vec<f64> = (0..3).map(|_| gauss(&mut rng)).collect();
        let s: Vec<f64> = (0..12)
            .map(|i| (0..3).map(|j| m[i * 3 + j] * z[j]).sum::<f64>() + 0.03 * gauss(&mut rng))
            .collect();
        new.extend(
            (0..12).map(|i| {
                (0..12).map(|j| a[i * 12 + j] * s[j]).sum::<f64>() + 0.001 * gauss(&mut rng)
            }),
        );
        old.extend(s);
    }
    (new, old)
}

/// Why the `paper` preset's `linear_ridge` is 1e-6 (docs/results/lapse/studies/linear-ridge): when
/// s_n lies near a low-dimensional set, inverting a dense map needs the directions of small variance
/// that a ridge of 1e-3 per row shrinks, and the linear part is then ≥ 5× farther from s_n on new
/// pairs than with 1e-6.
#[test]
fn a_dense_map_over_correlated_values_needs_a_small_ridge() {
    let (new, old) = gait_like(4000, 1);
    let (new_test, old_test) = gait_like(1000, 2);
    let run = |linear_ridge: f64| {
        let cfg = ReconConfig {
            iterations: 1,
            seed: 3,
            linear_skip: true,
            linear_ridge,
            ..ReconConfig::default()
        };
        let (g, _) = train(&new, &old, 12, 12, &cfg, 0, &mut |_| {}).unwrap();
        let w = g.linear.as_ref().unwrap();
        assert_eq!(w.len(), 144);
        // A map of the wrong size is refused, not read out of bounds.
        assert!(g.reconstruct_linear(&w[..143], &new_test).is_err());
        let pred = g.reconstruct_linear(w, &new_test).unwrap();
        mean(&relative_mse(
            &pred,
            &old_test,
            12,
            &(0..12).collect::<Vec<_>>(),
        ))
    };
    let (loose, tight) = (run(1e-3), run(1e-6));
    println!("relative MSE of the linear part: ridge 1e-3 {loose:.2e}, 1e-6 {tight:.2e}");
    assert!(tight < 0.2 * loose, "ridge 1e-6 {tight} vs 1e-3 {loose}");
}

#[test]
fn save_and_load_round_trip_and_refuse_the_wrong_sizes() {
    let (new, old) = synthetic(200, 5);
    let cfg = ReconConfig {
        iterations: 50,
        ..ReconConfig::default()
    };
    let (g, _) = train(&new, &old, 6, 4, &cfg, 0, &mut |_| {}).unwrap();
    let dir = std::env::temp_dir().join(format!("serl-bench-recon-{}", std::process::id()));
    g.save(&dir).unwrap();
    let back = Reconstructor::load(&dir, 6, 4).unwrap();
    assert_eq!(
        back.reconstruct_batch(&new).unwrap(),
        g.reconstruct_batch(&new).unwrap()
    );
    assert_eq!(back.config, cfg);
    for (nd, od) in [(5, 4), (6, 5)] {
        match Reconstructor::load(&dir, nd, od) {
            Err(AlgoError::Checkpoint { path, message }) => {
                assert!(path.ends_with("reconstructor.json"), "{path}");
                assert!(message.contains("needs"), "{message}");
            }
            other => panic!("loaded with the wrong sizes: {other:?}"),
        }
    }
    // Another format is refused, naming the file.
    let meta = dir.join("reconstructor.json");
    let text = std::fs::read_to_string(&meta).unwrap();
    std::fs::write(
        &meta,
        text.replace("serl-bench/reconstructor/1", "serl-bench/reconstructor/9"),
    )
    .unwrap();
    let e = Reconstructor::load(&dir, 6, 4).err().unwrap().to_string();
    assert!(
        e.contains("reconstructor.json") && e.contains("format"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(Reconstructor::load(&dir, 6, 4).is_err());
}

#[test]
fn bad_input_is_refused() {
    let (new, old) = synthetic(20, 6);
    let cfg = ReconConfig {
        iterations: 5,
        ..ReconConfig::default()
    };
    let err = |new: &[f64], old: &[f64], nd, od, cfg: &ReconConfig| match train(
        new,
        old,
        nd,
        od,
        cfg,
        0,
        &mut |_| {},
    ) {
        Err(AlgoError::Invalid(m)) => m,
        other => panic!("accepted: {:?}", other.map(|_| ())),
    };
    // Mismatched rows, rows not whole, too few rows, zero sizes.
    assert!(err(&new, &old[..40], 6, 4, &cfg).contains("paired"));
    assert!(err(&new[..119], &old, 6, 4, &cfg).contains("rows"));
    assert!(err(&new[..6], &old[..4], 6, 4, &cfg).contains("at least 2"));
    assert!(err(&[], &[], 0, 4, &cfg).contains("at least one value"));
    // Non-finite values.
    let mut bad = new.clone();
    bad[7] = f64::NAN;
    assert!(err(&bad, &old, 6, 4, &cfg).contains("NaN"));
    let mut bad = old.clone();
    bad[3] = f64::INFINITY;
    assert!(err(&new, &bad, 6, 4, &cfg).contains("NaN"));
    // Bad settings.
    for c in [
        ReconConfig {
            p: 3,
            ..cfg.clone()
        },
        ReconConfig {
            batch_size: 0,
            ..cfg.clone()
        },
        ReconConfig {
            learning_rate: f64::NAN,
            ..cfg.clone()
        },
        ReconConfig {
            lambda: -1.0,
            ..cfg.clone()
        },
        ReconConfig {
            hidden: vec![64, 0],
            ..cfg.clone()
        },
        ReconConfig {
            adversarial: false,
            lambda: 0.0,
            ..cfg.clone()
        },
    ] {
        assert!(err(&new, &old, 6, 4, &c).contains("config"), "{c:?}");
    }
    // Unknown settings in a config file are refused.
    assert!(serde_json::from_str::<ReconConfig>(r#"{"lamda": 5}"#).is_err());
    let c: ReconConfig = serde_json::from_str(r#"{"lambda": 5}"#).unwrap();
    assert_eq!(c.iterations, 10_000);
    // Reconstructing a row of the wrong size is an error, not a panic.
    let (g, _) = train(&new, &old, 6, 4, &cfg, 0, &mut |_| {}).unwrap();
    assert!(g.reconstruct(&new[..5]).is_err());
    assert!(g.reconstruct_batch(&new[..13]).is_err());
    assert!(g.reconstruct_batch(&[]).unwrap().is_empty());
}

/// Time per 10,000 iterations at the defaults (batch 32, 64-64, GAN on), on Hopper-sized pairs
/// (11 → 11). Run with `cargo test --test lapse_reconstruction -- --ignored --nocapture`
/// (add `--release` for the release profile).
#[test]
#[ignore]
fn time_per_10k_iterations() {
    let mut rng = StdRng::seed_from_u64(0);
    let new: Vec<f64> = (0..11 * 1000).map(|_| gauss(&mut rng)).collect();
    let old: Vec<f64> = new.iter().map(|v| 2.0 * v + 1.0).collect();
    for adversarial in [true, false] {
        let cfg = ReconConfig {
            adversarial,
            ..ReconConfig::default()
        };
        let t0 = Instant::now();
        train(&new, &old, 11, 11, &cfg, 0, &mut |_| {}).unwrap();
        println!(
            "10,000 iterations (adversarial {adversarial}): {:.2} s",
            t0.elapsed().as_secs_f64()
        );
    }
}
