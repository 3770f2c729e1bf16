//! Wocar-PPO (Liang et al. 2022, "Efficient Adversarial Training without Attacking: Worst-Case-Aware
//! Robust Reinforcement Learning"), the robust π_0 of Lapse for vector tasks (Lapse Eq. 5, C.1).
//! PPO itself is [`super::ppo`]; this file holds what Wocar adds, as an implementation of PPO's
//! hooks ([`WocarHooks`], [`super::ppo_hooks::PpoHooks`]: per-rollout work, advantage shaping, an
//! extra loss term, its log columns and its checkpointed state) — PPO's loop never names it:
//!
//! 1. **Worst-case Q** Q̲(s, a) per iteration (10 epochs × 32 minibatches of the rollout): an IBP box
//!    [a_lb, a_ub] on the policy mean at s' for the L∞ state ball B_ε(s') (correct IBP through
//!    every hidden activation — the public release skips them), the worst action
//!    a_w = argmin_{a ∈ box} Q̲_targ(s', a), the target y = r + γ(1 − terminated) Q̲_targ(s', a_w), an
//!    MSE step with Adam, and a soft target update τ = 0.001 after every minibatch. Q̲: s ⊕ a → 64-64
//!    tanh → 1.
//! 2. **Robust advantage** in the clipped surrogate: norm(Â) + κ_wst · norm(Q̲_targ(s, a)), both
//!    standardised per minibatch, κ_wst ramped linearly from 0 over training.
//! 3. **Regulariser** κ_reg · E_s max_{ŝ ∈ B_ε(s)} Σ_j ((μ_j(ŝ) − μ_j(s)) / σ_j)², the max estimated by
//!    10 sign-gradient (SGLD-style, without the Langevin noise) steps of size ε/10 from a random start
//!    in the ball; μ(s) and σ are detached (only μ(ŝ) is pulled towards μ(s)). ŝ is searched once per
//!    rollout against the rollout's actor (the public code: per minibatch against the current one).
//!
//! Not implemented: the per-state importance weight of the Wocar paper's Eq. 36 and Walker's
//! exponential κ_wst schedule (linear for every task here). Q̲ learns from PPO's normalised, clipped
//! rewards.
//!
//! ε ramps linearly from 0 to its task value over the first 75 % of the iterations. States live in
//! PPO's normalised observation space (the ball is taken there, as in the public code).
//!
//! **The worst-action search** (our choice, for speed; the public code runs 50 sequential PGD sign
//! steps per minibatch, ≈ 15.6M Q passes per 2M-step run): `search_candidates` actions of the box —
//! its centre, random vertices and uniform points — are scored in one batched forward pass, and
//! `search_steps` sign-gradient steps (step size halved per state after a step that does not
//! lower Q) start from the best of them (input gradients by
//! [`Mlp::forward_input_grad`], no autodiff graph). [`worst_action_pgd`] is the 50-step reference;
//! `tests/wocar_ppo.rs` shows the search finds values at least as low on sampled states.
use super::ppo::{self, PpoConfig, PpoLogRow, PpoPolicy, standardize};
use super::ppo_hooks::{Minibatch, PpoHooks, Rollout};
use super::train_checkpoint::{RngState, TrainCheckpoint};
use crate::error::{AlgoError, Result};
use crate::nn::{
    Activation, Adam, Dense, Mlp, MlpConfig, Tape, device, load_adam, load_mlp, save_adam, save_mlp,
};
use burn::tensor::{Device, Tensor, TensorData};
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha12Rng;
use serde::{Deserialize, Serialize};
use serl_envs::Env;
use std::path::Path;

/// Wocar-PPO's settings on top of PPO's; [`WocarConfig::for_env`] gives the per-task values.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WocarConfig {
    pub ppo: PpoConfig,
    /// Final radius of the L∞ state ball (normalised observations).
    pub eps: f32,
    /// Fraction of the iterations over which ε ramps linearly from 0.
    pub eps_ramp: f64,
    /// Final weight of the worst-case Q in the robust advantage (ramped linearly over training).
    pub kappa_wst: f32,
    /// Weight of the SGLD policy regulariser.
    pub kappa_reg: f32,
    /// Sign-gradient steps of the regulariser's inner maximisation.
    pub sgld_steps: usize,
    pub q_hidden: Vec<usize>,
    pub q_learning_rate: f64,
    /// Soft target update of Q̲ after every minibatch.
    pub q_tau: f32,
    /// Actions scored at once per state by the worst-action search.
    pub search_candidates: usize,
    /// Sign-gradient steps from the best candidate.
    pub search_steps: usize,
}

impl Default for WocarConfig {
    fn default() -> Self {
        Self {
            ppo: PpoConfig::default(),
            eps: 0.075,
            eps_ramp: 0.75,
            kappa_wst: 0.8,
            kappa_reg: 0.1,
            sgld_steps: 10,
            q_hidden: vec![64, 64],
            q_learning_rate: 3e-4,
            q_tau: 0.001,
            search_candidates: 32,
            search_steps: 10,
        }
    }
}

impl WocarConfig {
    /// The public code's per-task values: ε (Hopper 0.075, Walker2d 0.05, HalfCheetah 0.15, Ant
    /// 0.15), κ_wst (0.8; HalfCheetah 0.5), κ_reg (0.1; Ant 0.003), HalfCheetah's entropy 1e-4.
    pub fn for_env(env_id: &str) -> Self {
        let mut c = Self::default();
        let task = env_id.split('-').next().unwrap_or(env_id);
        match task {
            "Walker2d" => c.eps = 0.05,
            "HalfCheetah" => {
                c.eps = 0.15;
                c.kappa_wst = 0.5;
                c.ppo.ent_coef = 1e-4;
            }
            "Ant" => {
                c.eps = 0.15;
                c.kappa_reg = 0.003;
            }
            _ => {}
        }
        c
    }
    /// ε at iteration `it` of `iterations`.
    pub fn eps_at(&self, it: usize, iterations: usize) -> f32 {
        let ramp = (self.eps_ramp * iterations as f64).max(1.0);
        self.eps * ((it as f64 / ramp).min(1.0) as f32)
    }
    /// κ_wst at iteration `it` of `iterations`.
    pub fn kappa_wst_at(&self, it: usize, iterations: usize) -> f32 {
        self.kappa_wst * (it as f32 / iterations.max(1) as f32)
    }
}

/// Trains Wocar-PPO on `env_id`: PPO's loop with the three additions above ([`WocarHooks`]).
pub fn train(
    env_id: &str,
    kwargs: &serl_envs::Kwargs,
    cfg: &WocarConfig,
    on_iteration: &mut dyn FnMut(&PpoLogRow),
) -> Result<(PpoPolicy, Vec<PpoLogRow>)> {
    train_maybe_checkpointed(env_id, kwargs, cfg, None, on_iteration)
}

/// [`train`] with checkpoints in `checkpoint.dir`, resumed bit-exactly when one is found there
/// ([`super::train_checkpoint`]); its log rows are passed to `on_iteration` first.
pub fn train_checkpointed(
    env_id: &str,
    kwargs: &serl_envs::Kwargs,
    cfg: &WocarConfig,
    checkpoint: &TrainCheckpoint,
    on_iteration: &mut dyn FnMut(&PpoLogRow),
) -> Result<(PpoPolicy, Vec<PpoLogRow>)> {
    train_maybe_checkpointed(env_id, kwargs, cfg, Some(checkpoint), on_iteration)
}

fn train_maybe_checkpointed(
    env_id: &str,
    kwargs: &serl_envs::Kwargs,
    cfg: &WocarConfig,
    checkpoint: Option<&TrainCheckpoint>,
    on_iteration: &mut dyn FnMut(&PpoLogRow),
) -> Result<(PpoPolicy, Vec<PpoLogRow>)> {
    let bad = |what: &str| Err(AlgoError::Invalid(format!("wocar-ppo: {what}")));
    if !(cfg.eps.is_finite() && cfg.eps >= 0.0) {
        return bad("eps must be finite and ≥ 0");
    }
    if !(cfg.eps_ramp > 0.0 && cfg.eps_ramp <= 1.0) {
        return bad("eps_ramp must be in (0, 1]");
    }
    if !(cfg.kappa_wst.is_finite()
        && cfg.kappa_reg.is_finite()
        && cfg.q_tau > 0.0
        && cfg.q_tau <= 1.0)
    {
        return bad("kappa_wst and kappa_reg must be finite, q_tau in (0, 1]");
    }
    if cfg.search_candidates == 0 {
        return bad("search_candidates must be ≥ 1");
    }
    ppo::train_with_hooks(
        env_id,
        kwargs,
        &cfg.ppo,
        |obs_dim, act_dim, rng| WocarHooks::new(WocarState::new(cfg, obs_dim, act_dim, rng)),
        checkpoint,
        on_iteration,
    )
}

fn t2(v: Vec<f32>, rows: usize, cols: usize, d: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(v, [rows, cols]), d)
}

fn to_vec(t: Tensor<2>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().expect("f32 tensor")
}

/// Repeats every row of `x` `k` times: [b, d] → [b·k, d] (row i·k + j is row i).
fn repeat_rows(x: &Tensor<2>, k: usize) -> Tensor<2> {
    let [b, d] = x.dims();
    x.clone()
        .unsqueeze_dim::<3>(1)
        .repeat_dim(1, k)
        .reshape([b * k, d])
}

/// Q(s, a) for rows of states and actions.
fn q_of(q: &Mlp, s: &Tensor<2>, a: &Tensor<2>) -> Tensor<2> {
    q.forward(Tensor::cat(vec![s.clone(), a.clone()], 1))
}

/// One sign-gradient descent step on Q(s, ·) inside the box: a ← clip(a − α ⊙ sign(∇_a Q), lb, ub).
fn descend(
    q: &Mlp,
    s: &Tensor<2>,
    a: Tensor<2>,
    alpha: &Tensor<2>,
    lb: &Tensor<2>,
    ub: &Tensor<2>,
) -> Tensor<2> {
    let od = s.dims()[1];
    let ad = a.dims()[1];
    let (_, g) = q.forward_input_grad(Tensor::cat(vec![s.clone(), a.clone()], 1), &|y| {
        y.ones_like()
    });
    let ga = g.slice([0..a.dims()[0], od..od + ad]);
    (a - alpha.clone() * ga.sign())
        .max_pair(lb.clone())
        .min_pair(ub.clone())
}

/// The batched worst-action search (module docs): returns (a_w, Q(s, a_w)) per row of `s`, with
/// `lb`/`ub` the action box of each row.
pub fn worst_action_search(
    q: &Mlp,
    s: &Tensor<2>,
    lb: &Tensor<2>,
    ub: &Tensor<2>,
    candidates: usize,
    steps: usize,
    rng: &mut impl Rng,
) -> (Tensor<2>, Tensor<2>) {
    let [b, ad] = lb.dims();
    let dev = lb.device();
    let k = candidates.max(1);
    // u ∈ [0,1]^ad per candidate: the centre, then vertices and uniform points alternately.
    let mut u = Vec::with_capacity(b * k * ad);
    for _ in 0..b {
        for j in 0..k {
            for _ in 0..ad {
                u.push(match j {
                    0 => 0.5f32,
                    j if j % 2 == 1 => {
                        if rng.random_bool(0.5) {
                            1.0
                        } else {
                            0.0
                        }
                    }
                    _ => rng.random::<f32>(),
                });
            }
        }
    }
    let (lbk, ubk) = (repeat_rows(lb, k), repeat_rows(ub, k));
    let cand = lbk.clone() + (ubk - lbk) * t2(u, b * k, ad, &dev);
    let qv = q_of(q, &repeat_rows(s, k), &cand).reshape([b, k]);
    let best = qv.argmin(1); // [b, 1]
    let idx: Vec<i64> = best
        .into_data()
        .convert::<i64>()
        .try_to_vec::<i64>()
        .expect("indices")
        .iter()
        .enumerate()
        .map(|(i, j)| i as i64 * k as i64 + j)
        .collect();
    let idx_t = Tensor::<1, burn::tensor::Int>::from_data(TensorData::new(idx, [b]), &dev);
    let mut a = cand.select(0, idx_t);
    let mut best_q = q_of(q, s, &a);
    let mut alpha = (ub.clone() - lb.clone()) * 0.25;
    for _ in 0..steps {
        let a2 = descend(q, s, a.clone(), &alpha, lb, ub);
        let q2 = q_of(q, s, &a2);
        // Per row: keep an improving step, halve the step size after a failed one.
        let better = q2.clone().lower(best_q.clone()); // [b, 1]
        let better_a = better.clone().repeat_dim(1, ad);
        a = a.mask_where(better_a.clone(), a2);
        best_q = best_q.mask_where(better, q2);
        alpha = (alpha.clone() * 0.5).mask_where(better_a, alpha);
    }
    (a, best_q)
}

/// The reference: `steps` PGD sign steps of size (ub − lb)/10 from the box centre (the public
/// code's 50-step search).
pub fn worst_action_pgd(
    q: &Mlp,
    s: &Tensor<2>,
    lb: &Tensor<2>,
    ub: &Tensor<2>,
    steps: usize,
) -> (Tensor<2>, Tensor<2>) {
    let alpha = (ub.clone() - lb.clone()) * 0.1;
    let mut a = (lb.clone() + ub.clone()) * 0.5;
    for _ in 0..steps {
        a = descend(q, s, a, &alpha, lb, ub);
    }
    let v = q_of(q, s, &a);
    (a, v)
}

/// max_{ŝ ∈ B_ε(s)} Σ_j ((μ_j(ŝ) − μ_j(s)) / σ_j)² by `steps` sign-gradient ascent steps of size ε/10
/// from a uniform start in the ball; returns ŝ (no graph). `inv_var` = 1/σ², one row.
pub fn sgld_states(
    actor: &Mlp,
    s: &Tensor<2>,
    inv_var: &Tensor<2>,
    eps: f32,
    steps: usize,
    rng: &mut impl Rng,
) -> Tensor<2> {
    let [b, d] = s.dims();
    let dev = s.device();
    let mu0 = actor.forward(s.clone());
    let start: Vec<f32> = (0..b * d).map(|_| rng.random_range(-eps..=eps)).collect();
    let mut x = s.clone() + t2(start, b, d, &dev);
    let (lo, hi) = (s.clone() - eps, s.clone() + eps);
    for _ in 0..steps {
        let (_, g) = actor.forward_input_grad(x.clone(), &|y| {
            (y.clone() - mu0.clone()) * inv_var.clone() * 2.0
        });
        x = (x + g.sign() * (eps / 10.0))
            .max_pair(lo.clone())
            .min_pair(hi.clone());
    }
    x
}

/// Rollout data the worst-case Q learns from (PPO's normalised observations and rewards).
pub struct QBatch<'a> {
    pub obs: &'a [f32],
    pub actions: &'a [f32],
    pub rewards: &'a [f32],
    pub next_obs: &'a [f32],
    /// 1 where s' is terminal (a time-limit end bootstraps).
    pub terminated: &'a [f32],
}

/// Wocar's state inside a PPO run: the worst-case Q̲, its target and optimiser. Q̲ learns on the
/// plain-buffer engine ([`crate::nn::dense`]), Adam with ε = 1e-5; the batched searches (worst
/// action, SGLD states) stay on burn, where one call covers the whole rollout.
pub struct WocarState {
    pub cfg: WocarConfig,
    q: Dense,
    q_target: Dense,
    opt: Adam,
    grads: Dense,
    tape: Tape,
    rng: ChaCha12Rng,
    obs_dim: usize,
    act_dim: usize,
}

impl WocarState {
    fn q_config(cfg: &WocarConfig, obs_dim: usize, act_dim: usize) -> MlpConfig {
        let sizes = std::iter::once(obs_dim + act_dim)
            .chain(cfg.q_hidden.iter().copied())
            .chain(std::iter::once(1))
            .collect();
        MlpConfig::new(sizes, Activation::Tanh).orthogonal(1.0)
    }

    pub fn new(cfg: &WocarConfig, obs_dim: usize, act_dim: usize, rng: &mut impl Rng) -> Self {
        let q = Dense::from_mlp(&Self::q_config(cfg, obs_dim, act_dim).init_with(&device(), rng));
        Self {
            cfg: cfg.clone(),
            q_target: q.clone(),
            opt: Adam::new(&q),
            grads: q.zeros_like(),
            tape: Tape::default(),
            q,
            rng: ChaCha12Rng::seed_from_u64(rng.random()),
            obs_dim,
            act_dim,
        }
    }

    /// The worst-case Q update over one rollout (module docs, point 1); returns the mean loss.
    /// `actor` is the policy-mean network of the rollout.
    pub fn update_q(
        &mut self,
        actor: &Mlp,
        batch: &QBatch,
        eps: f32,
        gamma: f32,
        epochs: usize,
        minibatches: usize,
    ) -> f32 {
        let (od, ad) = (self.obs_dim, self.act_dim);
        let n = batch.rewards.len();
        let plain = device();
        // Action boxes at every s' (actor fixed during the update).
        let s2_all = t2(batch.next_obs.to_vec(), n, od, &plain);
        let (lb_all, ub_all) = actor.ibp_batch(s2_all.clone() - eps, s2_all.clone() + eps);
        let mut idx: Vec<usize> = (0..n).collect();
        let mb = (n / minibatches.max(1)).max(1);
        let (mut total, mut count) = (0f32, 0f32);
        // Worst actions for the whole rollout in one batched search against the target as it is
        // at the start of the update (the public code searches per minibatch; with τ = 0.001 the
        // target moves little within one update, and one search per rollout costs a tenth of
        // the time); every minibatch's target value uses the current target at those actions.
        let (a_w, _) = worst_action_search(
            &self.q_target.to_mlp(&plain),
            &s2_all,
            &lb_all,
            &ub_all,
            self.cfg.search_candidates,
            self.cfg.search_steps,
            &mut self.rng,
        );
        let a_w = to_vec(a_w);
        let _ftz = crate::nn::dense::FlushSubnormals::new();
        for _ in 0..epochs {
            idx.shuffle(&mut self.rng);
            for chunk in idx.chunks(mb) {
                let s2a = rows_with_actions(batch.next_obs, od, &a_w, ad, chunk);
                let q_w = self.q_target.forward(&s2a, chunk.len());
                let y: Vec<f32> = chunk
                    .iter()
                    .zip(&q_w)
                    .map(|(&i, q)| batch.rewards[i] + gamma * (1.0 - batch.terminated[i]) * q)
                    .collect();
                let sa = rows_with_actions(batch.obs, od, batch.actions, ad, chunk);
                total += self.q_step(&sa, &y);
                count += 1.0;
                self.q_target.polyak_from(&self.q, self.cfg.q_tau);
            }
        }
        total / count.max(1.0)
    }

    /// One Adam step of Q̲ on the mean squared error to `y` at the rows `sa` (s ⊕ a); returns the
    /// loss before the step.
    fn q_step(&mut self, sa: &[f32], y: &[f32]) -> f32 {
        let b = y.len();
        self.q.forward_tape(sa, b, &mut self.tape);
        let pred = self.tape.output();
        let loss = pred
            .iter()
            .zip(y)
            .map(|(p, t)| (p - t) * (p - t))
            .sum::<f32>()
            / b as f32;
        let dy: Vec<f32> = pred
            .iter()
            .zip(y)
            .map(|(p, t)| 2.0 * (p - t) / b as f32)
            .collect();
        crate::nn::dense::zero(&mut self.grads);
        self.q
            .backward(&self.tape, &dy, Some(&mut self.grads), false);
        self.opt
            .step(self.cfg.q_learning_rate, &mut self.q, &self.grads);
        loss
    }

    /// Writes Q̲, its target and Adam's state into `dir` (a training checkpoint,
    /// [`super::train_checkpoint`]).
    fn save_state(&self, dir: &Path) -> Result<()> {
        let qc = Self::q_config(&self.cfg, self.obs_dim, self.act_dim);
        let dev = device();
        save_mlp(
            &dir.join("wocar_q.mlp"),
            "wocar/q",
            &qc,
            &self.q.to_mlp(&dev),
        )?;
        let target = self.q_target.to_mlp(&dev);
        save_mlp(
            &dir.join("wocar_q_target.mlp"),
            "wocar/q_target",
            &qc,
            &target,
        )?;
        save_adam(&dir.join("wocar_q.adam"), "wocar/q/adam", &self.opt)
    }

    /// The state [`save_state`](Self::save_state) wrote.
    fn load_state(
        cfg: &WocarConfig,
        obs_dim: usize,
        act_dim: usize,
        dir: &Path,
        rng: &RngState,
    ) -> Result<Self> {
        let qc = Self::q_config(cfg, obs_dim, act_dim);
        let dev = device();
        let load = |file: &str, kind: &str| -> Result<Dense> {
            Ok(Dense::from_mlp(&load_mlp(
                &dir.join(file),
                kind,
                &qc,
                &dev,
            )?))
        };
        let q = load("wocar_q.mlp", "wocar/q")?;
        let lengths: Vec<usize> = q.params().map(Vec::len).collect();
        Ok(Self {
            cfg: cfg.clone(),
            q_target: load("wocar_q_target.mlp", "wocar/q_target")?,
            opt: load_adam(&dir.join("wocar_q.adam"), "wocar/q/adam", &lengths)?,
            grads: q.zeros_like(),
            tape: Tape::default(),
            q,
            rng: rng.restore().map_err(|m| AlgoError::Checkpoint {
                path: dir.display().to_string(),
                message: m,
            })?,
            obs_dim,
            act_dim,
        })
    }

    /// Q̲_targ(s, a) for every row of the rollout.
    pub fn q_values(&self, obs: &[f32], actions: &[f32]) -> Vec<f32> {
        let n = obs.len() / self.obs_dim;
        let all: Vec<usize> = (0..n).collect();
        let sa = rows_with_actions(obs, self.obs_dim, actions, self.act_dim, &all);
        self.q_target.forward(&sa, n)
    }

    /// The regulariser's adversarial states ŝ for every rollout state (module docs, point 3),
    /// found once per rollout against the rollout's actor (`log_std` its log-std values) in one
    /// batched pass; returns ŝ as rows.
    pub fn adversarial_states(
        &mut self,
        actor: &Mlp,
        obs: &[f32],
        log_std: &[f32],
        eps: f32,
    ) -> Vec<f32> {
        let (od, ad) = (self.obs_dim, self.act_dim);
        let plain = device();
        let inv_var: Vec<f32> = log_std.iter().map(|l| (-2.0 * l).exp()).collect();
        let s = t2(obs.to_vec(), obs.len() / od, od, &plain);
        to_vec(sgld_states(
            actor,
            &s,
            &t2(inv_var, 1, ad, &plain),
            eps,
            self.cfg.sgld_steps,
            &mut self.rng,
        ))
    }
}

/// Rows `rows` of `obs` (`od` wide), each followed by the same row of `actions` (`ad` wide): the
/// input s ⊕ a of Q̲.
fn rows_with_actions(
    obs: &[f32],
    od: usize,
    actions: &[f32],
    ad: usize,
    rows: &[usize],
) -> Vec<f32> {
    let mut out = Vec::with_capacity(rows.len() * (od + ad));
    for &i in rows {
        out.extend_from_slice(&obs[i * od..(i + 1) * od]);
        out.extend_from_slice(&actions[i * ad..(i + 1) * ad]);
    }
    out
}

/// κ_reg's term for a minibatch, mean_i Σ_j ((μ_j(ŝ_i) − μ_j(s_i)) / σ_j)² with μ(s) (`mean`) and σ
/// detached: adds its gradient in `actor`'s parameters, scaled by `weight`, into `grads` and
/// returns the unweighted value. ∂/∂μ(ŝ_i) = 2 (μ(ŝ_i) − μ(s_i)) / σ² / B.
pub fn regulariser(
    actor: &Dense,
    mean: &[f32],
    adv_obs: &[f32],
    log_std: &[f32],
    weight: f32,
    grads: &mut Dense,
) -> f32 {
    let ad = log_std.len();
    let b = mean.len() / ad;
    let inv_var: Vec<f32> = log_std.iter().map(|l| (-2.0 * l).exp()).collect();
    let mut tape = Tape::default();
    actor.forward_tape(adv_obs, b, &mut tape);
    let mut value = 0f32;
    let mut dy = vec![0f32; b * ad];
    for (k, (m_hat, m)) in tape.output().iter().zip(mean).enumerate() {
        let (d, iv) = (m_hat - m, inv_var[k % ad]);
        value += d * d * iv;
        dy[k] = weight * 2.0 * d * iv / b as f32;
    }
    actor.backward(&tape, &dy, Some(grads), false);
    value / b as f32
}

/// Wocar-PPO as hooks of PPO's loop (module docs, points 1–3): the worst-case Q̲ and what the
/// current rollout needs of it.
pub struct WocarHooks {
    state: WocarState,
    /// This rollout's ε and κ_wst.
    eps: f32,
    kappa: f32,
    worst_q_loss: f32,
    /// Q̲_targ(s, a) of every rollout row.
    q_sa: Vec<f32>,
    /// The regulariser's adversarial states ŝ (rows), and the rollout's log-std they were found
    /// with (both only when ε > 0).
    adv_obs: Vec<f32>,
    log_std: Vec<f32>,
    /// The regulariser summed over this rollout's minibatches.
    reg_sum: f32,
}

impl WocarHooks {
    pub fn new(state: WocarState) -> Self {
        Self {
            state,
            eps: 0.0,
            kappa: 0.0,
            worst_q_loss: 0.0,
            q_sa: Vec::new(),
            adv_obs: Vec::new(),
            log_std: Vec::new(),
            reg_sum: 0.0,
        }
    }
}

impl PpoHooks for WocarHooks {
    fn fingerprint(&self) -> serde_json::Value {
        serde_json::to_value(&self.state.cfg).expect("Wocar config serialises")
    }

    /// Point 1 (the worst-case Q update) and point 3's adversarial states, once per rollout.
    fn on_rollout(&mut self, r: &Rollout) {
        let cfg = &self.state.cfg;
        self.eps = cfg.eps_at(r.iteration, r.iterations);
        self.kappa = cfg.kappa_wst_at(r.iteration, r.iterations);
        let batch = QBatch {
            obs: r.obs,
            actions: r.actions,
            rewards: r.rewards,
            next_obs: r.next_obs,
            terminated: r.terminated,
        };
        let actor = r.actor.to_mlp(&device());
        self.worst_q_loss = self.state.update_q(
            &actor,
            &batch,
            self.eps,
            r.gamma,
            r.update_epochs,
            r.num_minibatches,
        );
        self.q_sa = self.state.q_values(r.obs, r.actions);
        self.reg_sum = 0.0;
        if self.eps > 0.0 {
            self.log_std = r.log_std.to_vec();
            self.adv_obs = self
                .state
                .adversarial_states(&actor, r.obs, &self.log_std, self.eps);
        }
    }

    /// Point 2: Â ← norm(Â) + κ_wst · norm(Q̲_targ(s, a)).
    fn shape_advantages(&self, mb: &Minibatch, adv: &mut [f32]) {
        let qn = standardize(mb.rows.iter().map(|&i| self.q_sa[i]).collect());
        adv.iter_mut()
            .zip(qn)
            .for_each(|(a, q)| *a += self.kappa * q);
    }

    /// Point 3: κ_reg · the regulariser at the minibatch's states (none while ε = 0).
    fn extra_loss(&mut self, actor: &Dense, mb: &Minibatch, grads: &mut Dense) -> Option<f32> {
        if self.eps <= 0.0 {
            return None;
        }
        let od = self.state.obs_dim;
        let adv_obs: Vec<f32> = mb
            .rows
            .iter()
            .flat_map(|&i| self.adv_obs[i * od..(i + 1) * od].iter().copied())
            .collect();
        let kappa_reg = self.state.cfg.kappa_reg;
        let reg = regulariser(actor, mb.mean, &adv_obs, &self.log_std, kappa_reg, grads);
        self.reg_sum += reg;
        Some(reg * kappa_reg)
    }

    fn log(&self, row: &mut PpoLogRow, minibatches: f32) {
        row.worst_q_loss = Some(self.worst_q_loss);
        row.robust_reg = Some(self.reg_sum / minibatches);
        row.eps = Some(self.eps);
        row.kappa_wst = Some(self.kappa);
    }

    fn rng_state(&self) -> Option<RngState> {
        Some(RngState::of(&self.state.rng))
    }

    fn write_files(&self, dir: &Path) -> Result<()> {
        self.state.save_state(dir)
    }

    fn restore(&mut self, dir: &Path, rng: Option<&RngState>) -> Result<()> {
        let rng = rng.ok_or_else(|| AlgoError::Checkpoint {
            path: dir.display().to_string(),
            message: "no Wocar-PPO state in a Wocar-PPO checkpoint".into(),
        })?;
        let (cfg, od, ad) = (&self.state.cfg, self.state.obs_dim, self.state.act_dim);
        self.state = WocarState::load_state(cfg, od, ad, dir, rng)?;
        Ok(())
    }
}

/// How robust a policy is: its natural return, its return when every observation is replaced by
/// the worst state of the ε-ball for its action (the attack of [`sgld_states`] with 20 steps and
/// σ = 1), and the mean worst-case action change ‖μ(ŝ) − μ(s)‖₂ over the states of the natural
/// episodes. ε is in the policy's normalised observation space.
#[derive(Clone, Debug, Serialize)]
pub struct Robustness {
    pub eps: f32,
    pub natural_return: f64,
    pub attacked_return: f64,
    pub mean_action_change: f64,
}

/// Measures [`Robustness`] over `episodes` deterministic episodes (reset seeds `seed..`).
pub fn robustness(
    policy: &PpoPolicy,
    env: &mut dyn Env,
    episodes: usize,
    eps: f32,
    seed: u64,
) -> Result<Robustness> {
    let mut rng = StdRng::seed_from_u64(seed);
    let d = device();
    let ad = policy.log_std.len();
    let ones = t2(vec![1.0; ad], 1, ad, &d);
    let attack = |x: &[f32], rng: &mut StdRng| -> Vec<f32> {
        let s = t2(x.to_vec(), 1, x.len(), &d);
        to_vec(sgld_states(&policy.actor, &s, &ones, eps, 20, rng))
    };
    let mut states = Vec::new();
    let natural = super::evaluate_with(env, episodes, seed, &mut |v| {
        let x = policy.normalize(v);
        states.push(x.clone());
        policy.actor.forward_one(&x, &d)
    })?;
    let attacked = super::evaluate_with(env, episodes, seed, &mut |v| {
        let x = attack(&policy.normalize(v), &mut rng);
        policy.actor.forward_one(&x, &d)
    })?;
    let mut change = 0.0;
    for x in &states {
        let mu = policy.actor.forward_one(x, &d);
        let mu_hat = policy.actor.forward_one(&attack(x, &mut rng), &d);
        change += mu
            .iter()
            .zip(&mu_hat)
            .map(|(a, b)| ((a - b) as f64).powi(2))
            .sum::<f64>()
            .sqrt();
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    Ok(Robustness {
        eps,
        natural_return: mean(&natural),
        attacked_return: mean(&attacked),
        mean_action_change: change / states.len().max(1) as f64,
    })
}
