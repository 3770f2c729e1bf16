//! Wocar-PPO: the hand-written input gradients against finite differences, batched IBP against the
//! reference IBP, the batched worst-action search against 50-step PGD, a small run with its
//! schedules and determinism, the robustness measurement, and refusal of bad settings.
use burn::tensor::{Tensor, TensorData};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serl_algos::backbones::ppo::PpoConfig;
use serl_algos::backbones::wocar_ppo::{
    WocarConfig, robustness, train, worst_action_pgd, worst_action_search,
};
use serl_algos::nn::{Activation, Bounds, MlpConfig, device};
use serl_envs::{Kwargs, make};

fn t2(v: Vec<f32>, r: usize, c: usize) -> Tensor<2> {
    Tensor::from_data(TensorData::new(v, [r, c]), &device())
}
fn v(t: Tensor<2>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap()
}

#[test]
fn input_gradients_match_finite_differences() {
    for act in [Activation::Tanh, Activation::Relu] {
        let mut rng = StdRng::seed_from_u64(1);
        let net = MlpConfig::new(vec![5, 16, 16, 3], act).init(&device(), &mut rng);
        let x: Vec<f32> = (0..5).map(|_| rng.random_range(-1.0..1.0)).collect();
        let w = [0.3f32, -1.0, 2.0];
        // L = Σ_j w_j y_j.
        let (_, g) = net.forward_input_grad(t2(x.clone(), 1, 5), &|y| {
            t2(w.to_vec(), 1, 3).repeat_dim(0, y.dims()[0])
        });
        let g = v(g);
        let loss = |x: &[f32]| -> f64 {
            let y = net.forward_one(x, &device());
            y.iter().zip(&w).map(|(a, b)| (a * b) as f64).sum()
        };
        for i in 0..5 {
            let h = 1e-2f32;
            let (mut p, mut m) = (x.clone(), x.clone());
            p[i] += h;
            m[i] -= h;
            let fd = (loss(&p) - loss(&m)) / (2.0 * h as f64);
            assert!(
                (fd - g[i] as f64).abs() < 2e-3 * (1.0 + fd.abs()),
                "{act:?} dim {i}: finite difference {fd} vs {}",
                g[i]
            );
        }
    }
}

#[test]
fn batched_ibp_equals_the_reference_ibp() {
    let mut rng = StdRng::seed_from_u64(2);
    let net = MlpConfig::new(vec![4, 32, 32, 2], Activation::Tanh).init(&device(), &mut rng);
    let rows = 20;
    let x: Vec<f32> = (0..rows * 4).map(|_| rng.random_range(-2.0..2.0)).collect();
    let eps = 0.1f32;
    let (lo, hi) = net.ibp_batch(t2(x.clone(), rows, 4) - eps, t2(x.clone(), rows, 4) + eps);
    let (lo, hi) = (v(lo), v(hi));
    for r in 0..rows {
        let xr: Vec<f64> = x[r * 4..(r + 1) * 4].iter().map(|&a| a as f64).collect();
        let b = net.ibp(&Bounds::ball(&xr, eps as f64));
        for j in 0..2 {
            assert!((b.lower[j] - lo[r * 2 + j] as f64).abs() < 1e-5);
            assert!((b.upper[j] - hi[r * 2 + j] as f64).abs() < 1e-5);
        }
    }
}

#[test]
fn batched_search_finds_values_as_low_as_50_step_pgd() {
    let mut rng = StdRng::seed_from_u64(3);
    let (od, ad, rows) = (11, 3, 256);
    // A Q with a curved landscape over the action box (gain 3 on hidden layers' outputs).
    let q = MlpConfig::new(vec![od + ad, 64, 64, 1], Activation::Tanh)
        .orthogonal(3.0)
        .init(&device(), &mut rng);
    let s = t2(
        (0..rows * od)
            .map(|_| rng.random_range(-2.0..2.0))
            .collect(),
        rows,
        od,
    );
    let centre: Vec<f32> = (0..rows * ad)
        .map(|_| rng.random_range(-0.8..0.8))
        .collect();
    let width: Vec<f32> = (0..rows * ad)
        .map(|_| rng.random_range(0.05..0.6))
        .collect();
    let lb = t2(
        centre.iter().zip(&width).map(|(c, w)| c - w).collect(),
        rows,
        ad,
    );
    let ub = t2(
        centre.iter().zip(&width).map(|(c, w)| c + w).collect(),
        rows,
        ad,
    );
    let (a_s, q_s) = worst_action_search(&q, &s, &lb, &ub, 32, 10, &mut rng);
    let (_, q_p) = worst_action_pgd(&q, &s, &lb, &ub, 50);
    let (q_s, q_p, a_s) = (v(q_s), v(q_p), v(a_s));
    // Inside the box.
    let (l, u) = (v(lb), v(ub));
    assert!(
        a_s.iter()
            .zip(l.iter().zip(&u))
            .all(|(a, (l, u))| *a >= *l - 1e-6 && *a <= *u + 1e-6)
    );
    let mean = |x: &[f32]| x.iter().sum::<f32>() / x.len() as f32;
    let as_low = q_s
        .iter()
        .zip(&q_p)
        .filter(|(a, b)| **a <= **b + 1e-4)
        .count();
    println!(
        "mean worst Q: search {} vs PGD-50 {}; search as low on {as_low}/{rows} states",
        mean(&q_s),
        mean(&q_p)
    );
    assert!(mean(&q_s) <= mean(&q_p) + 1e-4);
    assert!(as_low as f32 >= 0.95 * rows as f32);
}

fn small(seed: u64) -> WocarConfig {
    WocarConfig {
        ppo: PpoConfig {
            total_steps: 3 * 512,
            num_steps: 512,
            num_minibatches: 8,
            update_epochs: 2,
            seed,
            ..PpoConfig::default()
        },
        eps_ramp: 0.5,
        ..WocarConfig::for_env("Hopper-v5")
    }
}

#[test]
fn a_small_run_follows_its_schedules_and_is_deterministic() {
    let (policy, log) = train("Hopper-v5", &Kwargs::new(), &small(4), &mut |_| {}).unwrap();
    assert_eq!(log.len(), 3);
    let eps: Vec<f32> = log.iter().map(|r| r.eps.unwrap()).collect();
    let kappa: Vec<f32> = log.iter().map(|r| r.kappa_wst.unwrap()).collect();
    assert_eq!(eps[0], 0.0);
    assert!((eps[2] - 0.075).abs() < 1e-6, "{eps:?}");
    assert!(
        kappa[0] == 0.0 && kappa[1] > 0.0 && kappa[2] > kappa[1],
        "{kappa:?}"
    );
    for r in &log {
        assert!(r.worst_q_loss.unwrap().is_finite());
        assert!(r.robust_reg.unwrap().is_finite() && r.robust_reg.unwrap() >= 0.0);
    }
    assert!(log[2].robust_reg.unwrap() > 0.0);
    let (_, again) = train("Hopper-v5", &Kwargs::new(), &small(4), &mut |_| {}).unwrap();
    let key = |l: &[serl_algos::backbones::ppo::PpoLogRow]| {
        l.iter()
            .map(|r| (r.worst_q_loss, r.robust_reg, r.policy_loss))
            .collect::<Vec<_>>()
    };
    assert_eq!(key(&log), key(&again));
    // Robustness: with ε = 0 there is nothing to attack.
    let mut env = make("Hopper-v5").unwrap();
    let r0 = robustness(&policy, env.as_mut(), 2, 0.0, 7).unwrap();
    assert_eq!(r0.mean_action_change, 0.0);
    assert_eq!(r0.natural_return, r0.attacked_return);
    let r1 = robustness(&policy, env.as_mut(), 2, 0.2, 7).unwrap();
    assert!(r1.mean_action_change > 0.0);
    assert_eq!(r1.natural_return, r0.natural_return);
}

#[test]
fn bad_settings_are_refused() {
    for cfg in [
        WocarConfig {
            eps: f32::NAN,
            ..small(1)
        },
        WocarConfig {
            eps: -0.1,
            ..small(1)
        },
        WocarConfig {
            eps_ramp: 0.0,
            ..small(1)
        },
        WocarConfig {
            search_candidates: 0,
            ..small(1)
        },
    ] {
        let Err(e) = train("Hopper-v5", &Kwargs::new(), &cfg, &mut |_| {}) else {
            panic!("accepted {cfg:?}");
        };
        assert!(e.to_string().contains("wocar-ppo"), "{e}");
    }
}
