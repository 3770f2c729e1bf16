//! PPO with a Gaussian policy for continuous actions (Schulman et al. 2017, "Proximal Policy
//! Optimization Algorithms"), following CleanRL's `ppo_continuous_action.py` — the settings the
//! Wocar-PPO paper builds on:
//!
//! - rollouts of T = 2048 steps; GAE (Schulman et al. 2016) with γ = 0.99, λ = 0.95:
//!   δ_t = r_t + γ V(s_{t+1})(1 − d_{t+1}) − V(s_t), Â_t = δ_t + γλ(1 − d_{t+1}) Â_{t+1}, R_t = Â_t + V(s_t);
//! - 10 epochs of 32 minibatches; clipped surrogate L = E[max(−Â r, −Â clip(r, 1 ± 0.2))],
//!   r = π(a|s)/π_old(a|s), with Â normalised per minibatch; clipped value loss
//!   ½ E[max((V − R)², (V_old + clip(V − V_old, ±0.2) − R)²)], weight 0.5; entropy bonus (0 by default);
//! - Adam (lr 3e-4, ε 1e-5) annealed linearly to 0, gradient-norm clipping 0.5;
//! - actor and critic MLPs 64-64 tanh, orthogonal init (gains √2, policy head 0.01, value head 1),
//!   state-independent log-std initialised to 0;
//! - the wrapper stack CleanRL spells out: RecordEpisodeStatistics → ClipAction → observation
//!   normalisation (running mean/var, as `NormalizeObservation`) with clipping to ±10 →
//!   `NormalizeReward(γ)` with clipping to ±10. The observation statistics travel with the policy.
//!
//! Learning runs on the plain-buffer engine ([`crate::nn::dense`]) with the loss and hand-written
//! gradients of [`super::ppo_loss`]; the gradient norm is clipped over all parameters jointly, as
//! CleanRL's `clip_grad_norm_` (burn's clipping, used before, clips each tensor on its own). An
//! episode's end, terminated or truncated, stops bootstrapping in GAE as in CleanRL (`next_done`).
use super::ppo_hooks::{Minibatch, PlainPpo, PpoHooks, Rollout};
pub use super::ppo_log::PpoLogRow;
pub use super::ppo_loss::ActorCritic;
use super::ppo_loss::{LN_2PI, LossBatch, LossCoefficients, LossTapes, loss_and_gradients};
use super::train_checkpoint::{self, Checkpointable, RngState, Saved, SavedParts, TrainCheckpoint};
use crate::error::{AlgoError, Result};
use crate::nn::{
    Activation, Adam, Dense, Mlp, MlpConfig, clip_grad_norm, device, load_adam, load_mlp,
    load_policy_dir, save_adam, save_mlp, save_policy_dir,
};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha12Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use serl_envs::wrappers::{ClipAction, NormalizeReward, RecordEpisodeStatistics, RunningMeanStd};
use serl_envs::{Action, Env, Kwargs};
use std::path::Path;

const POLICY_FORMAT: &str = "serl-bench/ppo-policy/1";
/// What the checkpoint files hold (checked on load).
const ACTOR_KIND: &str = "ppo/actor_mean";
const CRITIC_KIND: &str = "ppo/critic";
const MODEL_KIND: &str = "ppo/actor_critic/adam";

/// PPO's settings; the defaults are CleanRL's for MuJoCo.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PpoConfig {
    pub total_steps: usize,
    pub num_steps: usize,
    pub update_epochs: usize,
    pub num_minibatches: usize,
    pub gamma: f64,
    pub gae_lambda: f64,
    pub clip_coef: f32,
    pub clip_vloss: bool,
    pub ent_coef: f32,
    pub vf_coef: f32,
    pub max_grad_norm: f32,
    pub learning_rate: f64,
    pub anneal_lr: bool,
    pub hidden: Vec<usize>,
    pub obs_clip: f64,
    pub reward_clip: f64,
    pub seed: u64,
}

impl Default for PpoConfig {
    fn default() -> Self {
        Self {
            total_steps: 1_000_000,
            num_steps: 2048,
            update_epochs: 10,
            num_minibatches: 32,
            gamma: 0.99,
            gae_lambda: 0.95,
            clip_coef: 0.2,
            clip_vloss: true,
            ent_coef: 0.0,
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            learning_rate: 3e-4,
            anneal_lr: true,
            hidden: vec![64, 64],
            obs_clip: 10.0,
            reward_clip: 10.0,
            seed: 1,
        }
    }
}

fn nets(obs_dim: usize, act_dim: usize, hidden: &[usize]) -> (MlpConfig, MlpConfig) {
    let sizes = |out| {
        std::iter::once(obs_dim)
            .chain(hidden.iter().copied())
            .chain(std::iter::once(out))
            .collect()
    };
    (
        MlpConfig::new(sizes(act_dim), Activation::Tanh).orthogonal(0.01),
        MlpConfig::new(sizes(1), Activation::Tanh).orthogonal(1.0),
    )
}

/// `clip((x − mean) / √(var + 1e-8), ±clip)`: `NormalizeObservation` followed by clipping, as in
/// training and acting alike.
fn normalize_obs(rms: &RunningMeanStd, x: &[f64], clip: f64) -> Vec<f32> {
    x.iter()
        .zip(rms.mean.iter().zip(&rms.var))
        .map(|(v, (m, s))| ((v - m) / (s + 1e-8).sqrt()).clamp(-clip, clip) as f32)
        .collect()
}

/// The acting half: a trained Gaussian policy with its observation statistics.
pub struct PpoPolicy {
    pub actor: Mlp,
    pub actor_config: MlpConfig,
    pub log_std: Vec<f32>,
    pub obs_rms: RunningMeanStd,
    pub obs_clip: f64,
    /// `actor` on plain buffers, for acting (batch 1 by plain loops: ≈ 1 µs, burn ≈ 4 µs).
    fast: Dense,
}

impl PpoPolicy {
    /// Normalises and clips a raw observation as during training (statistics frozen).
    pub fn normalize(&self, obs: &[f64]) -> Vec<f32> {
        normalize_obs(&self.obs_rms, obs, self.obs_clip)
    }
    /// The action mean for a raw observation.
    pub fn mean(&self, obs: &[f64]) -> Vec<f32> {
        self.fast.forward_one(&self.normalize(obs))
    }
    /// The mean (`deterministic`) or a sample of N(mean, exp(log_std)²).
    pub fn act(&self, obs: &[f64], deterministic: bool, rng: &mut StdRng) -> Vec<f32> {
        let mut a = self.mean(obs);
        if !deterministic {
            for (x, ls) in a.iter_mut().zip(&self.log_std) {
                let z: f32 = StandardNormal.sample(rng);
                *x += ls.exp() * z;
            }
        }
        a
    }
    /// Writes `actor.mlp` and `policy.json` (log-std, observation statistics) into `dir`.
    pub fn save(&self, dir: &Path) -> Result<()> {
        save_policy_dir(
            dir,
            ACTOR_KIND,
            POLICY_FORMAT,
            &self.actor_config,
            &self.actor,
            serde_json::json!({
                "log_std": self.log_std, "obs_rms": self.obs_rms, "obs_clip": self.obs_clip,
            }),
        )
    }
    /// Reads a policy saved by [`save`](Self::save) for an env with `obs_dim` observations.
    pub fn load(dir: &Path, obs_dim: usize, act_dim: usize) -> Result<PpoPolicy> {
        let device = device();
        let p = load_policy_dir(dir, ACTOR_KIND, POLICY_FORMAT, obs_dim, act_dim, &device)?;
        let obs_rms: RunningMeanStd = p.field("obs_rms")?;
        let log_std: Vec<f32> = p.field("log_std")?;
        if obs_rms.mean.len() != obs_dim || obs_rms.var.len() != obs_dim || log_std.len() != act_dim
        {
            return Err(p.error("observation statistics or log-std of the wrong size".into()));
        }
        let obs_clip: f64 = p.field("obs_clip").unwrap_or(10.0);
        Ok(PpoPolicy {
            fast: Dense::from_mlp(&p.actor),
            actor: p.actor,
            actor_config: p.config,
            log_std,
            obs_rms,
            obs_clip,
        })
    }
}

/// (x − mean) / (std + 1e-8) with the unbiased std, as PyTorch's `std()` in CleanRL.
pub(crate) fn standardize(mut v: Vec<f32>) -> Vec<f32> {
    let b = v.len() as f32;
    let m = v.iter().sum::<f32>() / b;
    let sd = (v.iter().map(|x| (x - m).powi(2)).sum::<f32>() / (b - 1.0).max(1.0)).sqrt();
    v.iter_mut().for_each(|x| *x = (*x - m) / (sd + 1e-8));
    v
}

/// Generalised advantage estimation (Schulman et al. 2016, Eq. 16) over one rollout, CleanRL's
/// recursion: `dones[t]` says whether the episode ended *before* step t (so step t's obs is a
/// reset), `next_done` likewise for the step after the rollout.
pub fn gae(
    rewards: &[f32],
    values: &[f32],
    dones: &[f32],
    next_value: f32,
    next_done: f32,
    gamma: f32,
    lambda: f32,
) -> Vec<f32> {
    let n = rewards.len();
    let mut adv = vec![0f32; n];
    let mut last = 0f32;
    for t in (0..n).rev() {
        let (nonterminal, nv) = if t == n - 1 {
            (1.0 - next_done, next_value)
        } else {
            (1.0 - dones[t + 1], values[t + 1])
        };
        let delta = rewards[t] + gamma * nv * nonterminal - values[t];
        last = delta + gamma * lambda * nonterminal * last;
        adv[t] = last;
    }
    adv
}

/// Trains PPO on `env_id` (made with `kwargs`); `on_iteration` sees every log row as it is made.
pub fn train(
    env_id: &str,
    kwargs: &Kwargs,
    cfg: &PpoConfig,
    on_iteration: &mut dyn FnMut(&PpoLogRow),
) -> Result<(PpoPolicy, Vec<PpoLogRow>)> {
    train_with_hooks(env_id, kwargs, cfg, |_, _, _| PlainPpo, None, on_iteration)
}

/// [`train`] with checkpoints in `checkpoint.dir`: a checkpoint found there is resumed
/// bit-exactly ([`super::train_checkpoint`]); its log rows are passed to `on_iteration` first.
pub fn train_checkpointed(
    env_id: &str,
    kwargs: &Kwargs,
    cfg: &PpoConfig,
    checkpoint: &TrainCheckpoint,
    on_iteration: &mut dyn FnMut(&PpoLogRow),
) -> Result<(PpoPolicy, Vec<PpoLogRow>)> {
    let plain = |_: usize, _: usize, _: &mut ChaCha12Rng| PlainPpo;
    train_with_hooks(env_id, kwargs, cfg, plain, Some(checkpoint), on_iteration)
}

/// PPO's loop with an extension's hooks ([`super::ppo_hooks`]). `make_hooks(obs_dim, act_dim,
/// rng)` builds them right after the actor-critic is initialised from the run's stream `rng`
/// (an extension's networks draw from it next). With `checkpoint` the loop saves itself every
/// `checkpoint.every` iterations and resumes bit-exactly from a checkpoint it finds there (its
/// log rows are passed to `on_iteration` first).
pub fn train_with_hooks<H: PpoHooks>(
    env_id: &str,
    kwargs: &Kwargs,
    cfg: &PpoConfig,
    make_hooks: impl FnOnce(usize, usize, &mut ChaCha12Rng) -> H,
    checkpoint: Option<&TrainCheckpoint>,
    on_iteration: &mut dyn FnMut(&PpoLogRow),
) -> Result<(PpoPolicy, Vec<PpoLogRow>)> {
    check_config(cfg)?;
    if checkpoint.is_some_and(|c| c.every == 0) {
        return Err(AlgoError::Invalid(
            "checkpoint interval must be ≥ 1 iteration".into(),
        ));
    }
    let mut t = Trainer::new(env_id, kwargs, cfg, make_hooks)?;
    // Resume: networks, optimisers and random streams from the files, the env by replaying the
    // recorded actions; a fresh run first removes stale actions of an unfinished first iteration.
    if let Some(ck) = checkpoint
        && train_checkpoint::resume_trainer(ck, &mut t)?
    {
        for row in &t.log {
            on_iteration(row);
        }
    }
    let clock = (std::time::Instant::now(), t.global_step);
    for it in t.iteration..t.iterations {
        let (next, row, actions) = t.iterate(it, clock)?;
        t = next;
        on_iteration(&row);
        t.log.push(row);
        t.iteration = it + 1;
        if let Some(ck) = checkpoint {
            train_checkpoint::append_actions(ck, &actions)?;
            if t.iteration % ck.every == 0 && t.iteration < t.iterations {
                train_checkpoint::save_trainer(ck, &t)?;
            }
        }
    }
    t.into_policy()
}

fn check_config(cfg: &PpoConfig) -> Result<()> {
    if cfg.num_steps == 0
        || cfg.update_epochs == 0
        || cfg.num_minibatches == 0
        || !cfg.num_steps.is_multiple_of(cfg.num_minibatches)
        || cfg.total_steps < cfg.num_steps
    {
        return Err(AlgoError::Invalid(format!(
            "num_steps ({}) must be a positive multiple of num_minibatches ({}) and at most total_steps ({}); update_epochs ({}) ≥ 1",
            cfg.num_steps, cfg.num_minibatches, cfg.total_steps, cfg.update_epochs
        )));
    }
    Ok(())
}

/// The loss's coefficients of `cfg`.
fn coefficients(cfg: &PpoConfig) -> LossCoefficients {
    LossCoefficients {
        clip_coef: cfg.clip_coef,
        clip_vloss: cfg.clip_vloss,
        ent_coef: cfg.ent_coef,
        vf_coef: cfg.vf_coef,
    }
}

/// One rollout of T steps (rows), as the update reads it.
struct Buffer {
    obs: Vec<f32>,
    act: Vec<f32>,
    logp: Vec<f32>,
    rew: Vec<f32>,
    /// 1 where the episode ended before the step (its observation is a reset).
    done: Vec<f32>,
    val: Vec<f32>,
    next_obs: Vec<f32>,
    /// 1 where s′ is terminal.
    term: Vec<f32>,
    /// Returns and lengths of the episodes that ended during the rollout.
    ep_r: Vec<f64>,
    ep_l: Vec<f64>,
}

/// Everything PPO's loop carries from one iteration to the next — what a training checkpoint
/// saves ([`Checkpointable`]).
struct Trainer<'a, H> {
    cfg: &'a PpoConfig,
    fingerprint: serde_json::Value,
    stepper: Stepper,
    /// ChaCha12 is the generator behind `StdRng` (same stream for the same seed); used directly
    /// because its position can be saved and restored.
    rng: ChaCha12Rng,
    model: ActorCritic,
    /// Adam (ε 1e-5) over every parameter of `model`, with its gradient buffers and the forward
    /// passes' records.
    opt: Adam,
    grads: ActorCritic,
    tapes: LossTapes,
    hooks: H,
    actor_cfg: MlpConfig,
    critic_cfg: MlpConfig,
    obs_dim: usize,
    act_dim: usize,
    /// Iterations completed, of `iterations`.
    iteration: usize,
    iterations: usize,
    global_step: usize,
    log: Vec<PpoLogRow>,
}

impl<'a, H: PpoHooks> Trainer<'a, H> {
    fn new(
        env_id: &str,
        kwargs: &Kwargs,
        cfg: &'a PpoConfig,
        make_hooks: impl FnOnce(usize, usize, &mut ChaCha12Rng) -> H,
    ) -> Result<Self> {
        let stepper = Stepper::new(env_id, kwargs, cfg)?;
        let obs_dim = stepper.env.observation_space().flat_dim();
        let act_dim = stepper.env.action_space().flat_dim();
        let mut rng = ChaCha12Rng::seed_from_u64(cfg.seed);
        let (actor_cfg, critic_cfg) = nets(obs_dim, act_dim, &cfg.hidden);
        let dev = device();
        let model = ActorCritic {
            actor: Dense::from_mlp(&actor_cfg.init_with(&dev, &mut rng)),
            critic: Dense::from_mlp(&critic_cfg.init_with(&dev, &mut rng)),
            log_std: vec![0.0; act_dim],
        };
        let hooks = make_hooks(obs_dim, act_dim, &mut rng);
        // The extension's settings keep the key "wocar" they had when Wocar-PPO was the only
        // extension, so checkpoints written before still resume.
        let fingerprint = serde_json::json!({
            "env": env_id,
            "kwargs": format!("{kwargs:?}"),
            "ppo": cfg,
            "wocar": hooks.fingerprint(),
        });
        Ok(Self {
            cfg,
            fingerprint,
            stepper,
            rng,
            opt: new_adam(&model),
            grads: model.zeros_like(),
            tapes: LossTapes::default(),
            model,
            hooks,
            actor_cfg,
            critic_cfg,
            obs_dim,
            act_dim,
            iteration: 0,
            iterations: cfg.total_steps / cfg.num_steps,
            global_step: 0,
            log: Vec::new(),
        })
    }

    /// Iteration `it`: a rollout, GAE, the hooks' per-rollout work, the updates; returns the log
    /// row and the rollout's actions. `clock` is when and at which step this process started.
    fn iterate(
        mut self,
        it: usize,
        clock: (std::time::Instant, usize),
    ) -> Result<(Self, PpoLogRow, Vec<f32>)> {
        let cfg = self.cfg;
        let lr = if cfg.anneal_lr {
            cfg.learning_rate * (1.0 - it as f64 / self.iterations as f64)
        } else {
            cfg.learning_rate
        };
        let (actor, critic) = (self.model.actor.clone(), self.model.critic.clone());
        let log_std = self.model.log_std.clone();
        let buf = self.collect(&actor, &critic, &log_std)?;
        let next_value = critic.forward_one(&self.stepper.next_obs)[0];
        let adv = gae(
            &buf.rew,
            &buf.val,
            &buf.done,
            next_value,
            self.stepper.next_done,
            cfg.gamma as f32,
            cfg.gae_lambda as f32,
        );
        let ret: Vec<f32> = adv.iter().zip(&buf.val).map(|(a, v)| a + v).collect();
        self.hooks.on_rollout(&Rollout {
            obs: &buf.obs,
            actions: &buf.act,
            rewards: &buf.rew,
            next_obs: &buf.next_obs,
            terminated: &buf.term,
            actor: &actor,
            log_std: &log_std,
            iteration: it,
            iterations: self.iterations,
            gamma: cfg.gamma as f32,
            update_epochs: cfg.update_epochs,
            num_minibatches: cfg.num_minibatches,
        });
        let (next, stats, n) = self.update(&buf, &adv, &ret, lr);
        self = next;
        let mean = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
        let mut row = PpoLogRow {
            global_step: self.global_step,
            episodic_return: mean(&buf.ep_r),
            episodic_length: mean(&buf.ep_l),
            learning_rate: lr,
            sps: (self.global_step - clock.1) as f64 / clock.0.elapsed().as_secs_f64(),
            value_loss: stats[0] / n,
            policy_loss: stats[1] / n,
            entropy: stats[2] / n,
            approx_kl: stats[3] / n,
            clipfrac: stats[4] / n,
            ..PpoLogRow::default()
        };
        self.hooks.log(&mut row, n);
        Ok((self, row, buf.act))
    }

    /// One rollout of T steps with actions sampled from N(μ(s), exp(log_std)²).
    fn collect(&mut self, actor: &Dense, critic: &Dense, log_std: &[f32]) -> Result<Buffer> {
        let (t_n, od, ad) = (self.cfg.num_steps, self.obs_dim, self.act_dim);
        let mut b = Buffer {
            obs: Vec::with_capacity(t_n * od),
            act: Vec::with_capacity(t_n * ad),
            logp: vec![0f32; t_n],
            rew: vec![0f32; t_n],
            done: vec![0f32; t_n],
            val: vec![0f32; t_n],
            next_obs: Vec::with_capacity(t_n * od),
            term: vec![0f32; t_n],
            ep_r: Vec::new(),
            ep_l: Vec::new(),
        };
        for t in 0..t_n {
            self.global_step += 1;
            let obs = &self.stepper.next_obs;
            b.obs.extend_from_slice(obs);
            b.done[t] = self.stepper.next_done;
            let mean = actor.forward_one(obs);
            b.val[t] = critic.forward_one(obs)[0];
            let mut a = Vec::with_capacity(ad);
            let mut lp = 0.0f32;
            for (m, ls) in mean.iter().zip(log_std) {
                let z: f32 = StandardNormal.sample(&mut self.rng);
                a.push(m + ls.exp() * z);
                lp += -0.5 * z * z - ls - 0.5 * LN_2PI;
            }
            b.logp[t] = lp;
            b.act.extend_from_slice(&a);
            let s = self.stepper.step(a)?;
            b.rew[t] = s.reward.clamp(-self.cfg.reward_clip, self.cfg.reward_clip) as f32;
            if let Some((r, l)) = s.episode {
                b.ep_r.push(r);
                b.ep_l.push(l);
            }
            b.term[t] = if s.terminated { 1.0 } else { 0.0 };
            match s.terminal_obs {
                Some(o) => b.next_obs.extend(o),
                None => b.next_obs.extend_from_slice(&self.stepper.next_obs),
            }
        }
        Ok(b)
    }

    /// `update_epochs` passes over the rollout in shuffled minibatches, one Adam step each (the
    /// gradient's joint norm clipped to `max_grad_norm` first); returns the summed diagnostics
    /// (value, policy loss, entropy, approx. KL, clip fraction) and the number of minibatches.
    fn update(mut self, buf: &Buffer, adv: &[f32], ret: &[f32], lr: f64) -> (Self, [f32; 5], f32) {
        // Learning only: the rollouts' physics keeps the default float mode.
        let _ftz = crate::nn::dense::FlushSubnormals::new();
        let t_n = self.cfg.num_steps;
        let mb = t_n / self.cfg.num_minibatches;
        let mut idx: Vec<usize> = (0..t_n).collect();
        let (mut stats, mut n_stats) = ([0f32; 5], 0f32);
        for _ in 0..self.cfg.update_epochs {
            idx.shuffle(&mut self.rng);
            for chunk in idx.chunks(mb) {
                self.grads.params_mut().for_each(|g| g.fill(0.0));
                let s = self.minibatch(buf, adv, ret, chunk);
                stats.iter_mut().zip(s).for_each(|(acc, x)| *acc += x);
                n_stats += 1.0;
                clip_grad_norm(self.grads.params_mut(), self.cfg.max_grad_norm);
                let (params, grads) = (self.model.params_mut(), self.grads.params());
                self.opt.step_params(lr, params, grads);
            }
        }
        (self, stats, n_stats)
    }

    /// The gradient of the minibatch of rows `chunk` into `self.grads` — clipped surrogate,
    /// (clipped) value loss, entropy bonus ([`super::ppo_loss`]) and the hooks' extra term — and
    /// its diagnostics.
    fn minibatch(&mut self, buf: &Buffer, adv: &[f32], ret: &[f32], chunk: &[usize]) -> [f32; 5] {
        let (od, ad) = (self.obs_dim, self.act_dim);
        let gather = |src: &[f32], w: usize| super::gather_rows(src, w, chunk);
        let obs = gather(&buf.obs, od);
        let mut av = standardize(gather(adv, 1));
        let mut mb = Minibatch {
            rows: chunk,
            obs: &obs,
            mean: &[],
        };
        self.hooks.shape_advantages(&mb, &mut av);
        let (act, old_logp) = (gather(&buf.act, ad), gather(&buf.logp, 1));
        let (returns, old_values) = (gather(ret, 1), gather(&buf.val, 1));
        let batch = LossBatch {
            obs: &obs,
            actions: &act,
            old_logp: &old_logp,
            advantages: &av,
            returns: &returns,
            old_values: &old_values,
        };
        let c = coefficients(self.cfg);
        let t = loss_and_gradients(&self.model, &batch, &c, &mut self.tapes, &mut self.grads);
        mb.mean = self.tapes.actor.output();
        let (actor, grads) = (&self.model.actor, &mut self.grads.actor);
        self.hooks.extra_loss(actor, &mb, grads);
        [
            t.value_loss,
            t.policy_loss,
            t.entropy,
            t.approx_kl,
            t.clipfrac,
        ]
    }

    /// The trained policy (actor mean, log-std, observation statistics) and the log.
    fn into_policy(self) -> Result<(PpoPolicy, Vec<PpoLogRow>)> {
        Ok((
            PpoPolicy {
                actor: self.model.actor.to_mlp(&device()),
                fast: self.model.actor,
                actor_config: self.actor_cfg,
                log_std: self.model.log_std,
                obs_rms: self.stepper.obs_rms,
                obs_clip: self.cfg.obs_clip,
            },
            self.log,
        ))
    }
}

/// Adam with ε = 1e-5 (CleanRL's) over every parameter of `model`.
fn new_adam(model: &ActorCritic) -> Adam {
    Adam::for_params(model.params())
}

impl<H: PpoHooks> Checkpointable for Trainer<'_, H> {
    fn fingerprint(&self) -> serde_json::Value {
        self.fingerprint.clone()
    }

    fn state(&self) -> Result<Saved> {
        Ok(Saved::new(SavedParts {
            fingerprint: self.fingerprint.clone(),
            iteration: self.iteration,
            global_step: self.global_step,
            rng: RngState::of(&self.rng),
            extension_rng: self.hooks.rng_state(),
            log_std: &self.model.log_std,
            log: self.log.iter().map(PpoLogRow::to_bits).collect(),
            obs_rms: &self.stepper.obs_rms,
        }))
    }

    fn write_files(&self, dir: &Path) -> Result<()> {
        let (actor, critic) = (&self.actor_cfg, &self.critic_cfg);
        let dev = device();
        let (a, c) = (
            self.model.actor.to_mlp(&dev),
            self.model.critic.to_mlp(&dev),
        );
        save_mlp(&dir.join("actor.mlp"), ACTOR_KIND, actor, &a)?;
        save_mlp(&dir.join("critic.mlp"), CRITIC_KIND, critic, &c)?;
        save_adam(&dir.join("model.adam"), MODEL_KIND, &self.opt)?;
        self.hooks.write_files(dir)
    }

    fn restore(&mut self, ck: &TrainCheckpoint, dir: &Path, saved: Saved) -> Result<()> {
        let bad = |m: String| AlgoError::Checkpoint {
            path: dir.display().to_string(),
            message: m,
        };
        let act_dim = self.act_dim;
        let saved_log: Option<Vec<PpoLogRow>> = saved
            .log_bits()
            .iter()
            .map(|r| PpoLogRow::from_bits(r))
            .collect();
        let saved_log_std = saved.log_std();
        let Some(saved_log) = saved_log.filter(|l| {
            saved.iteration <= self.iterations
                && saved.global_step == saved.iteration * self.cfg.num_steps
                && l.len() == saved.iteration
                && saved_log_std.len() == act_dim
        }) else {
            return Err(bad("inconsistent training checkpoint".into()));
        };
        let dev = device();
        let load = |file: &str, kind: &str, cfg: &MlpConfig| -> Result<Dense> {
            Ok(Dense::from_mlp(&load_mlp(
                &dir.join(file),
                kind,
                cfg,
                &dev,
            )?))
        };
        self.model = ActorCritic {
            actor: load("actor.mlp", ACTOR_KIND, &self.actor_cfg)?,
            critic: load("critic.mlp", CRITIC_KIND, &self.critic_cfg)?,
            log_std: saved_log_std,
        };
        let lengths: Vec<usize> = self.model.params().map(Vec::len).collect();
        self.opt = load_adam(&dir.join("model.adam"), MODEL_KIND, &lengths)?;
        self.rng = saved.rng.restore().map_err(bad)?;
        self.hooks.restore(dir, saved.extension_rng.as_ref())?;
        let actions = train_checkpoint::read_actions(ck, saved.global_step * act_dim)?;
        for a in actions.chunks_exact(act_dim) {
            self.stepper.step(a.to_vec())?;
        }
        if !saved.replay_matches(&self.stepper.obs_rms) {
            return Err(bad(
                "replaying the recorded actions did not rebuild the environment the checkpoint \
                 saw (made by another build, or a damaged actions.f32); delete the folder to \
                 start again"
                    .into(),
            ));
        }
        (self.global_step, self.iteration) = (saved.global_step, saved.iteration);
        self.log = saved_log;
        Ok(())
    }
}

type Wrapped = NormalizeReward<ClipAction<RecordEpisodeStatistics<Box<dyn Env>>>>;

/// The environment side of the loop: CleanRL's wrapper stack, spelled out, and the running
/// observation statistics (kept here, where they stay reachable for the saved policy), advanced
/// one action at a time. Training and a checkpoint's replay share it.
struct Stepper {
    env: Wrapped,
    obs_rms: RunningMeanStd,
    raw: Vec<f64>,
    /// The normalised observation the next action is taken on.
    next_obs: Vec<f32>,
    /// Whether the episode ended at the last step (`next_obs` is then a reset observation).
    next_done: f32,
    obs_clip: f64,
}

struct Stepped {
    reward: f64,
    terminated: bool,
    /// (return, length) when an episode ended.
    episode: Option<(f64, f64)>,
    /// s′ normalised, when the episode ended (otherwise s′ is `next_obs`).
    terminal_obs: Option<Vec<f32>>,
}

impl Stepper {
    fn new(env_id: &str, kwargs: &Kwargs, cfg: &PpoConfig) -> Result<Self> {
        let env = serl_envs::make_with(env_id, kwargs)?;
        let mut env = NormalizeReward::new(
            ClipAction::new(RecordEpisodeStatistics::new(env)),
            cfg.gamma,
        );
        let obs_dim = env.observation_space().flat_dim();
        let raw = env
            .reset(Some(cfg.seed))?
            .0
            .into_vector()
            .ok_or_else(|| AlgoError::Invalid("PPO needs vector observations".into()))?;
        let mut obs_rms = RunningMeanStd::new(obs_dim);
        obs_rms.update(&raw);
        let next_obs = normalize_obs(&obs_rms, &raw, cfg.obs_clip);
        Ok(Self {
            env,
            obs_rms,
            raw,
            next_obs,
            next_done: 0.0,
            obs_clip: cfg.obs_clip,
        })
    }

    fn step(&mut self, a: Vec<f32>) -> Result<Stepped> {
        let s = self.env.step(&Action::Continuous(a))?;
        let done = s.done();
        self.next_done = if done { 1.0 } else { 0.0 };
        let episode = match (s.info.get("episode_r"), s.info.get("episode_l")) {
            (Some(r), Some(l)) => Some((r, l)),
            _ => None,
        };
        let step_obs = s.obs.into_vector().expect("vector observations");
        let mut terminal_obs = None;
        if done {
            terminal_obs = Some(normalize_obs(&self.obs_rms, &step_obs, self.obs_clip));
            self.raw = self
                .env
                .reset(None)?
                .0
                .into_vector()
                .expect("vector observations");
        } else {
            self.raw = step_obs;
        }
        self.obs_rms.update(&self.raw);
        self.next_obs = normalize_obs(&self.obs_rms, &self.raw, self.obs_clip);
        Ok(Stepped {
            reward: s.reward,
            terminated: s.terminated,
            episode,
            terminal_obs,
        })
    }
}

/// Mean undiscounted return of `episodes` deterministic episodes (action means), seeds `seed..`.
pub fn evaluate(
    policy: &PpoPolicy,
    env: &mut dyn Env,
    episodes: usize,
    seed: u64,
) -> Result<Vec<f64>> {
    let mut rng = StdRng::seed_from_u64(seed);
    super::evaluate_with(env, episodes, seed, &mut |v| policy.act(v, true, &mut rng))
}
