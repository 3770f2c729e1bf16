//! Behaviour cloning: a deterministic actor a = a_max · tanh(f(s̃)) fitted to target actions by the
//! mean squared error, s̃ the state standardised with the data's per-dimension mean and std
//! (+1e-3, as TD3+BC). FPT's cloning step (Shukla et al. 2023: clone the source policy's actions
//! on translated observations). The result is the same actor type as TD3+BC's
//! ([`Td3BcPolicy`]: ReLU MLP, PyTorch's default init), so it acts, saves and loads like one.
//!
//! Per iteration: a minibatch drawn with replacement, the loss mean_{i,d} (π(s_i)_d − a_id)², one
//! Adam step (ε 1e-8, β 0.9/0.999). Targets outside ±a_max are clipped into it first (a tanh
//! actor cannot reach them, and the runner executes clipped actions anyway).
use super::td3_bc::Td3BcPolicy;
use crate::error::{AlgoError, Result};
use crate::nn::dense::{self, Adam, Dense, Tape};
use crate::nn::{Activation, MlpConfig, device};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

/// Behaviour cloning's settings; the defaults are TD3+BC's actor and optimiser.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BcConfig {
    /// Gradient steps.
    pub iterations: usize,
    pub batch_size: usize,
    pub learning_rate: f64,
    /// Hidden widths of the actor (ReLU).
    pub hidden: Vec<usize>,
    /// Seeds the initial weights and the minibatches (set per stage by the protocol).
    pub seed: u64,
}

impl Default for BcConfig {
    fn default() -> Self {
        Self {
            iterations: 10_000,
            batch_size: 256,
            learning_rate: 3e-4,
            hidden: vec![256, 256],
            seed: 0,
        }
    }
}

/// What is cloned: states (`obs_dim` values per row, raw units) and their target actions
/// (`act_dim` per row).
pub struct Demonstrations<'a> {
    pub obs: &'a [f64],
    pub targets: &'a [f32],
    pub obs_dim: usize,
    pub act_dim: usize,
}

/// Fits an actor to `demos`, actions bounded by ±`max_action`. `on_log` hears (iteration, mean
/// loss since the last call) every `log_every` iterations.
pub fn train(
    demos: &Demonstrations,
    max_action: f32,
    cfg: &BcConfig,
    log_every: usize,
    on_log: &mut dyn FnMut(usize, f32),
) -> Result<Td3BcPolicy> {
    let Demonstrations {
        obs,
        targets,
        obs_dim,
        act_dim,
    } = *demos;
    let n = obs.len().checked_div(obs_dim).unwrap_or(0);
    if n < 2 || obs.len() != n * obs_dim || targets.len() != n * act_dim || act_dim == 0 {
        return Err(AlgoError::Invalid(format!(
            "behaviour cloning needs ≥ 2 rows of states and target actions (got {} state and {} action values for {obs_dim}/{act_dim} per row)",
            obs.len(),
            targets.len()
        )));
    }
    if obs.iter().any(|v| !v.is_finite()) || targets.iter().any(|v| !v.is_finite()) {
        return Err(AlgoError::Invalid(
            "behaviour cloning: NaN or infinite states or targets".into(),
        ));
    }
    if cfg.iterations == 0 || cfg.batch_size == 0 || cfg.hidden.contains(&0) {
        return Err(AlgoError::Invalid(
            "behaviour cloning: iterations, batch_size and hidden widths must be ≥ 1".into(),
        ));
    }
    let _ftz = dense::FlushSubnormals::new();
    let (mean, std) = crate::lapse::reconstruction::stats(obs, obs_dim);
    let x: Vec<f32> = obs
        .chunks(obs_dim)
        .flat_map(|r| {
            r.iter()
                .zip(mean.iter().zip(&std))
                .map(|(v, (m, s))| (*v as f32 - m) / s)
                .collect::<Vec<_>>()
        })
        .collect();
    let y: Vec<f32> = targets
        .iter()
        .map(|a| a.clamp(-max_action, max_action))
        .collect();
    let mut rng = StdRng::seed_from_u64(cfg.seed);
    let sizes: Vec<usize> = std::iter::once(obs_dim)
        .chain(cfg.hidden.iter().copied())
        .chain(std::iter::once(act_dim))
        .collect();
    let actor_cfg = MlpConfig::new(sizes, Activation::Relu);
    let mut net = Dense::from_mlp(&actor_cfg.init(&device(), &mut rng));
    let (mut grads, mut adam, mut tape) = (net.zeros_like(), Adam::new(&net), Tape::default());
    let rows = cfg.batch_size.min(n);
    let (mut sum, mut since) = (0f32, 0usize);
    for it in 1..=cfg.iterations {
        let idx: Vec<usize> = (0..rows).map(|_| rng.random_range(0..n)).collect();
        let s = super::gather_rows(&x, obs_dim, &idx);
        let a = super::gather_rows(&y, act_dim, &idx);
        net.forward_tape(&s, rows, &mut tape);
        let pi: Vec<f32> = tape
            .output()
            .iter()
            .map(|u| max_action * u.tanh())
            .collect();
        let m = (rows * act_dim) as f32;
        sum += pi.iter().zip(&a).map(|(p, a)| (p - a).powi(2)).sum::<f32>() / m;
        since += 1;
        // ∂L/∂u = 2 (π − a) / m · a_max (1 − tanh²(u)), with a_max (1 − tanh²) = a_max − π²/a_max.
        let d: Vec<f32> = pi
            .iter()
            .zip(&a)
            .map(|(p, a)| 2.0 * (p - a) / m * (max_action - p * p / max_action))
            .collect();
        net.backward(&tape, &d, Some(&mut grads), false);
        adam.step(cfg.learning_rate, &mut net, &grads);
        dense::zero(&mut grads);
        if log_every > 0 && it % log_every == 0 {
            on_log(it, sum / since as f32);
            (sum, since) = (0.0, 0);
        }
    }
    Ok(Td3BcPolicy::new(net, actor_cfg, mean, std, max_action))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn demos<'a>(obs: &'a [f64], targets: &'a [f32], od: usize, ad: usize) -> Demonstrations<'a> {
        Demonstrations {
            obs,
            targets,
            obs_dim: od,
            act_dim: ad,
        }
    }

    /// A linear target inside the box is learned: the cloned actor's error falls far below the
    /// targets' spread, targets outside the box are met at its edge, and a seed repeats exactly.
    #[test]
    fn cloning_fits_a_smooth_target_and_is_deterministic() {
        let mut rng = StdRng::seed_from_u64(3);
        let (n, od) = (512, 3);
        let obs: Vec<f64> = (0..n * od).map(|_| rng.random_range(-2.0..2.0)).collect();
        // a_0 = 0.3 s_0 − 0.2 s_1 (inside ±1); a_1 = 5 (outside: clipped to 1).
        let targets: Vec<f32> = obs
            .chunks(od)
            .flat_map(|s| [(0.3 * s[0] - 0.2 * s[1]) as f32, 5.0])
            .collect();
        let cfg = BcConfig {
            iterations: 1500,
            batch_size: 64,
            learning_rate: 1e-3,
            hidden: vec![32, 32],
            seed: 1,
        };
        let d = demos(&obs, &targets, od, 2);
        let mut losses = Vec::new();
        let p = train(&d, 1.0, &cfg, 500, &mut |_, l| losses.push(l)).unwrap();
        let err: f64 = obs
            .chunks(od)
            .zip(targets.chunks(2))
            .map(|(s, t)| (p.act(s)[0] - t[0]).powi(2) as f64)
            .sum::<f64>()
            / n as f64;
        assert!(err < 2e-3, "mean squared error {err}");
        assert!(
            p.act(&obs[..od])[1] > 0.95,
            "a target beyond the box is met at its edge"
        );
        assert_eq!(losses.len(), 3);
        assert!(losses[2] < losses[0], "{losses:?}");
        let q = train(&d, 1.0, &cfg, 0, &mut |_, _| {}).unwrap();
        assert_eq!(p.act(&obs[..od]), q.act(&obs[..od]));
    }

    #[test]
    fn bad_inputs_are_refused() {
        let cfg = BcConfig::default();
        let none = &mut |_: usize, _: f32| {};
        assert!(train(&demos(&[0.0; 3], &[0.0], 3, 1), 1.0, &cfg, 0, none).is_err());
        assert!(
            train(
                &demos(&[0.0, f64::NAN], &[0.0, 0.0], 1, 1),
                1.0,
                &cfg,
                0,
                none
            )
            .is_err()
        );
        let zero = BcConfig {
            hidden: vec![0],
            ..BcConfig::default()
        };
        assert!(train(&demos(&[0.0, 1.0], &[0.0, 0.0], 1, 1), 1.0, &zero, 0, none).is_err());
    }
}
