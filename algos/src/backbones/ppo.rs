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
//! Two differences from CleanRL, both stated: burn clips the gradient norm per parameter tensor,
//! CleanRL over all parameters jointly; and an episode's end, terminated or truncated, stops
//! bootstrapping in GAE as in CleanRL (`next_done`).
use super::train_checkpoint::{self, RngState, TrainCheckpoint};
use super::wocar_ppo::{QBatch, WocarConfig, WocarState};
use crate::error::{AlgoError, Result};
use crate::nn::{
    Activation, Mlp, MlpConfig, device, load_mlp, load_optimizer, load_policy_dir, save_mlp,
    save_optimizer, save_policy_dir,
};
use burn::grad_clipping::GradientClippingConfig;
use burn::module::{Module, Param};
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Tensor, TensorData};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha12Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use serl_envs::wrappers::{ClipAction, NormalizeReward, RecordEpisodeStatistics, RunningMeanStd};
use serl_envs::{Action, Env, Kwargs};
use std::path::Path;

const LN_2PI: f32 = 1.837_877_1;
const POLICY_FORMAT: &str = "serl-bench/ppo-policy/1";
/// What the checkpoint files hold (checked on load).
const ACTOR_KIND: &str = "ppo/actor_mean";
const CRITIC_KIND: &str = "ppo/critic";
const MODEL_KIND: &str = "ppo/actor_critic";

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

/// Actor mean, critic and the state-independent log-std, trained together by one optimiser.
#[derive(Module, Debug)]
pub struct ActorCritic {
    pub actor: Mlp,
    pub critic: Mlp,
    pub log_std: Param<Tensor<1>>,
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
    device: Device,
}

impl PpoPolicy {
    /// Normalises and clips a raw observation as during training (statistics frozen).
    pub fn normalize(&self, obs: &[f64]) -> Vec<f32> {
        normalize_obs(&self.obs_rms, obs, self.obs_clip)
    }
    /// The action mean for a raw observation.
    pub fn mean(&self, obs: &[f64]) -> Vec<f32> {
        self.actor.forward_one(&self.normalize(obs), &self.device)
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
            actor: p.actor,
            actor_config: p.config,
            log_std,
            obs_rms,
            obs_clip,
            device,
        })
    }
}

/// One row of training metrics (CleanRL's namespaced names).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PpoLogRow {
    pub global_step: usize,
    #[serde(rename = "charts/episodic_return")]
    pub episodic_return: Option<f64>,
    #[serde(rename = "charts/episodic_length")]
    pub episodic_length: Option<f64>,
    #[serde(rename = "charts/learning_rate")]
    pub learning_rate: f64,
    #[serde(rename = "charts/SPS")]
    pub sps: f64,
    #[serde(rename = "losses/value_loss")]
    pub value_loss: f32,
    #[serde(rename = "losses/policy_loss")]
    pub policy_loss: f32,
    #[serde(rename = "losses/entropy")]
    pub entropy: f32,
    #[serde(rename = "losses/approx_kl")]
    pub approx_kl: f32,
    #[serde(rename = "losses/clipfrac")]
    pub clipfrac: f32,
    /// Wocar-PPO only: the worst-case Q loss, the SGLD regulariser, ε and κ_wst.
    #[serde(rename = "losses/worst_q_loss")]
    pub worst_q_loss: Option<f32>,
    #[serde(rename = "losses/robust_reg")]
    pub robust_reg: Option<f32>,
    #[serde(rename = "charts/eps")]
    pub eps: Option<f32>,
    #[serde(rename = "charts/kappa_wst")]
    pub kappa_wst: Option<f32>,
}

impl PpoLogRow {
    /// The CSV columns of [`to_csv`](Self::to_csv), CleanRL's names.
    pub const COLUMNS: &[&str] = &[
        "global_step",
        "charts/episodic_return",
        "charts/episodic_length",
        "charts/learning_rate",
        "charts/SPS",
        "losses/value_loss",
        "losses/policy_loss",
        "losses/entropy",
        "losses/approx_kl",
        "losses/clipfrac",
        "losses/worst_q_loss",
        "losses/robust_reg",
        "charts/eps",
        "charts/kappa_wst",
    ];
    /// One CSV line (no newline); missing values are empty cells.
    pub fn to_csv(&self) -> String {
        let v = serde_json::to_value(self).expect("row serialises");
        Self::COLUMNS
            .iter()
            .map(|c| {
                if v[*c].is_null() {
                    String::new()
                } else {
                    v[*c].to_string()
                }
            })
            .collect::<Vec<_>>()
            .join(",")
    }
}

/// (x − mean) / (std + 1e-8) with the unbiased std, as PyTorch's `std()` in CleanRL.
fn standardize(mut v: Vec<f32>) -> Vec<f32> {
    let b = v.len() as f32;
    let m = v.iter().sum::<f32>() / b;
    let sd = (v.iter().map(|x| (x - m).powi(2)).sum::<f32>() / (b - 1.0).max(1.0)).sqrt();
    v.iter_mut().for_each(|x| *x = (*x - m) / (sd + 1e-8));
    v
}

fn t2(v: Vec<f32>, rows: usize, cols: usize, d: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(v, [rows, cols]), d)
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
    train_impl(env_id, kwargs, cfg, None, None, on_iteration)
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
    train_impl(env_id, kwargs, cfg, None, Some(checkpoint), on_iteration)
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

fn log_std_of(model: &ActorCritic) -> Result<Vec<f32>> {
    model
        .log_std
        .val()
        .into_data()
        .try_to_vec::<f32>()
        .map_err(|e| AlgoError::Invalid(format!("{e:?}")))
}

/// PPO's loop; with `wocar` it is Wocar-PPO (the three additions of [`super::wocar_ppo`]); with
/// `checkpoint` it saves itself every `checkpoint.every` iterations and resumes from a checkpoint
/// it finds.
pub(crate) fn train_impl(
    env_id: &str,
    kwargs: &Kwargs,
    cfg: &PpoConfig,
    wocar: Option<&WocarConfig>,
    checkpoint: Option<&TrainCheckpoint>,
    on_iteration: &mut dyn FnMut(&PpoLogRow),
) -> Result<(PpoPolicy, Vec<PpoLogRow>)> {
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
    if checkpoint.is_some_and(|c| c.every == 0) {
        return Err(AlgoError::Invalid(
            "checkpoint interval must be ≥ 1 iteration".into(),
        ));
    }
    let mut stepper = Stepper::new(env_id, kwargs, cfg)?;
    let obs_dim = stepper.env.observation_space().flat_dim();
    let act_dim = stepper.env.action_space().flat_dim();
    // ChaCha12 is the generator behind `StdRng` (same stream for the same seed); used directly
    // because its position can be saved and restored.
    let mut rng = ChaCha12Rng::seed_from_u64(cfg.seed);
    let train_dev = device().autodiff();
    let plain = device();
    let (actor_cfg, critic_cfg) = nets(obs_dim, act_dim, &cfg.hidden);
    let mut model = ActorCritic {
        actor: actor_cfg.init_with(&train_dev, &mut rng),
        critic: critic_cfg.init_with(&train_dev, &mut rng),
        log_std: Param::from_tensor(Tensor::zeros([act_dim], &train_dev)),
    };
    let mut robust = wocar.map(|w| WocarState::new(w, obs_dim, act_dim, &mut rng));
    let new_opt = || {
        AdamConfig::new()
            .with_epsilon(1e-5)
            .with_grad_clipping(Some(GradientClippingConfig::Norm(cfg.max_grad_norm)))
            .init()
    };
    let mut opt = new_opt();
    let (t_n, iterations) = (cfg.num_steps, cfg.total_steps / cfg.num_steps);
    let mb = t_n / cfg.num_minibatches;
    let mut log = Vec::new();
    let (mut global_step, mut first_it) = (0, 0);
    let fingerprint = serde_json::json!({
        "env": env_id,
        "kwargs": format!("{kwargs:?}"),
        "ppo": cfg,
        "wocar": wocar,
    });
    // Resume: networks, optimisers and random streams from the files, the env by replaying the
    // recorded actions.
    if let Some(ck) = checkpoint
        && let Some((dir, saved)) = train_checkpoint::load(ck, &fingerprint)?
    {
        let bad = |m: String| AlgoError::Checkpoint {
            path: dir.display().to_string(),
            message: m,
        };
        let (saved_log, saved_log_std) = (saved.log(), saved.log_std());
        if saved.iteration > iterations
            || saved.global_step != saved.iteration * t_n
            || saved_log
                .as_ref()
                .is_none_or(|l| l.len() != saved.iteration)
            || saved_log_std.len() != act_dim
        {
            return Err(bad("inconsistent training checkpoint".into()));
        }
        let actor = load_mlp(&dir.join("actor.mlp"), ACTOR_KIND, &actor_cfg, &train_dev)?;
        let critic = load_mlp(
            &dir.join("critic.mlp"),
            CRITIC_KIND,
            &critic_cfg,
            &train_dev,
        )?;
        let log_std = Tensor::from_data(TensorData::new(saved_log_std, [act_dim]), &train_dev);
        let loaded = ActorCritic {
            actor,
            critic,
            log_std: Param::from_tensor(log_std),
        };
        let (o, ids) = load_optimizer(
            &dir.join("model.optim"),
            MODEL_KIND,
            new_opt(),
            loaded.param_ids().len(),
        )?;
        model = loaded.with_param_ids(&ids)?;
        opt = o;
        rng = saved.rng.restore().map_err(bad)?;
        if let Some(w) = wocar {
            let r = saved
                .wocar_rng
                .as_ref()
                .ok_or_else(|| bad("no Wocar-PPO state in a Wocar-PPO checkpoint".into()))?;
            robust = Some(WocarState::load_state(w, obs_dim, act_dim, &dir, r)?);
        }
        let actions = train_checkpoint::read_actions(ck, saved.global_step * act_dim)?;
        for a in actions.chunks_exact(act_dim) {
            stepper.step(a.to_vec())?;
        }
        if !saved.replay_matches(&stepper.obs_rms) {
            return Err(bad(
                "replaying the recorded actions did not rebuild the environment the checkpoint \
                 saw (made by another build, or a damaged actions.f32); delete the folder to \
                 start again"
                    .into(),
            ));
        }
        (global_step, first_it) = (saved.global_step, saved.iteration);
        log = saved_log.expect("checked");
        for row in &log {
            on_iteration(row);
        }
    } else if let Some(ck) = checkpoint {
        // A fresh run: no stale actions from an unfinished first iteration.
        train_checkpoint::remove(ck)?;
    }
    let start = std::time::Instant::now();
    let start_step = global_step;
    for it in first_it..iterations {
        let lr = if cfg.anneal_lr {
            cfg.learning_rate * (1.0 - it as f64 / iterations as f64)
        } else {
            cfg.learning_rate
        };
        let acting = model.valid();
        let log_std = log_std_of(&acting)?;
        let (mut next_obs_b, mut term_b) = (Vec::with_capacity(t_n * obs_dim), vec![0f32; t_n]);
        let (mut obs_b, mut act_b, mut logp_b, mut rew_b, mut done_b, mut val_b) = (
            Vec::with_capacity(t_n * obs_dim),
            Vec::with_capacity(t_n * act_dim),
            vec![0f32; t_n],
            vec![0f32; t_n],
            vec![0f32; t_n],
            vec![0f32; t_n],
        );
        let (mut ep_r, mut ep_l) = (Vec::new(), Vec::new());
        for t in 0..t_n {
            global_step += 1;
            obs_b.extend_from_slice(&stepper.next_obs);
            done_b[t] = stepper.next_done;
            let mean = acting.actor.forward_one(&stepper.next_obs, &plain);
            val_b[t] = acting.critic.forward_one(&stepper.next_obs, &plain)[0];
            let mut a = Vec::with_capacity(act_dim);
            let mut lp = 0.0f32;
            for (m, ls) in mean.iter().zip(&log_std) {
                let z: f32 = StandardNormal.sample(&mut rng);
                a.push(m + ls.exp() * z);
                lp += -0.5 * z * z - ls - 0.5 * LN_2PI;
            }
            logp_b[t] = lp;
            act_b.extend_from_slice(&a);
            let s = stepper.step(a)?;
            rew_b[t] = s.reward.clamp(-cfg.reward_clip, cfg.reward_clip) as f32;
            if let Some((r, l)) = s.episode {
                ep_r.push(r);
                ep_l.push(l);
            }
            term_b[t] = if s.terminated { 1.0 } else { 0.0 };
            match s.terminal_obs {
                Some(o) => next_obs_b.extend(o),
                None => next_obs_b.extend_from_slice(&stepper.next_obs),
            }
        }
        let (next_obs, next_done) = (&stepper.next_obs, stepper.next_done);
        // GAE.
        let next_value = acting.critic.forward_one(next_obs, &plain)[0];
        let adv = gae(
            &rew_b,
            &val_b,
            &done_b,
            next_value,
            next_done,
            cfg.gamma as f32,
            cfg.gae_lambda as f32,
        );
        let ret: Vec<f32> = adv.iter().zip(&val_b).map(|(a, v)| a + v).collect();
        // Wocar-PPO: worst-case Q on this rollout, then Q̲(s, a) for the robust advantage.
        let (eps, kappa) = wocar.map_or((0.0, 0.0), |w| {
            (w.eps_at(it, iterations), w.kappa_wst_at(it, iterations))
        });
        let (mut worst_q_loss, mut q_sa) = (None, Vec::new());
        if let Some(w) = robust.as_mut() {
            let batch = QBatch {
                obs: &obs_b,
                actions: &act_b,
                rewards: &rew_b,
                next_obs: &next_obs_b,
                terminated: &term_b,
            };
            worst_q_loss = Some(w.update_q(
                &acting.actor,
                &batch,
                eps,
                cfg.gamma as f32,
                cfg.update_epochs,
                cfg.num_minibatches,
            ));
            q_sa = w.q_values(&obs_b, &act_b);
        }
        let mut reg_sum = 0f32;
        // Optimise.
        let mut idx: Vec<usize> = (0..t_n).collect();
        let (mut stats, mut n_stats) = ([0f32; 5], 0f32);
        // Wocar-PPO: the regulariser's adversarial states, found once per rollout against the
        // actor of the rollout (the public code searches per minibatch; see wocar_ppo.rs).
        let (mut log_std_now, mut adv_obs) = (Vec::new(), Vec::new());
        if let (Some(w), true) = (robust.as_mut(), eps > 0.0) {
            log_std_now = log_std.clone();
            adv_obs = w.adversarial_states(&acting.actor, &obs_b, &log_std_now, eps);
        }
        for _ in 0..cfg.update_epochs {
            idx.shuffle(&mut rng);
            for chunk in idx.chunks(mb) {
                let b = chunk.len();
                let gather = |src: &[f32], w: usize| -> Vec<f32> {
                    chunk
                        .iter()
                        .flat_map(|&i| src[i * w..(i + 1) * w].iter().copied())
                        .collect()
                };
                let o = t2(gather(&obs_b, obs_dim), b, obs_dim, &train_dev);
                let a = t2(gather(&act_b, act_dim), b, act_dim, &train_dev);
                let old_lp = t2(gather(&logp_b, 1), b, 1, &train_dev);
                let mut av = standardize(gather(&adv, 1));
                if !q_sa.is_empty() {
                    let qn = standardize(gather(&q_sa, 1));
                    av.iter_mut().zip(qn).for_each(|(a, q)| *a += kappa * q);
                }
                let adv_t = t2(av, b, 1, &train_dev);
                let ret_t = t2(gather(&ret, 1), b, 1, &train_dev);
                let old_v = t2(gather(&val_b, 1), b, 1, &train_dev);

                let mean = model.actor.forward(o.clone());
                let log_std = model.log_std.val().unsqueeze::<2>();
                let z = (a - mean) / log_std.clone().exp();
                let new_lp = (z.clone() * z * (-0.5) - log_std.clone() - 0.5 * LN_2PI).sum_dim(1);
                let log_ratio = new_lp - old_lp;
                let ratio = log_ratio.clone().exp();
                let pg1 = -adv_t.clone() * ratio.clone();
                let pg2 = -adv_t
                    * ratio
                        .clone()
                        .clamp(1.0 - cfg.clip_coef, 1.0 + cfg.clip_coef);
                let pg_loss = pg1.max_pair(pg2).mean();
                let v = model.critic.forward(o);
                let v_loss = if cfg.clip_vloss {
                    let unclipped = (v.clone() - ret_t.clone()).powi_scalar(2);
                    let vc = old_v.clone() + (v - old_v).clamp(-cfg.clip_coef, cfg.clip_coef);
                    let clipped = (vc - ret_t).powi_scalar(2);
                    unclipped.max_pair(clipped).mean() * 0.5
                } else {
                    (v - ret_t).powi_scalar(2).mean() * 0.5
                };
                let entropy = (log_std + 0.5 + 0.5 * LN_2PI).sum();
                let mut loss =
                    pg_loss.clone() - entropy.clone() * cfg.ent_coef + v_loss.clone() * cfg.vf_coef;
                if let (Some(w), true) = (robust.as_ref(), eps > 0.0) {
                    let reg = w.regulariser(
                        &model.actor,
                        &gather(&obs_b, obs_dim),
                        &gather(&adv_obs, obs_dim),
                        &log_std_now,
                    );
                    let k = w.cfg.kappa_reg;
                    reg_sum += reg.clone().into_scalar::<f32>();
                    loss = loss + reg * k;
                }
                // Diagnostics, as CleanRL logs them.
                let approx_kl = ((ratio.clone() - 1.0) - log_ratio).mean();
                let clipfrac = (ratio - 1.0)
                    .abs()
                    .greater_elem(cfg.clip_coef)
                    .float()
                    .mean();
                for (k, t) in [v_loss.clone(), pg_loss, entropy, approx_kl, clipfrac]
                    .into_iter()
                    .enumerate()
                {
                    stats[k] += t.into_scalar::<f32>();
                }
                n_stats += 1.0;
                let grads = GradientsParams::from_grads(loss.backward(), &model);
                model = opt.step(lr, model, grads);
            }
        }
        let row = PpoLogRow {
            global_step,
            episodic_return: (!ep_r.is_empty())
                .then(|| ep_r.iter().sum::<f64>() / ep_r.len() as f64),
            episodic_length: (!ep_l.is_empty())
                .then(|| ep_l.iter().sum::<f64>() / ep_l.len() as f64),
            learning_rate: lr,
            sps: (global_step - start_step) as f64 / start.elapsed().as_secs_f64(),
            value_loss: stats[0] / n_stats,
            policy_loss: stats[1] / n_stats,
            entropy: stats[2] / n_stats,
            approx_kl: stats[3] / n_stats,
            clipfrac: stats[4] / n_stats,
            worst_q_loss,
            robust_reg: wocar.map(|_| reg_sum / n_stats),
            eps: wocar.map(|_| eps),
            kappa_wst: wocar.map(|_| kappa),
        };
        on_iteration(&row);
        log.push(row);
        if let Some(ck) = checkpoint {
            train_checkpoint::append_actions(ck, &act_b)?;
            if (it + 1) % ck.every == 0 && it + 1 < iterations {
                let saved = train_checkpoint::Saved::new(
                    fingerprint.clone(),
                    it + 1,
                    global_step,
                    RngState::of(&rng),
                    robust.as_ref().map(|w| w.rng_state()),
                    &log_std_of(&model.valid())?,
                    &log,
                    &stepper.obs_rms,
                );
                let write = |dir: &Path| -> Result<()> {
                    let acting = model.valid();
                    save_mlp(
                        &dir.join("actor.mlp"),
                        ACTOR_KIND,
                        &actor_cfg,
                        &acting.actor,
                    )?;
                    save_mlp(
                        &dir.join("critic.mlp"),
                        CRITIC_KIND,
                        &critic_cfg,
                        &acting.critic,
                    )?;
                    save_optimizer(
                        &dir.join("model.optim"),
                        MODEL_KIND,
                        &opt,
                        &model.param_ids(),
                    )?;
                    match robust.as_ref() {
                        Some(w) => w.save_state(dir),
                        None => Ok(()),
                    }
                };
                train_checkpoint::save(ck, &saved, &write)?;
            }
        }
    }
    let acting = model.valid();
    let log_std = log_std_of(&acting)?;
    Ok((
        PpoPolicy {
            actor: acting.actor,
            actor_config: actor_cfg,
            log_std,
            obs_rms: stepper.obs_rms,
            obs_clip: cfg.obs_clip,
            device: plain,
        },
        log,
    ))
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
