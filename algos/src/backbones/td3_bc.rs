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
use crate::nn::dense::{self, Adam, Dense, Tape};
use crate::nn::{Activation, Mlp, MlpConfig, device, load_policy_dir, save_policy_dir};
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
    /// The actor on plain buffers, for acting.
    fast: Dense,
}

impl Td3BcPolicy {
    /// The policy of a trained actor (raw output, before `max_action · tanh`) and the state
    /// statistics it was trained with.
    pub(crate) fn new(
        actor: Dense,
        actor_config: MlpConfig,
        mean: Vec<f32>,
        std: Vec<f32>,
        max_action: f32,
    ) -> Self {
        Td3BcPolicy {
            actor: actor.to_mlp(&device()),
            actor_config,
            mean,
            std,
            max_action,
            fast: actor,
        }
    }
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
        Ok(Td3BcPolicy::new(
            Dense::from_mlp(&p.actor),
            p.config,
            mean,
            std,
            max_action,
        ))
    }
    /// Reads a policy saved by [`save`](Self::save), its sizes taken from its `policy.json`.
    pub fn load_saved(dir: &Path) -> Result<Td3BcPolicy> {
        let path = dir.join("policy.json");
        let bad = |message: String| AlgoError::Checkpoint {
            path: path.display().to_string(),
            message,
        };
        let text = std::fs::read_to_string(&path).map_err(|e| bad(format!("cannot read: {e}")))?;
        let v: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| bad(format!("corrupt: {e}")))?;
        let sizes: Vec<usize> = v["actor"]["sizes"]
            .as_array()
            .map(|a| {
                a.iter()
                    .filter_map(|x| x.as_u64())
                    .map(|x| x as usize)
                    .collect()
            })
            .unwrap_or_default();
        match (sizes.first(), sizes.last()) {
            (Some(&od), Some(&ad)) if sizes.len() >= 2 => Td3BcPolicy::load(dir, od, ad),
            _ => Err(bad("no actor sizes".into())),
        }
    }
    pub fn act(&self, obs: &[f64]) -> Vec<f32> {
        let x: Vec<f32> = obs
            .iter()
            .zip(self.mean.iter().zip(&self.std))
            .map(|(v, (m, s))| (*v as f32 - m) / s)
            .collect();
        self.fast
            .forward_one(&x)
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

impl Td3BcLogRow {
    /// `offline/critic_loss`, `offline/bc_loss` and `offline/smoothing_loss` for a stage report,
    /// leaving out the critic's when no critic was trained (α = 0: NaN in the log).
    pub fn report(&self) -> Vec<(&'static str, f64)> {
        [
            ("offline/critic_loss", self.critic_loss),
            ("offline/bc_loss", self.bc_loss),
            ("offline/smoothing_loss", self.smoothing_loss),
        ]
        .into_iter()
        .filter(|(_, v)| !v.is_nan())
        .map(|(k, v)| (k, v as f64))
        .collect()
    }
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

/// The policy-smoothing term of Eq. 41, E_s max_k ‖π(s) − π(s + δ_k)‖², and its gradients: `clean`
/// `[batch, act_dim]` holds π(s) for each state, `perturbed` `[batch, K, act_dim]` holds π(s + δ_k)
/// for its K perturbations. Returns (term, ∂term/∂clean, ∂term/∂perturbed); the gradient flows
/// through the worst perturbation of each state only (the max's subgradient, the first on ties).
pub fn smoothing_term(
    clean: &[f32],
    perturbed: &[f32],
    k: usize,
    act_dim: usize,
) -> (f32, Vec<f32>, Vec<f32>) {
    let bs = clean.len() / act_dim;
    assert_eq!(perturbed.len(), bs * k * act_dim, "smoothing_term: shapes");
    let (mut d_clean, mut d_pert) = (vec![0f32; clean.len()], vec![0f32; perturbed.len()]);
    let mut total = 0f32;
    for (i, c) in clean.chunks_exact(act_dim).enumerate() {
        let dist = |j: usize| -> f32 {
            let p = &perturbed[(i * k + j) * act_dim..(i * k + j + 1) * act_dim];
            p.iter().zip(c).map(|(p, c)| (p - c).powi(2)).sum()
        };
        let worst = (0..k).fold(0, |w, j| if dist(j) > dist(w) { j } else { w });
        total += dist(worst);
        let at = (i * k + worst) * act_dim;
        for d in 0..act_dim {
            let g = 2.0 * (perturbed[at + d] - c[d]) / bs as f32;
            d_pert[at + d] = g;
            d_clean[i * act_dim + d] = -g;
        }
    }
    (total / bs as f32, d_clean, d_pert)
}

/// The actor and the twin critics, initialised from `rng` in that order (ReLU MLPs of `hidden`,
/// PyTorch's default init as burn's `Linear`).
fn init_nets(cfg: &Td3BcConfig, od: usize, ad: usize, rng: &mut StdRng) -> (MlpConfig, [Dense; 3]) {
    let sizes = |i: usize, o: usize| {
        std::iter::once(i)
            .chain(cfg.hidden.iter().copied())
            .chain(std::iter::once(o))
            .collect::<Vec<_>>()
    };
    let dev = device();
    let actor_cfg = MlpConfig::new(sizes(od, ad), Activation::Relu);
    let critic_cfg = MlpConfig::new(sizes(od + ad, 1), Activation::Relu);
    let actor = Dense::from_mlp(&actor_cfg.init(&dev, rng));
    let q1 = Dense::from_mlp(&critic_cfg.init(&dev, rng));
    let q2 = Dense::from_mlp(&critic_cfg.init(&dev, rng));
    (actor_cfg, [actor, q1, q2])
}

/// A network with its Adam state, its gradient buffer and its Polyak-averaged target.
struct Learner {
    net: Dense,
    target: Dense,
    grads: Dense,
    adam: Adam,
    tape: Tape,
}

impl Learner {
    fn new(net: Dense) -> Learner {
        Learner {
            target: net.clone(),
            grads: net.zeros_like(),
            adam: Adam::new(&net),
            tape: Tape::default(),
            net,
        }
    }
    /// One Adam step along the accumulated gradient, which is then cleared.
    fn step(&mut self, lr: f64) {
        self.adam.step(lr, &mut self.net, &self.grads);
        dense::zero(&mut self.grads);
    }
}

/// One minibatch: its rows of the dataset, normalised states, actions, rewards, next states,
/// 1 − terminal.
struct Batch {
    idx: Vec<usize>,
    rows: usize,
    s: Vec<f32>,
    a: Vec<f32>,
    r: Vec<f32>,
    s2: Vec<f32>,
    not_done: Vec<f32>,
}

/// Rows `[s | a]`: states of width `od` beside actions of width `ad` (any two row blocks of equal
/// row count; LUSR's decoders take `[content | class code]` with it).
pub(crate) fn concat_rows(s: &[f32], a: &[f32], od: usize, ad: usize) -> Vec<f32> {
    s.chunks_exact(od)
        .zip(a.chunks_exact(ad))
        .flat_map(|(s, a)| s.iter().chain(a).copied())
        .collect()
}

/// TD3's critic target (Fujimoto et al. 2018): y = r + γ (1 − d) min_i Q_i′(s′, ã′), ã′ the target
/// actor's action plus clipped Gaussian noise N(0, σ²) (target-policy smoothing), no gradient.
fn td_target(
    nets: &[Learner; 3],
    b: &Batch,
    cfg: &Td3BcConfig,
    ma: f32,
    rng: &mut StdRng,
) -> Vec<f32> {
    let (od, ad) = (nets[0].net.input_size(), nets[0].net.output_size());
    let pi2 = nets[0].target.forward(&b.s2, b.rows);
    let clip = cfg.noise_clip * ma;
    let a2: Vec<f32> = pi2
        .iter()
        .map(|p| {
            let z: f32 = StandardNormal.sample(rng);
            let noise = (z * cfg.policy_noise * ma).clamp(-clip, clip);
            (p.tanh() * ma + noise).clamp(-ma, ma)
        })
        .collect();
    let sa2 = concat_rows(&b.s2, &a2, od, ad);
    let (t1, t2) = (
        nets[1].target.forward(&sa2, b.rows),
        nets[2].target.forward(&sa2, b.rows),
    );
    (0..b.rows)
        .map(|i| b.r[i] + b.not_done[i] * t1[i].min(t2[i]) * cfg.gamma)
        .collect()
}

/// With α = 0 the actor loss is λ·Q with λ = 0: the critics never reach the actor, so training
/// them is wasted work (two thirds of an iteration). The critic-free path skips them but still
/// draws [`td_target`]'s `n` noise samples, so that the random stream — and with it every batch
/// and smoothing perturbation — is the one the full path draws; the actor it returns is the full
/// path's bit for bit (tested), while the logged critic loss is NaN (no critic was trained).
fn skip_td_target_noise(n: usize, rng: &mut StdRng) {
    for _ in 0..n {
        let _: f32 = StandardNormal.sample(rng);
    }
}

/// The critic step: Σ_i MSE(Q_i(s, a), y) and one Adam step of both critics; returns the loss.
fn critic_step(nets: &mut [Learner; 3], b: &Batch, y: &[f32], lr: f64) -> f32 {
    let (od, ad) = (nets[0].net.input_size(), nets[0].net.output_size());
    let sa = concat_rows(&b.s, &b.a, od, ad);
    let mut loss = 0f32;
    for q in &mut nets[1..] {
        q.net.forward_tape(&sa, b.rows, &mut q.tape);
        let err: Vec<f32> = q.tape.output().iter().zip(y).map(|(c, y)| c - y).collect();
        loss += err.iter().map(|e| e * e).sum::<f32>() / b.rows as f32;
        let dq: Vec<f32> = err.iter().map(|e| 2.0 * e / b.rows as f32).collect();
        q.net.backward(&q.tape, &dq, Some(&mut q.grads), false);
        q.step(lr);
    }
    loss
}

/// TD3+BC's λ = α / mean_s |Q_1(s, π(s))| over a minibatch's `q` (Fujimoto & Gu 2021; the
/// mean floored at 1e-6).
pub fn bc_lambda(alpha: f32, q: &[f32]) -> f32 {
    alpha / (q.iter().map(|v| v.abs()).sum::<f32>() / q.len() as f32).max(1e-6)
}

/// The delayed actor step: −λ · mean Q_1(s, π(s)) + MSE(π(s), a) [+ w · Eq. 41's smoothing term on
/// the first `smoothing_batch` states], λ = α / mean|Q_1| (no gradient). The actor runs once on
/// the rows [s; s_i + δ_k], so the smoothing term's clean actions are π(s)'s own first rows.
fn actor_step(
    nets: &mut [Learner; 3],
    b: &Batch,
    cfg: &Td3BcConfig,
    ctx: &mut ActorCtx,
    rng: &mut StdRng,
    critic_free: bool,
) -> Td3BcLogRow {
    let (od, ad, ma) = (ctx.od, ctx.ad, ctx.max_action);
    let smooth = cfg.smoothing_weight > 0.0 && cfg.smoothing_samples > 0;
    let (bs, k) = (cfg.smoothing_batch.clamp(1, b.rows), cfg.smoothing_samples);
    let mut x = b.s.clone();
    if smooth {
        let delta: Vec<f32> = (0..k * od)
            .map(|j| rng.random_range(-1.0f32..=1.0) * ctx.radius[j % od])
            .collect();
        for s in b.s.chunks_exact(od).take(bs) {
            for d in delta.chunks_exact(od) {
                x.extend(s.iter().zip(d).map(|(s, d)| s + d));
            }
        }
    }
    let [actor, q1, _] = nets;
    let rows = x.len() / od;
    actor.net.forward_tape(&x, rows, &mut actor.tape);
    let pi: Vec<f32> = actor.tape.output().iter().map(|p| p.tanh() * ma).collect();
    let n_act = (b.rows * ad) as f32;
    let bc = pi[..b.rows * ad]
        .iter()
        .zip(&b.a)
        .map(|(p, a)| (p - a).powi(2))
        .sum::<f32>()
        / n_act;
    let mut d_pi = vec![0f32; rows * ad];
    for j in 0..b.rows * ad {
        d_pi[j] = 2.0 * (pi[j] - b.a[j]) / n_act;
    }
    let (mut q, mut lambda, mut q_term) = (Vec::new(), 0.0, 0.0);
    if !critic_free {
        // ∂L/∂π through Q_1: −λ/B per row.
        let sa = concat_rows(&b.s, &pi[..b.rows * ad], od, ad);
        q1.net.forward_tape(&sa, b.rows, &mut q1.tape);
        q = q1.tape.output().to_vec();
        lambda = bc_lambda(cfg.alpha, &q);
        q_term = -lambda * (q.iter().sum::<f32>() / b.rows as f32);
        let dq = vec![-lambda / b.rows as f32; b.rows];
        let d_sa = q1
            .net
            .backward(&q1.tape, &dq, None, true)
            .expect("input gradient");
        for i in 0..b.rows {
            for d in 0..ad {
                d_pi[i * ad + d] += d_sa[i * (od + ad) + od + d];
            }
        }
    }
    let mut row = Td3BcLogRow {
        actor_loss: q_term + bc,
        bc_loss: bc,
        ..Default::default()
    };
    if smooth {
        let w = cfg.smoothing_weight;
        let (term, d_clean, d_pert) = smoothing_term(&pi[..bs * ad], &pi[b.rows * ad..], k, ad);
        d_pi[..bs * ad]
            .iter_mut()
            .zip(&d_clean)
            .for_each(|(g, d)| *g += w * d);
        d_pi[b.rows * ad..]
            .iter_mut()
            .zip(&d_pert)
            .for_each(|(g, d)| *g += w * d);
        row.smoothing_loss = term;
        row.actor_loss += w * term;
    }
    if let Some(term) = ctx.term.as_deref_mut() {
        let mut critic = |a: &[f32]| q1.net.forward(&concat_rows(&b.s, a, od, ad), b.rows);
        let (value, grad) =
            term.value_and_grad(&b.idx, &pi[..b.rows * ad], &q, lambda, &mut critic);
        d_pi[..b.rows * ad]
            .iter_mut()
            .zip(&grad)
            .for_each(|(g, d)| *g += d);
        row.actor_loss += value;
    }
    // Through a_max · tanh: ∂π/∂u = a_max (1 − tanh²(u)) = a_max − π²/a_max.
    d_pi.iter_mut()
        .zip(&pi)
        .for_each(|(g, p)| *g *= ma - p * p / ma);
    actor
        .net
        .backward(&actor.tape, &d_pi, Some(&mut actor.grads), false);
    actor.step(cfg.learning_rate);
    row
}

/// What the actor step needs besides the batch.
struct ActorCtx<'t> {
    od: usize,
    ad: usize,
    max_action: f32,
    /// The smoothing radius per normalised dimension.
    radius: Vec<f32>,
    term: Option<&'t mut dyn ActorTerm>,
}

/// An extension's term in the actor loss, added to TD3+BC's (the base knows none by name; CUP's
/// critic-guided imitation, [`crate::baselines::cup`], is one).
pub trait ActorTerm {
    /// The term and its gradient with respect to the actions `pi` (`[B, act_dim]`, after
    /// a_max·tanh) of the batch whose dataset rows are `rows`. `q_pi` holds Q_1(s, π(s)),
    /// `lambda` TD3+BC's λ = α / mean|Q_1|, and `critic(a)` returns Q_1(s, a) on the batch's
    /// states for other actions `a` (`[B, act_dim]`); none of these carry gradient.
    fn value_and_grad(
        &mut self,
        rows: &[usize],
        pi: &[f32],
        q_pi: &[f32],
        lambda: f32,
        critic: &mut dyn FnMut(&[f32]) -> Vec<f32>,
    ) -> (f32, Vec<f32>);
}

/// Trains TD3+BC on `data`; `on_log` sees a row every `log_every` iterations.
pub fn train(
    data: &Transitions,
    max_action: f32,
    cfg: &Td3BcConfig,
    log_every: usize,
    on_log: &mut dyn FnMut(&Td3BcLogRow),
) -> Result<(Td3BcPolicy, Vec<Td3BcLogRow>)> {
    train_with(data, max_action, cfg, None, log_every, on_log)
}

/// [`train`] with an extension's `term` added to every actor loss (its value is part of the
/// logged `actor_loss`).
pub fn train_with(
    data: &Transitions,
    max_action: f32,
    cfg: &Td3BcConfig,
    term: Option<&mut dyn ActorTerm>,
    log_every: usize,
    on_log: &mut dyn FnMut(&Td3BcLogRow),
) -> Result<(Td3BcPolicy, Vec<Td3BcLogRow>)> {
    train_inner(data, max_action, cfg, term, log_every, on_log, true)
}

/// [`train_with`]; `critic_free` lets α = 0 without an extra actor term skip the critics (see
/// [`skip_td_target_noise`]); false trains them anyway, which the tests use to show both paths
/// give the same actor bit for bit.
#[allow(clippy::too_many_arguments)]
fn train_inner(
    data: &Transitions,
    max_action: f32,
    cfg: &Td3BcConfig,
    term: Option<&mut dyn ActorTerm>,
    log_every: usize,
    on_log: &mut dyn FnMut(&Td3BcLogRow),
    critic_free: bool,
) -> Result<(Td3BcPolicy, Vec<Td3BcLogRow>)> {
    check_inputs(data, cfg)?;
    let _ftz = dense::FlushSubnormals::new();
    let (n, od, ad) = (data.len(), data.obs_dim, data.act_dim);
    let (mean, std) = state_statistics(data);
    let (obs, next_obs, actions, radius) = normalised_data(data, cfg, max_action, &mean, &std);
    let mut rng = StdRng::seed_from_u64(cfg.seed);
    let (actor_cfg, nets) = init_nets(cfg, od, ad, &mut rng);
    let mut nets = nets.map(Learner::new);
    let mut ctx = ActorCtx {
        od,
        ad,
        max_action,
        radius,
        term,
    };
    let rows = cfg.batch_size.min(n);
    let critic_free = critic_free && cfg.alpha == 0.0 && ctx.term.is_none();
    let (mut log, mut last) = (Vec::new(), Td3BcLogRow::default());
    for it in 1..=cfg.iterations {
        let idx: Vec<usize> = (0..rows).map(|_| rng.random_range(0..n)).collect();
        let gather = |src: &[f32], w: usize| -> Vec<f32> {
            idx.iter()
                .flat_map(|&i| src[i * w..(i + 1) * w].iter().copied())
                .collect()
        };
        let b = Batch {
            rows,
            s: gather(&obs, od),
            a: gather(&actions, ad),
            r: gather(&data.rewards, 1),
            s2: gather(&next_obs, od),
            not_done: gather(&data.terminals, 1)
                .into_iter()
                .map(|d| 1.0 - d)
                .collect(),
            idx,
        };
        if critic_free {
            skip_td_target_noise(rows * ad, &mut rng);
            last.critic_loss = f32::NAN;
        } else {
            let y = td_target(&nets, &b, cfg, max_action, &mut rng);
            last.critic_loss = critic_step(&mut nets, &b, &y, cfg.learning_rate);
        }
        if it % cfg.policy_freq == 0 {
            let row = actor_step(&mut nets, &b, cfg, &mut ctx, &mut rng, critic_free);
            (last.actor_loss, last.bc_loss, last.smoothing_loss) =
                (row.actor_loss, row.bc_loss, row.smoothing_loss);
            for l in &mut nets {
                l.target.polyak_from(&l.net, cfg.tau);
            }
        }
        if log_every > 0 && it % log_every == 0 {
            last.iteration = it;
            on_log(&last);
            log.push(last.clone());
        }
    }
    let [actor, _, _] = nets;
    Ok((
        Td3BcPolicy::new(actor.net, actor_cfg, mean, std, max_action),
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

#[cfg(test)]
mod tests {
    use super::*;

    fn toy() -> Transitions {
        let (n, od, ad) = (64, 3, 2);
        let f = |i: usize, j: usize| ((i * 7 + j * 3) as f32 * 0.37).sin();
        Transitions {
            obs_dim: od,
            act_dim: ad,
            obs: (0..n * od).map(|k| f(k / od, k % od)).collect(),
            actions: (0..n * ad).map(|k| 0.8 * f(k / ad + 1, k % ad)).collect(),
            rewards: (0..n).map(|i| f(i, 9)).collect(),
            next_obs: (0..n * od).map(|k| f(k / od + 1, k % od)).collect(),
            terminals: (0..n)
                .map(|i| if i % 16 == 15 { 1.0 } else { 0.0 })
                .collect(),
        }
    }

    /// α = 0 skips the critics and still returns the actor that training them gives, bit for bit.
    #[test]
    fn alpha_zero_skips_the_critic_without_changing_the_actor() {
        let cfg = Td3BcConfig {
            alpha: 0.0,
            iterations: 40,
            batch_size: 16,
            hidden: vec![8, 8],
            smoothing_weight: 0.1,
            ..Td3BcConfig::default()
        };
        let data = toy();
        let run = |fast: bool| {
            let (p, log) = train_inner(&data, 1.0, &cfg, None, 10, &mut |_| {}, fast).unwrap();
            (p.actor.weights(), log)
        };
        let ((fast, fast_log), (full, full_log)) = (run(true), run(false));
        assert_eq!(fast, full);
        assert!(fast_log.iter().all(|r| r.critic_loss.is_nan()));
        assert!(full_log.iter().all(|r| r.critic_loss.is_finite()));
        for (a, b) in fast_log.iter().zip(&full_log) {
            assert_eq!((a.actor_loss, a.bc_loss), (b.actor_loss, b.bc_loss));
        }
        // With α > 0 the critic is trained whatever the flag says.
        let cfg = Td3BcConfig { alpha: 2.5, ..cfg };
        let (_, log) = train_inner(&data, 1.0, &cfg, None, 10, &mut |_| {}, true).unwrap();
        assert!(log.iter().all(|r| r.critic_loss.is_finite()));
    }
}
