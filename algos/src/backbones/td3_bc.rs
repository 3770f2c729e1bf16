//! TD3+BC (Fujimoto & Gu 2021, "A Minimalist Approach to Offline Reinforcement Learning"): TD3 on a
//! fixed dataset with a behaviour-cloning term in the actor loss.
//!
//! - critics: y = r + γ(1 − d) min_{i=1,2} Q'_i(s', clip(π'(s') + clip(N(0, σ²), ±c), ±a_max)),
//!   σ = 0.2·a_max, c = 0.5·a_max; loss Σ_i MSE(Q_i(s, a), y);
//! - every `policy_freq` = 2 steps: actor loss −λ · mean Q_1(s, π(s)) + MSE(π(s), a) with
//!   λ = α / mean|Q_1(s, π(s))| (detached), α = 2.5; Polyak updates τ = 0.005 of all targets;
//! - actor and twin critics 256-256 ReLU, actor output a_max·tanh; Adam 3e-4, batch 256;
//! - states normalised with the dataset's mean and std (+1e-3).
//!
//! The Lapse variant (paper Eq. 6–7 and 41) is this file with two settings: `alpha` set to the stage's
//! β_{n+1} = β_max(1 − exp(−τ n)) (see `lapse::offline`), and the policy-smoothing term
//! `smoothing_weight` · E_s max_{k} ‖π(s) − π(s + δ_k)‖² over `smoothing_samples` perturbations
//! δ_k ~ U[−ε, ε]^d shared across the batch, ε = `smoothing_eps` · mean|s| over the dataset (raw
//! units; RORL's policy term as in the authors' code, which uses 20 samples on the whole batch of
//! 256 — here by default 10 samples on the first 64 states of each batch, a quarter of the cost of
//! one actor step; both are settings).
use crate::error::{AlgoError, Result};
use crate::nn::{Activation, Mlp, MlpConfig, device, load_policy_dir, save_policy_dir};
use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Tensor, TensorData};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use serl_envs::Env;
use std::path::Path;

const POLICY_FORMAT: &str = "serl-bench/td3-bc-policy/1";

/// TD3+BC's settings (the paper's defaults).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Td3BcConfig {
    pub iterations: usize,
    pub batch_size: usize,
    pub gamma: f32,
    pub tau: f32,
    pub policy_noise: f32,
    pub noise_clip: f32,
    pub policy_freq: usize,
    pub alpha: f32,
    pub learning_rate: f64,
    pub hidden: Vec<usize>,
    /// Weight of the Lapse smoothing term (0 = plain TD3+BC; Lapse 0.1).
    pub smoothing_weight: f32,
    /// ε of the smoothing perturbations, relative to the dataset's mean |s| (Lapse 0.001).
    pub smoothing_eps: f32,
    pub smoothing_samples: usize,
    /// States of each batch the smoothing term is computed on.
    pub smoothing_batch: usize,
    /// Train on the actions the environment executed, clip(a, ±max_action), instead of the
    /// behaviour policy's raw output stored in D_n. Off by default (the authors' code learns from
    /// the raw output); docs/results/lapse/README.md has the measured difference.
    pub clip_actions: bool,
    pub seed: u64,
}

impl Default for Td3BcConfig {
    fn default() -> Self {
        Self {
            iterations: 10_000,
            batch_size: 256,
            gamma: 0.99,
            tau: 0.005,
            policy_noise: 0.2,
            noise_clip: 0.5,
            policy_freq: 2,
            alpha: 2.5,
            learning_rate: 3e-4,
            hidden: vec![256, 256],
            smoothing_weight: 0.0,
            smoothing_eps: 0.001,
            smoothing_samples: 10,
            smoothing_batch: 64,
            clip_actions: false,
            seed: 0,
        }
    }
}

/// Transitions (s, a, r, s', terminated) as flat rows.
#[derive(Clone, Debug, Default)]
pub struct Transitions {
    pub obs_dim: usize,
    pub act_dim: usize,
    pub obs: Vec<f32>,
    pub actions: Vec<f32>,
    pub rewards: Vec<f32>,
    pub next_obs: Vec<f32>,
    /// 1 when s' is terminal (no bootstrap); a time-limit end is not terminal.
    pub terminals: Vec<f32>,
}

impl Transitions {
    pub fn len(&self) -> usize {
        self.rewards.len()
    }
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }
    /// The first `rows` transitions (all of them if there are fewer).
    pub fn truncate(mut self, rows: usize) -> Self {
        let rows = rows.min(self.len());
        self.obs.truncate(rows * self.obs_dim);
        self.next_obs.truncate(rows * self.obs_dim);
        self.actions.truncate(rows * self.act_dim);
        self.rewards.truncate(rows);
        self.terminals.truncate(rows);
        self
    }
}

/// The trained actor with the dataset's state statistics.
pub struct Td3BcPolicy {
    pub actor: Mlp,
    pub actor_config: MlpConfig,
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
    pub max_action: f32,
    device: Device,
}

impl Td3BcPolicy {
    pub fn obs_dim(&self) -> usize {
        self.mean.len()
    }
    /// Stored parameters (weights and biases of the actor).
    pub fn parameter_count(&self) -> usize {
        self.actor
            .weights()
            .iter()
            .map(|(w, b)| w.len() + b.len())
            .sum()
    }
    /// Writes `actor.mlp` and `policy.json` (state statistics, max action) into `dir`.
    pub fn save(&self, dir: &Path) -> Result<()> {
        save_policy_dir(
            dir,
            "td3_bc/actor",
            POLICY_FORMAT,
            &self.actor_config,
            &self.actor,
            serde_json::json!({"mean": self.mean, "std": self.std, "max_action": self.max_action}),
        )
    }
    /// Reads a policy saved by [`save`](Self::save) for `obs_dim` observations, `act_dim` actions.
    pub fn load(dir: &Path, obs_dim: usize, act_dim: usize) -> Result<Td3BcPolicy> {
        let device = device();
        let p = load_policy_dir(
            dir,
            "td3_bc/actor",
            POLICY_FORMAT,
            obs_dim,
            act_dim,
            &device,
        )?;
        let mean: Vec<f32> = p.field("mean")?;
        let std: Vec<f32> = p.field("std")?;
        let max_action: f32 = p.field("max_action")?;
        if mean.len() != obs_dim || std.len() != obs_dim {
            return Err(p.error(format!(
                "state statistics for {} observations, expected {obs_dim}",
                mean.len()
            )));
        }
        if std.iter().any(|s| !(s.is_finite() && *s > 0.0)) || mean.iter().any(|m| !m.is_finite()) {
            return Err(p.error("non-finite or non-positive state statistics".into()));
        }
        Ok(Td3BcPolicy {
            actor: p.actor,
            actor_config: p.config,
            mean,
            std,
            max_action,
            device,
        })
    }
    pub fn act(&self, obs: &[f64]) -> Vec<f32> {
        let x: Vec<f32> = obs
            .iter()
            .zip(self.mean.iter().zip(&self.std))
            .map(|(v, (m, s))| (*v as f32 - m) / s)
            .collect();
        self.actor
            .forward_one(&x, &self.device)
            .into_iter()
            .map(|v| self.max_action * v.tanh())
            .collect()
    }
}

/// Loss values of one logged iteration.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Td3BcLogRow {
    pub iteration: usize,
    #[serde(rename = "losses/critic_loss")]
    pub critic_loss: f32,
    #[serde(rename = "losses/actor_loss")]
    pub actor_loss: f32,
    #[serde(rename = "losses/bc_loss")]
    pub bc_loss: f32,
    #[serde(rename = "losses/smoothing_loss")]
    pub smoothing_loss: f32,
}

#[derive(Module, Debug)]
struct Critics {
    q1: Mlp,
    q2: Mlp,
}

fn t2(v: Vec<f32>, r: usize, c: usize, d: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(v, [r, c]), d)
}

/// Refuses inconsistent or non-finite data and settings that cannot train.
fn check_inputs(data: &Transitions, cfg: &Td3BcConfig) -> Result<()> {
    let (n, od, ad) = (data.len(), data.obs_dim, data.act_dim);
    if n < 2
        || data.obs.len() != n * od
        || data.next_obs.len() != n * od
        || data.actions.len() != n * ad
        || data.terminals.len() != n
    {
        return Err(AlgoError::Invalid(format!(
            "TD3+BC needs at least 2 consistent transitions (got {n})"
        )));
    }
    if data
        .obs
        .iter()
        .chain(&data.actions)
        .chain(&data.rewards)
        .chain(&data.next_obs)
        .any(|v| !v.is_finite())
    {
        return Err(AlgoError::Invalid(
            "the dataset holds NaN or infinite values".into(),
        ));
    }
    if cfg.batch_size == 0 || cfg.policy_freq == 0 || cfg.iterations == 0 {
        return Err(AlgoError::Invalid(
            "TD3+BC: batch_size, policy_freq and iterations must be ≥ 1".into(),
        ));
    }
    if !(cfg.smoothing_weight.is_finite()
        && cfg.smoothing_weight >= 0.0
        && cfg.smoothing_eps.is_finite())
    {
        return Err(AlgoError::Invalid(
            "TD3+BC: smoothing_weight must be finite and ≥ 0, smoothing_eps finite".into(),
        ));
    }
    Ok(())
}

/// The dataset's per-dimension state mean and std (+ 1e-3), TD3+BC's state normalisation.
fn state_statistics(data: &Transitions) -> (Vec<f32>, Vec<f32>) {
    let (n, od) = (data.len(), data.obs_dim);
    let mut mean = vec![0f32; od];
    let mut std = vec![0f32; od];
    for row in data.obs.chunks(od) {
        mean.iter_mut()
            .zip(row)
            .for_each(|(m, v)| *m += v / n as f32);
    }
    for row in data.obs.chunks(od) {
        std.iter_mut()
            .zip(row.iter().zip(&mean))
            .for_each(|(s, (v, m))| *s += (v - m).powi(2) / n as f32);
    }
    std.iter_mut().for_each(|s| *s = s.sqrt() + 1e-3);
    (mean, std)
}

/// The smoothing term (Lapse Eq. 41): mean over the states `sub` of the largest
/// ‖π(s + δ_k) − π(s)‖² over `k` perturbations δ_k drawn uniformly in the box ±`radius`
/// (normalised units).
fn smoothing_loss(
    actor: &Mlp,
    sub: Tensor<2>,
    radius: &[f32],
    k: usize,
    max_action: f32,
    rng: &mut StdRng,
) -> Tensor<1> {
    let [bs, od] = sub.dims();
    let dev = sub.device();
    let squash = |x: Tensor<2>| x.tanh() * max_action;
    let delta: Vec<f32> = (0..k)
        .flat_map(|_| {
            radius
                .iter()
                .map(|r| rng.random_range(-1.0f32..=1.0) * r)
                .collect::<Vec<_>>()
        })
        .collect();
    // Rows (i, k): state i perturbed by δ_k.
    let tiled = sub.clone().unsqueeze_dim::<3>(1).repeat_dim(1, k);
    let pert = tiled + t2(delta, k, od, &dev).unsqueeze_dim::<3>(0);
    let pi_s = squash(actor.forward(sub));
    let ad = pi_s.dims()[1];
    let pi_p = squash(actor.forward(pert.reshape([bs * k, od]))).reshape([bs, k, ad]);
    smoothing_term(pi_s, pi_p)
}

/// The policy-smoothing term of Eq. 41, E_s max_k ‖π(s) − π(s + δ_k)‖², from the actions:
/// `clean` [batch, act_dim] holds π(s) for each state, `perturbed` [batch, K, act_dim] holds
/// π(s + δ_k) for its K perturbations; the result is a one-element tensor (differentiable).
pub fn smoothing_term(clean: Tensor<2>, perturbed: Tensor<3>) -> Tensor<1> {
    (perturbed - clean.unsqueeze_dim::<3>(1))
        .powi_scalar(2)
        .sum_dim(2)
        .max_dim(1)
        .mean()
}

/// The data as the networks see it: states normalised with the dataset's `mean`/`std`, the
/// actions (clipped to ±`max_action` with `clip_actions`), and the smoothing radius per
/// normalised dimension (ε in raw units over std_j).
fn normalised_data<'d>(
    data: &'d Transitions,
    cfg: &Td3BcConfig,
    max_action: f32,
    mean: &[f32],
    std: &[f32],
) -> (Vec<f32>, Vec<f32>, std::borrow::Cow<'d, [f32]>, Vec<f32>) {
    let (n, od) = (data.len(), data.obs_dim);
    let norm = |src: &[f32]| -> Vec<f32> {
        src.chunks(od)
            .flat_map(|r| {
                r.iter()
                    .zip(mean.iter().zip(std))
                    .map(|(v, (m, s))| (v - m) / s)
                    .collect::<Vec<_>>()
            })
            .collect()
    };
    let (obs, next_obs) = (norm(&data.obs), norm(&data.next_obs));
    let actions: std::borrow::Cow<[f32]> = if cfg.clip_actions {
        data.actions
            .iter()
            .map(|a| a.clamp(-max_action, max_action))
            .collect()
    } else {
        std::borrow::Cow::Borrowed(&data.actions)
    };
    // Smoothing radius in raw units, per dimension in normalised units: ε / std_j.
    let raw_eps =
        cfg.smoothing_eps * data.obs.iter().map(|v| v.abs()).sum::<f32>() / (n * od) as f32;
    let smooth_radius: Vec<f32> = std.iter().map(|s| raw_eps / s).collect();
    (obs, next_obs, actions, smooth_radius)
}

/// The actor and the twin critics, initialised from `rng` in that order (ReLU MLPs of `hidden`).
fn init_nets(
    cfg: &Td3BcConfig,
    od: usize,
    ad: usize,
    dev: &Device,
    rng: &mut StdRng,
) -> (MlpConfig, Mlp, Critics) {
    let sizes = |i: usize, o: usize| {
        std::iter::once(i)
            .chain(cfg.hidden.iter().copied())
            .chain(std::iter::once(o))
            .collect::<Vec<_>>()
    };
    let actor_cfg = MlpConfig::new(sizes(od, ad), Activation::Relu);
    let critic_cfg = MlpConfig::new(sizes(od + ad, 1), Activation::Relu);
    let actor = actor_cfg.init(dev, rng);
    let critics = Critics {
        q1: critic_cfg.init(dev, rng),
        q2: critic_cfg.init(dev, rng),
    };
    (actor_cfg, actor, critics)
}

/// The target networks, Polyak-averaged after every delayed actor step.
struct Targets {
    actor: Mlp,
    q1: Mlp,
    q2: Mlp,
}

/// TD3's critic target (Fujimoto et al. 2018): y = r + γ (1 − d) min_i Q_i′(s′, ã′), ã′ the
/// target actor's action plus clipped Gaussian noise (target-policy smoothing), detached.
fn td_target(
    t: &Targets,
    s2: Tensor<2>,
    r: Tensor<2>,
    not_done: Tensor<2>,
    cfg: &Td3BcConfig,
    max_action: f32,
    rng: &mut StdRng,
) -> Tensor<2> {
    let pi2 = t.actor.forward(s2.clone()).tanh() * max_action;
    let [b, ad] = pi2.dims();
    let noise: Vec<f32> = (0..b * ad)
        .map(|_| {
            let z: f32 = StandardNormal.sample(rng);
            (z * cfg.policy_noise * max_action)
                .clamp(-cfg.noise_clip * max_action, cfg.noise_clip * max_action)
        })
        .collect();
    let a2 = (pi2 + t2(noise, b, ad, &s2.device())).clamp(-max_action, max_action);
    let sa2 = Tensor::cat(vec![s2, a2], 1);
    let target_q = t.q1.forward(sa2.clone()).min_pair(t.q2.forward(sa2));
    (r + not_done * target_q * cfg.gamma).detach()
}

/// Trains TD3+BC on `data`; `on_log` sees a row every `log_every` iterations.
pub fn train(
    data: &Transitions,
    max_action: f32,
    cfg: &Td3BcConfig,
    log_every: usize,
    on_log: &mut dyn FnMut(&Td3BcLogRow),
) -> Result<(Td3BcPolicy, Vec<Td3BcLogRow>)> {
    check_inputs(data, cfg)?;
    let (n, od, ad) = (data.len(), data.obs_dim, data.act_dim);
    let (mean, std) = state_statistics(data);
    let (obs, next_obs, actions, smooth_radius) =
        normalised_data(data, cfg, max_action, &mean, &std);
    let dev = device().autodiff();
    let mut rng = StdRng::seed_from_u64(cfg.seed);
    let (actor_cfg, mut actor, mut critics) = init_nets(cfg, od, ad, &dev, &mut rng);
    let mut targets = Targets {
        actor: actor.clone(),
        q1: critics.q1.clone(),
        q2: critics.q2.clone(),
    };
    let mut actor_opt = AdamConfig::new().init();
    let mut critic_opt = AdamConfig::new().init();
    let squash = |x: Tensor<2>| x.tanh() * max_action;
    let b = cfg.batch_size.min(n);
    let mut log = Vec::new();
    let mut last = Td3BcLogRow::default();
    for it in 1..=cfg.iterations {
        let idx: Vec<usize> = (0..b).map(|_| rng.random_range(0..n)).collect();
        let gather = |src: &[f32], w: usize| -> Vec<f32> {
            idx.iter()
                .flat_map(|&i| src[i * w..(i + 1) * w].iter().copied())
                .collect()
        };
        let s = t2(gather(&obs, od), b, od, &dev);
        let a = t2(gather(&actions, ad), b, ad, &dev);
        let r = t2(gather(&data.rewards, 1), b, 1, &dev);
        let s2 = t2(gather(&next_obs, od), b, od, &dev);
        let not_done = t2(
            gather(&data.terminals, 1)
                .into_iter()
                .map(|d| 1.0 - d)
                .collect(),
            b,
            1,
            &dev,
        );
        // Critic step.
        let y = td_target(&targets, s2, r, not_done, cfg, max_action, &mut rng);
        let sa = Tensor::cat(vec![s.clone(), a.clone()], 1);
        let (c1, c2) = (critics.q1.forward(sa.clone()), critics.q2.forward(sa));
        let critic_loss = (c1 - y.clone()).powi_scalar(2).mean() + (c2 - y).powi_scalar(2).mean();
        last.critic_loss = critic_loss.clone().into_scalar::<f32>();
        let grads = GradientsParams::from_grads(critic_loss.backward(), &critics);
        critics = critic_opt.step(cfg.learning_rate, critics, grads);
        // Delayed actor step and target updates.
        if it % cfg.policy_freq == 0 {
            let pi = squash(actor.forward(s.clone()));
            let q = critics.q1.forward(Tensor::cat(vec![s, pi.clone()], 1));
            let lambda = cfg.alpha / q.clone().abs().mean().into_scalar::<f32>().max(1e-6);
            let bc = (pi - a).powi_scalar(2).mean();
            let mut actor_loss = q.mean() * (-lambda) + bc.clone();
            if cfg.smoothing_weight > 0.0 && cfg.smoothing_samples > 0 {
                let (bs, k) = (cfg.smoothing_batch.clamp(1, b), cfg.smoothing_samples);
                let sub = t2(gather(&obs, od)[..bs * od].to_vec(), bs, od, &dev);
                let smooth = smoothing_loss(&actor, sub, &smooth_radius, k, max_action, &mut rng);
                last.smoothing_loss = smooth.clone().into_scalar::<f32>();
                actor_loss = actor_loss + smooth * cfg.smoothing_weight;
            }
            last.actor_loss = actor_loss.clone().into_scalar::<f32>();
            last.bc_loss = bc.into_scalar::<f32>();
            let grads = GradientsParams::from_grads(actor_loss.backward(), &actor);
            actor = actor_opt.step(cfg.learning_rate, actor, grads);
            targets.actor.polyak_from(&actor, cfg.tau);
            targets.q1.polyak_from(&critics.q1, cfg.tau);
            targets.q2.polyak_from(&critics.q2, cfg.tau);
        }
        if log_every > 0 && it % log_every == 0 {
            last.iteration = it;
            on_log(&last);
            log.push(last.clone());
        }
    }
    Ok((
        Td3BcPolicy {
            actor: actor.valid(),
            actor_config: actor_cfg,
            mean,
            std,
            max_action,
            device: device(),
        },
        log,
    ))
}

/// Undiscounted returns of deterministic episodes, seeds `seed..`.
pub fn evaluate(
    policy: &Td3BcPolicy,
    env: &mut dyn Env,
    episodes: usize,
    seed: u64,
) -> Result<Vec<f64>> {
    super::evaluate_with(env, episodes, seed, &mut |v| policy.act(v))
}
