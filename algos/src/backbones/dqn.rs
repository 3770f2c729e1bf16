//! DQN (Mnih et al. 2015) for discrete actions on image observations, with the usual extensions
//! as settings, in CleanRL's `dqn_atari.py` order:
//!
//! - ε-greedy acting, ε linear from `eps_start` to `eps_end` over `eps_fraction` of the steps
//!   (εz-greedy with `ez_mu > 0`: a random action is held for a zeta-distributed number of steps);
//! - a replay buffer of `buffer_size` transitions. Each step's observation is stored once, and a
//!   transition's next observation is the following step's, so a stacked frame costs one copy
//!   per step. Observations are bytes, scaled by 1/255 when fed to the network;
//! - every `train_freq` steps after `learning_starts`, `gradient_steps` Adam steps, each on a
//!   minibatch of Huber losses (δ = 1) between Q(s, a) and y = r + γ (1 − d) Q′(s′, a′). With
//!   `double`, a′ is the online network's argmax (van Hasselt et al. 2016); otherwise it is
//!   Q′'s own max;
//! - `learning_rate_end`: Adam's learning rate decayed linearly to it after `learning_starts`
//!   (over `learning_rate_decay_steps` steps, then held; unset: until the last step);
//! - the target network Q′ is copied from Q every `target_update` steps;
//! - `n_step` returns (Sutton 1988; Rainbow's multi-step target): y = Σ_{k<n} γ^k r_{t+k} +
//!   γ^n (1 − d) Q′(s_{t+n}, a′), the window cut at an episode's end;
//! - `munchausen` (Vieillard et al. 2020, [`super::munchausen`]): y = r + α·clip(τ ln π′(a|s), l₀, 0) +
//!   γ (1 − d) Σ π′(a′|s′)(Q′(s′, a′) − τ ln π′(a′|s′)) with π′ = softmax(Q′/τ), in place of
//!   double DQN's target;
//! - `quantiles` (QR-DQN, Dabney et al. 2018, [`super::quantile_regression`]): the network gives N
//!   quantiles of the return per action (Q their mean) and learns them with the quantile Huber
//!   loss against T θ_j = r + γ (1 − d) θ′_j(s′, a′), a′ picked on the means as above;
//! - `dueling` (Wang et al. 2016): the network's last layer has 1 + |A| outputs (V, A) and
//!   Q = V + A − mean(A);
//! - `per`: prioritized replay (Schaul et al. 2016, [`super::prioritized_replay`]): minibatches
//!   drawn in proportion to |δ|^α, each loss weighted by its importance weight. RADIAL's robust
//!   term stays unweighted;
//! - `update_threads`: the minibatch cut into that many shards, each passed forward and back on a
//!   thread of its own (a pool the learner keeps), the gradients summed in shard order
//!   (deterministic for a shard count), fused with Adam's step on two threads.
//!
//! The network ([`crate::nn::conv::ConvNet`]) is `conv` convolutions (ReLU, valid padding) then
//! fully connected `hidden` layers; `conv = []` makes it an MLP on the flattened frame.
//! [`NATURE_CNN`] is the paper-size network (Mnih et al. 2015; RADIAL-DQN's); the default is a
//! smaller one for 42×42 frames on a CPU (docs/games/README.md).
//!
//! **RADIAL-DQN** (Oikarinen et al. 2021, its public code), with `radial` set: the loss is
//! κ·L_std + (1 − κ)·L_adv, where with IBP bounds [lo, hi] of Q over the L∞ ball of radius ε_t
//! around s (clipped to the pixel range [0, 1]), the batch's action a_t, and
//! q_diff(a) = max(0, Q(s, a_t) − Q(s, a)) (no gradient),
//! L_adv = mean_batch Σ_a q_diff(a) · max(0, hi(a) − lo(a_t) + q_diff(a)/2): the loss is large
//! where an action worse than a_t could, under attack, look better than it. ε_t ramps linearly
//! from 0 to `eps` after `start_fraction` of the steps, over `ramp_fraction` of them (RADIAL
//! trains a standard DQN first and then fine-tunes robustly, ramping ε over 4M frames; the
//! fractions scale that to a budget). The standard term is this DQN's Huber loss; RADIAL's code
//! uses min(δ², |δ|), which differs by at most a factor 2 in scale.
use super::dqn_checkpoint::{self, DqnSaved, RowBits};
use super::ez_greedy::{self, Explorer, Running};
use super::munchausen::MunchausenConfig;
use super::prioritized_replay::{PerConfig, Priorities};
use super::quantile_regression::{self as qr, QuantileConfig};
use super::train_checkpoint::{RngState, TrainCheckpoint};
use crate::error::{AlgoError, Result};
use crate::nn::conv::{ConvNet, ConvSpec, ConvTape, IbpTape};
use crate::nn::dense::{self, Adam, AdamStep};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha12Rng;
use serde::{Deserialize, Serialize};
use serl_envs::{Action, Env, Obs, Space};

/// The Nature CNN's convolutions (32@8s4 → 64@4s2 → 64@3s1), followed by a 512-unit layer.
pub const NATURE_CNN: [ConvSpec; 3] = [
    ConvSpec {
        channels: 32,
        kernel: 8,
        stride: 4,
    },
    ConvSpec {
        channels: 64,
        kernel: 4,
        stride: 2,
    },
    ConvSpec {
        channels: 64,
        kernel: 3,
        stride: 1,
    },
];

/// DQN's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DqnConfig {
    pub total_steps: usize,
    pub buffer_size: usize,
    pub learning_starts: usize,
    pub batch_size: usize,
    pub gamma: f32,
    pub learning_rate: f64,
    /// Adam's learning rate at the end of its decay: it decays linearly from `learning_rate` at
    /// `learning_starts` to this at `total_steps` (SB3's `linear_schedule`; None: constant).
    pub learning_rate_end: Option<f64>,
    /// Steps after `learning_starts` over which the rate decays to `learning_rate_end`, then
    /// held there or decayed on to `learning_rate_final` (None: until `total_steps`). Without
    /// `learning_rate_end` it has no effect.
    pub learning_rate_decay_steps: Option<usize>,
    /// A second linear decay after `learning_rate_decay_steps`: from `learning_rate_end` on to
    /// this at `total_steps` instead of holding `learning_rate_end` (None: held). It needs both
    /// of them set.
    pub learning_rate_final: Option<f64>,
    pub train_freq: usize,
    /// Minibatch updates every `train_freq` steps (SB3's `gradient_steps`).
    pub gradient_steps: usize,
    pub target_update: usize,
    pub eps_start: f64,
    pub eps_end: f64,
    pub eps_fraction: f64,
    /// εz-greedy's duration exponent μ ([`super::ez_greedy`]): a random action is held for n ~ z(n) ∝
    /// n^(−μ) further steps (Dabney et al. 2021: μ = 2); 0 is plain ε-greedy.
    pub ez_mu: f64,
    /// Convolutions before the fully connected layers (empty: an MLP).
    pub conv: Vec<ConvSpec>,
    pub hidden: Vec<usize>,
    pub dueling: bool,
    pub double: bool,
    /// Rewards summed before bootstrapping: y = Σ_{k<n} γ^k r_{t+k} + γ^n Q′(s_{t+n}, a′)
    /// (1: one-step DQN; the window stops at an episode's end).
    pub n_step: usize,
    /// RADIAL-DQN's robust loss (None: plain DQN).
    pub radial: Option<RadialConfig>,
    /// Munchausen DQN's target ([`super::munchausen`]) instead of double DQN's or Q′'s max
    /// (None: not used; it needs `double = false`). Left out of a config's JSON when unset, so
    /// the run folders written before it existed still resume.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub munchausen: Option<MunchausenConfig>,
    /// QR-DQN's quantiles and loss ([`super::quantile_regression`]; None: one Q value per action
    /// and the Huber TD loss). Left out of the JSON when unset, as `munchausen`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub quantiles: Option<QuantileConfig>,
    /// Prioritized replay ([`super::prioritized_replay`]; None: uniform draws).
    pub per: Option<PerConfig>,
    /// Adam's ε (None: burn's 1e-5, [`dense::Adam`]). Dopamine's Rainbow and data-efficient
    /// Rainbow use 1.5e-4 (0.01 / 32, with a rate of 6.25e-5 and 1e-4). Left out of the JSON
    /// when unset, as `munchausen`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub adam_eps: Option<f32>,
    /// Threads of an update: the minibatch is cut into this many shards, each passed forward
    /// and back on its own thread, their gradients added in shard order. The numbers depend on
    /// it (the sums' order), not on the threads' timing; 1 is the one-thread update.
    pub update_threads: usize,
    pub seed: u64,
}

impl Default for DqnConfig {
    fn default() -> Self {
        Self {
            total_steps: 500_000,
            buffer_size: 100_000,
            learning_starts: 10_000,
            batch_size: 32,
            gamma: 0.99,
            learning_rate: 1e-4,
            learning_rate_end: None,
            learning_rate_decay_steps: None,
            learning_rate_final: None,
            train_freq: 4,
            gradient_steps: 1,
            target_update: 1000,
            eps_start: 1.0,
            eps_end: 0.01,
            eps_fraction: 0.1,
            ez_mu: 0.0,
            conv: vec![
                ConvSpec {
                    channels: 16,
                    kernel: 4,
                    stride: 2,
                },
                ConvSpec {
                    channels: 32,
                    kernel: 3,
                    stride: 2,
                },
            ],
            hidden: vec![256],
            dueling: true,
            double: true,
            n_step: 1,
            radial: None,
            munchausen: None,
            quantiles: None,
            per: None,
            adam_eps: None,
            update_threads: 1,
            seed: 0,
        }
    }
}

/// RADIAL-DQN's robust term (module doc).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RadialConfig {
    /// Weight of the standard loss: κ·L_std + (1 − κ)·L_adv (RADIAL: 0.8).
    pub kappa: f32,
    /// The attack radius ε reached at the end of the ramp, in pixel units / 255 (the paper's
    /// Table 3 Atari ε: 3/255).
    pub eps: f32,
    /// Share of the steps trained as plain DQN before the robust term starts.
    pub start_fraction: f64,
    /// Share of the steps over which ε ramps from 0 to `eps`.
    pub ramp_fraction: f64,
}

impl Default for RadialConfig {
    fn default() -> Self {
        Self {
            kappa: 0.8,
            eps: 3.0 / 255.0,
            start_fraction: 0.5,
            ramp_fraction: 0.25,
        }
    }
}

impl RadialConfig {
    /// ε at `step` of `total` (0 before the robust phase).
    pub fn eps_at(&self, step: usize, total: usize) -> f32 {
        let t = step as f64 / total.max(1) as f64 - self.start_fraction;
        if t < 0.0 {
            return 0.0;
        }
        let ramp = if self.ramp_fraction > 0.0 {
            (t / self.ramp_fraction).min(1.0)
        } else {
            1.0
        };
        self.eps * ramp as f32
    }
}

/// A trained Q-network: acts greedily.
pub struct DqnPolicy {
    pub net: ConvNet,
    pub actions: usize,
    pub dueling: bool,
    /// Quantiles per action (QR-DQN; 1: one Q value per action).
    pub quantiles: usize,
}

impl DqnPolicy {
    /// Q(s, ·) of `rows` observations (bytes / 255).
    pub fn q_values(&self, x: &[f32], rows: usize) -> Vec<f32> {
        self.q_of(&self.net.forward(x, rows))
    }
    /// The greedy action on an image observation.
    pub fn act(&self, obs: &Obs) -> Result<usize> {
        let x = scaled(obs)?;
        if x.len() != self.net.input_size() {
            return Err(AlgoError::Invalid(format!(
                "DQN acts on {} values, got {}",
                self.net.input_size(),
                x.len()
            )));
        }
        Ok(argmax(&self.q_values(&x, 1)))
    }
    /// Q from the network's output rows (the dueling combine when dueling, the quantiles' mean
    /// with quantiles).
    pub fn q_of(&self, out: &[f32]) -> Vec<f32> {
        q_from_output(out, self.actions, self.dueling, self.quantiles)
    }
    /// ∂L/∂output from ∂L/∂Q.
    pub fn q_grad_to_output(&self, dq: &[f32]) -> Vec<f32> {
        if self.quantiles == 1 {
            return uncombine(dq, self.actions, self.dueling);
        }
        let dz = qr::spread(dq, self.quantiles, self.actions);
        uncombine(&dz, self.actions, self.dueling)
    }
    /// Writes the Q-network to `dir` (net.json, weights.bin) with `meta` beside the actions.
    pub fn save(&self, dir: &std::path::Path, mut meta: serde_json::Value) -> Result<()> {
        meta["algo"] = "dqn".into();
        meta["actions"] = self.actions.into();
        meta["dueling"] = self.dueling.into();
        meta["quantiles"] = self.quantiles.into();
        self.net.save(dir, meta)
    }
    /// Reads a policy [`DqnPolicy::save`] wrote, with its meta.
    pub fn load(dir: &std::path::Path) -> Result<(DqnPolicy, serde_json::Value)> {
        let (net, meta) = ConvNet::load(dir)?;
        let actions = meta["actions"].as_u64().unwrap_or(0) as usize;
        let dueling = meta["dueling"].as_bool().unwrap_or(false);
        // Policies saved before QR-DQN have no `quantiles`: one value per action.
        let quantiles = meta["quantiles"].as_u64().unwrap_or(1) as usize;
        Ok((Self::of_net(net, actions, (dueling, quantiles), dir)?, meta))
    }
    /// The policy of a Q-network read from `dir` (a training checkpoint's, say): `actions`
    /// outputs, one more (V) when `dueling`, `quantiles` times over; other output counts are
    /// refused.
    pub fn of_net(
        net: ConvNet,
        actions: usize,
        (dueling, quantiles): (bool, usize),
        dir: &std::path::Path,
    ) -> Result<DqnPolicy> {
        let want = quantiles * (actions + usize::from(dueling));
        if actions == 0 || quantiles == 0 || net.output_size() != want {
            return Err(AlgoError::Checkpoint {
                path: dir.display().to_string(),
                message: format!(
                    "{actions} actions (dueling {dueling}, {quantiles} quantiles) do not match \
                     the network's {} outputs",
                    net.output_size()
                ),
            });
        }
        Ok(DqnPolicy {
            net,
            actions,
            dueling,
            quantiles,
        })
    }
}

/// The dueling combine Q = V + A − mean(A) as a `[1 + a, a]` matrix (for IBP, folded into the
/// last layer).
pub fn dueling_matrix(a: usize) -> Vec<f32> {
    let mut c = vec![0f32; (1 + a) * a];
    for q in 0..a {
        c[q] = 1.0;
        for b in 0..a {
            c[(1 + b) * a + q] = if b == q { 1.0 } else { 0.0 } - 1.0 / a as f32;
        }
    }
    c
}

/// Q from the network's output rows: itself, or V + A − mean(A) when dueling.
fn combine(out: &[f32], a: usize, dueling: bool) -> Vec<f32> {
    if !dueling {
        return out.to_vec();
    }
    out.chunks_exact(a + 1)
        .flat_map(|row| {
            let mean = row[1..].iter().sum::<f32>() / a as f32;
            row[1..].iter().map(move |adv| row[0] + adv - mean)
        })
        .collect()
}

/// Q from the network's output rows: [`combine`], then with `quantiles` > 1 the quantiles'
/// mean (the output holds each quantile's row in turn).
fn q_from_output(out: &[f32], a: usize, dueling: bool, quantiles: usize) -> Vec<f32> {
    let q = combine(out, a, dueling);
    if quantiles == 1 {
        return q;
    }
    qr::means(&q, quantiles, a)
}

/// ∂L/∂output from ∂L/∂Q (the transpose of [`combine`]).
fn uncombine(dq: &[f32], a: usize, dueling: bool) -> Vec<f32> {
    if !dueling {
        return dq.to_vec();
    }
    dq.chunks_exact(a)
        .flat_map(|row| {
            let sum: f32 = row.iter().sum();
            std::iter::once(sum).chain(row.iter().map(move |d| d - sum / a as f32))
        })
        .collect()
}

/// The index of the largest value (the first of ties).
pub fn argmax(v: &[f32]) -> usize {
    (0..v.len()).fold(0, |k, i| if v[i] > v[k] { i } else { k })
}

/// The bytes of an image observation.
fn image_bytes(obs: &Obs) -> Result<&[u8]> {
    obs.as_image()
        .map(|i| i.data.as_slice())
        .ok_or_else(|| AlgoError::Invalid("DQN needs image observations".into()))
}

/// `v as f32 / 255.0` for every byte, computed once: the same bits as the division, without one
/// per pixel (the minibatch gather of an update converts ≈ 450k bytes).
static UNIT: [f32; 256] = {
    let mut t = [0f32; 256];
    let mut i = 0;
    while i < 256 {
        t[i] = i as f32 / 255.0;
        i += 1;
    }
    t
};

/// An image observation as the network's input: bytes / 255.
pub fn scaled(obs: &Obs) -> Result<Vec<f32>> {
    Ok(image_bytes(obs)?
        .iter()
        .map(|&v| UNIT[v as usize])
        .collect())
}

/// Rows of bytes / 255, one after another, into `out` (cleared first; its allocation reused).
fn scale_rows_into<'a>(rows: impl Iterator<Item = &'a [u8]>, out: &mut Vec<f32>) {
    out.clear();
    for r in rows {
        out.extend(r.iter().map(|&v| UNIT[v as usize]));
    }
}

/// A minibatch's slots and their loss weights.
type Batch = (Vec<usize>, Vec<f32>);

/// The replay buffer: observation t at slot t mod capacity, with its action, reward and end.
#[derive(Clone)]
struct Replay {
    dim: usize,
    cap: usize,
    obs: Vec<u8>,
    /// The observation after slot t when the episode ended there (the next slot holds a reset).
    last_obs: Vec<Option<Vec<u8>>>,
    actions: Vec<usize>,
    rewards: Vec<f32>,
    terminal: Vec<bool>,
    len: usize,
    next: usize,
    /// The slots' priorities under prioritized replay (None: uniform draws).
    prio: Option<Priorities>,
}

impl Replay {
    fn new(dim: usize, cap: usize, per: Option<&PerConfig>) -> Self {
        Self {
            prio: per.map(|c| Priorities::new(c.clone(), cap)),
            dim,
            cap,
            obs: vec![0; dim * cap],
            last_obs: vec![None; cap],
            actions: vec![0; cap],
            rewards: vec![0.0; cap],
            terminal: vec![false; cap],
            len: 0,
            next: 0,
        }
    }
    /// Stores (s, a, r, terminated) and, when the episode ended, its final observation.
    fn push(&mut self, s: &[u8], a: usize, r: f32, terminated: bool, end_obs: Option<Vec<u8>>) {
        let i = self.next;
        self.obs[i * self.dim..(i + 1) * self.dim].copy_from_slice(s);
        (self.actions[i], self.rewards[i], self.terminal[i]) = (a, r, terminated);
        self.last_obs[i] = end_obs;
        if let Some(p) = &mut self.prio {
            p.stored(i);
        }
        self.next = (i + 1) % self.cap;
        self.len = (self.len + 1).min(self.cap);
    }
    /// A slot whose `n`-step window is complete ([`Replay::window`]).
    fn sample(&self, n: usize, rng: &mut impl Rng) -> usize {
        loop {
            let i = rng.random_range(0..self.len);
            if self.window(i, n, 1.0).is_some() {
                return i;
            }
        }
    }
    /// `bs` slots with complete `n`-step windows and their loss weights: uniform draws of
    /// weight 1, or stratified prioritized draws with their importance weights at `beta` over
    /// the minibatch's largest ([`super::prioritized_replay`]; a draw whose window is incomplete
    /// is drawn again from the whole mass).
    fn sample_batch(&self, bs: usize, n: usize, beta: f64, rng: &mut impl Rng) -> Batch {
        let Some(p) = &self.prio else {
            return (
                (0..bs).map(|_| self.sample(n, rng)).collect(),
                vec![1.0; bs],
            );
        };
        let seg = p.total() / bs as f64;
        let idx: Vec<usize> = (0..bs)
            .map(|k| {
                let mut i = p.find((k as f64 + rng.random::<f64>()) * seg);
                while self.window(i, n, 1.0).is_none() {
                    i = p.find(rng.random::<f64>() * p.total());
                }
                i
            })
            .collect();
        let w: Vec<f64> = idx.iter().map(|&i| p.weight(i, self.len, beta)).collect();
        let max = w.iter().copied().fold(0.0, f64::max);
        (idx, w.iter().map(|&v| (v / max) as f32).collect())
    }
    /// The `n`-step return from slot `i`: (Σ_k γ^k r_{i+k}, the bootstrap's discount — γ^m after
    /// m rewards, 0 when the episode terminated — and the slot whose next observation is
    /// bootstrapped). The window stops at the episode's end; None when it would need a step not
    /// stored yet.
    fn window(&self, i: usize, n: usize, gamma: f32) -> Option<(f32, f32, usize)> {
        let (mut ret, mut disc, mut j) = (0f32, 1f32, i);
        for k in 0..n.max(1) {
            if k > 0 {
                j = (j + 1) % self.cap;
                if j == self.next {
                    return None; // past the newest step
                }
            }
            ret += disc * self.rewards[j];
            disc *= gamma;
            if self.terminal[j] {
                return Some((ret, 0.0, j));
            }
            if self.last_obs[j].is_some() {
                break;
            }
        }
        ((j + 1) % self.cap != self.next || self.last_obs[j].is_some()).then_some((ret, disc, j))
    }
    fn next_obs(&self, i: usize) -> &[u8] {
        match &self.last_obs[i] {
            Some(o) => o,
            None => {
                let j = (i + 1) % self.cap;
                &self.obs[j * self.dim..(j + 1) * self.dim]
            }
        }
    }
}

/// One logged row.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct DqnLogRow {
    pub step: usize,
    pub epsilon: f64,
    pub loss: f32,
    /// The return of the episode that ended at this step, if one did.
    pub episodic_return: Option<f64>,
}

/// The frame's (H, W, C) and the number of actions; bad settings refused before any step.
fn check(env: &dyn Env, cfg: &DqnConfig) -> Result<((usize, usize, usize), usize)> {
    let Space::Discrete(d) = env.action_space() else {
        return Err(AlgoError::Invalid("DQN needs discrete actions".into()));
    };
    let shape = match env.observation_space() {
        Space::Box(b) if b.shape.len() == 3 => (b.shape[0], b.shape[1], b.shape[2]),
        _ => return Err(AlgoError::Invalid("DQN needs image observations".into())),
    };
    cfg.validate()?;
    Ok((shape, d.n))
}

impl DqnConfig {
    /// Adam's learning rate at `step`: `learning_rate_end`'s linear decay, if set, and after it
    /// `learning_rate_final`'s, if set.
    pub fn learning_rate_at(&self, step: usize) -> f64 {
        let Some(end) = self.learning_rate_end else {
            return self.learning_rate;
        };
        let after = step.saturating_sub(self.learning_starts);
        let rest = self.total_steps.saturating_sub(self.learning_starts);
        let span = self.learning_rate_decay_steps.unwrap_or(rest);
        let lerp = |a: f64, b: f64, done: usize, of: usize| {
            let t = (done as f64 / of.max(1) as f64).min(1.0);
            a * (1.0 - t) + b * t
        };
        match self.learning_rate_final {
            Some(last) if after > span => lerp(end, last, after - span, rest.saturating_sub(span)),
            _ => lerp(self.learning_rate, end, after, span),
        }
    }
    /// Quantiles per action: `quantiles`' N, or 1 (one Q value).
    pub fn quantile_count(&self) -> usize {
        self.quantiles.as_ref().map_or(1, |q| q.n)
    }
    /// Every setting's key as in the JSON form, those the JSON leaves out while unset
    /// (`munchausen`, `quantiles`) included: what a `KEY=VALUE` override may name.
    pub fn keys(&self) -> Vec<String> {
        let all = DqnConfig {
            munchausen: Some(MunchausenConfig::default()),
            quantiles: Some(QuantileConfig::default()),
            adam_eps: Some(self.adam_eps.unwrap_or(dense::ADAM_EPSILON)),
            ..self.clone()
        };
        match serde_json::to_value(all) {
            Ok(serde_json::Value::Object(m)) => m.keys().cloned().collect(),
            _ => Vec::new(),
        }
    }
    /// The settings' own checks (those that need no env), for a caller to run before any work.
    pub fn validate(&self) -> Result<()> {
        if self.batch_size == 0
            || self.train_freq == 0
            || self.gradient_steps == 0
            || self.target_update == 0
            || self.n_step == 0
            || self.buffer_size < 2 * self.n_step.max(1)
        {
            return Err(AlgoError::Invalid(
                "DQN: batch_size, train_freq, gradient_steps, target_update and n_step ≥ 1, \
                 buffer_size ≥ 2·n_step"
                    .into(),
            ));
        }
        if self.update_threads == 0 || self.update_threads > self.batch_size {
            return Err(AlgoError::Invalid(format!(
                "DQN: update_threads must be in 1..=batch_size ({}), got {}",
                self.batch_size, self.update_threads
            )));
        }
        ez_greedy::check_mu(self.ez_mu)?;
        let lrs = [
            Some(self.learning_rate),
            self.learning_rate_end,
            self.learning_rate_final,
        ];
        if lrs
            .iter()
            .flatten()
            .any(|lr| !(lr.is_finite() && *lr > 0.0))
        {
            return Err(AlgoError::Invalid(format!(
                "DQN: learning_rate, learning_rate_end and learning_rate_final must be positive, \
                 got {}, {:?} and {:?}",
                self.learning_rate, self.learning_rate_end, self.learning_rate_final
            )));
        }
        if self.adam_eps.is_some_and(|e| !(e.is_finite() && e > 0.0)) {
            return Err(AlgoError::Invalid(format!(
                "DQN: adam_eps must be positive, got {:?}",
                self.adam_eps
            )));
        }
        if self.learning_rate_final.is_some()
            && (self.learning_rate_end.is_none() || self.learning_rate_decay_steps.is_none())
        {
            return Err(AlgoError::Invalid(
                "DQN: learning_rate_final continues the decay after learning_rate_decay_steps: \
                 set learning_rate_end and learning_rate_decay_steps too"
                    .into(),
            ));
        }
        if self.learning_rate_decay_steps == Some(0) {
            return Err(AlgoError::Invalid(
                "DQN: learning_rate_decay_steps must be ≥ 1 (unset it to decay until the last step)"
                    .into(),
            ));
        }
        if let Some(p) = &self.per {
            p.check().map_err(AlgoError::Invalid)?;
        }
        if let Some(m) = &self.munchausen {
            m.check().map_err(AlgoError::Invalid)?;
            if self.double {
                return Err(AlgoError::Invalid(
                    "DQN: munchausen's target replaces double DQN's: set double=false with it"
                        .into(),
                ));
            }
        }
        if let Some(q) = &self.quantiles {
            q.check().map_err(AlgoError::Invalid)?;
            if self.munchausen.is_some() || self.radial.is_some() {
                return Err(AlgoError::Invalid(
                    "DQN: quantiles (QR-DQN) go with neither munchausen nor radial".into(),
                ));
            }
        }
        if let Some(r) = &self.radial {
            let unit = |x: f64| (0.0..=1.0).contains(&x);
            if !unit(r.kappa as f64)
                || r.eps.is_nan()
                || r.eps < 0.0
                || !unit(r.start_fraction)
                || !unit(r.ramp_fraction)
            {
                return Err(AlgoError::Invalid(format!(
                    "RADIAL-DQN: kappa, start_fraction and ramp_fraction in [0, 1], eps ≥ 0 (got {r:?})"
                )));
            }
        }
        Ok(())
    }
}

/// The learner: online and target networks with Adam.
struct Learner {
    q: ConvNet,
    target: ConvNet,
    grads: ConvNet,
    adam: Adam,
    /// The minibatch's shards (`update_threads` of them; shard 0 on the calling thread).
    shards: Vec<Shard>,
    /// Acting's pass (one observation).
    tape_act: ConvTape,
    /// RADIAL's IBP pass (its buffers reused from update to update).
    ibp: IbpTape,
    /// Threads for shards 1.. of an update and for the upper halves of its Adam step (kept from
    /// update to update; None with one shard).
    pool: Option<rayon::ThreadPool>,
}

impl Learner {
    fn new(q: ConvNet, threads: usize) -> Self {
        Self {
            target: q.clone(),
            grads: q.zeros_like(),
            adam: Adam::for_params(q.params()),
            shards: (0..threads.max(1))
                .map(|k| Shard {
                    grads: (k > 0).then(|| q.zeros_like()),
                    ..Shard::default()
                })
                .collect(),
            tape_act: ConvTape::default(),
            ibp: IbpTape::default(),
            pool: (threads > 1).then(|| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads - 1)
                    .thread_name(|k| format!("dqn-shard-{}", k + 1))
                    .build()
                    .expect("the update's threads")
            }),
            q,
        }
    }
}

/// A share of a minibatch's rows with its passes' buffers (reused from update to update).
#[derive(Default)]
struct Shard {
    /// The online pass on s.
    tape: ConvTape,
    /// The next observations' passes (target and online).
    tape_next: ConvTape,
    /// Its gradient (None for shard 0, which adds into the learner's).
    grads: Option<ConvNet>,
    /// Its rows' observations and next observations as network input.
    s: Vec<f32>,
    s2: Vec<f32>,
}

/// A minibatch as sampled: rows, importance weights, n-step windows (return, discount, next).
struct Minibatch {
    idx: Vec<usize>,
    weights: Vec<f32>,
    windows: Vec<(f32, f32, usize)>,
}

/// A shard's result: Σ w·Huber over its rows, their TD errors and Q rows.
type ShardOut = (f32, Vec<f32>, Vec<f32>);

/// The TD part of an update on the minibatch rows `rows`: the target and online passes, the
/// weighted Huber losses, and their gradient (×`kappa`, over the whole batch's `bs` rows) added
/// into `grads`.
#[allow(clippy::too_many_arguments)]
fn shard_td(
    sh: &mut Shard,
    grads: &mut ConvNet,
    (q_net, target): (&ConvNet, &ConvNet),
    rb: &Replay,
    mb: &Minibatch,
    rows: std::ops::Range<usize>,
    cfg: &DqnConfig,
    (a, kappa, bs): (usize, f32, usize),
) -> ShardOut {
    let n = rows.len();
    let idx = &mb.idx[rows.clone()];
    let dim = rb.dim;
    scale_rows_into(
        idx.iter().map(|&i| &rb.obs[i * dim..(i + 1) * dim]),
        &mut sh.s,
    );
    scale_rows_into(
        mb.windows[rows.clone()].iter().map(|w| rb.next_obs(w.2)),
        &mut sh.s2,
    );
    target.forward_tape(&sh.s2, n, &mut sh.tape_next);
    let q2t = combine(sh.tape_next.output(), a, cfg.dueling);
    // Without double DQN, Q′ picks its own next action: no copy of its rows.
    let q2o = cfg.double.then(|| {
        q_net.forward_tape_again(&mut sh.tape_next);
        combine(sh.tape_next.output(), a, cfg.dueling)
    });
    let q2o = q2o.as_deref().unwrap_or(&q2t);
    let (q, targets) = online_and_targets(sh, (q_net, target), n, cfg, a, (&q2t, q2o));
    let scale = (rb, mb, (kappa, bs as f32));
    let (dq, loss, tds) = match &cfg.quantiles {
        Some(qc) => quantile_losses(qc, &q, (&q2t, q2o), scale, rows, a),
        None => td_losses(&q, &targets, scale, rows, a),
    };
    let dout = uncombine(&dq, a, cfg.dueling);
    q_net.backward(&sh.tape, &dout, Some(grads), false);
    (loss, tds, q)
}

/// A shard's losses' inputs: the buffer, the minibatch, and the gradient's scale κ / (batch size),
/// as (κ, batch size).
type LossScale<'a> = (&'a Replay, &'a Minibatch, (f32, f32));

/// DQN's weighted Huber losses (δ = 1) on the minibatch rows `rows` with Q rows `q`: ∂L/∂Q (×
/// the scale), Σ w·Huber and the TD errors.
fn td_losses(
    q: &[f32],
    targets: &Targets,
    (rb, mb, (kappa, bs)): LossScale,
    rows: std::ops::Range<usize>,
    a: usize,
) -> (Vec<f32>, f32, Vec<f32>) {
    let n = rows.len();
    let (mut dq, mut loss, mut tds) = (vec![0f32; n * a], 0f32, Vec::with_capacity(n));
    for (k, r) in rows.enumerate() {
        let (i, (ret, disc, _)) = (mb.idx[r], mb.windows[r]);
        let y = ret + targets.bonus(k, rb.actions[i]) + disc * targets.next_value(k);
        let d = q[k * a + rb.actions[i]] - y;
        let huber = if d.abs() <= 1.0 {
            0.5 * d * d
        } else {
            d.abs() - 0.5
        };
        loss += mb.weights[r] * huber;
        dq[k * a + rb.actions[i]] = kappa * mb.weights[r] * d.clamp(-1.0, 1.0) / bs;
        tds.push(d);
    }
    (dq, loss, tds)
}

/// QR-DQN's weighted quantile Huber losses on the minibatch rows `rows`
/// ([`super::quantile_regression`]), from the per-quantile rows (`[rows, N, a]`) of the online
/// pass on s (`z`), the target pass on s′ (`z2t`) and the pass that picks a′ (`z2o`, on the
/// quantiles' means): ∂L/∂z (× the scale), Σ w·L, and each row's L as its priority.
fn quantile_losses(
    qc: &QuantileConfig,
    z: &[f32],
    (z2t, z2o): (&[f32], &[f32]),
    (rb, mb, (kappa, bs)): LossScale,
    rows: std::ops::Range<usize>,
    a: usize,
) -> (Vec<f32>, f32, Vec<f32>) {
    let nq = qc.n;
    let pick = qr::means(z2o, nq, a);
    let (mut dz, mut loss, mut tds) = (vec![0f32; z.len()], 0f32, Vec::with_capacity(rows.len()));
    let (mut theta, mut target, mut grad) = (vec![0f32; nq], vec![0f32; nq], vec![0f32; nq]);
    for (k, r) in rows.enumerate() {
        let (act, (ret, disc, _)) = (rb.actions[mb.idx[r]], mb.windows[r]);
        let next = argmax(&pick[k * a..(k + 1) * a]);
        for j in 0..nq {
            theta[j] = z[(k * nq + j) * a + act];
            target[j] = ret + disc * z2t[(k * nq + j) * a + next];
        }
        let l = qc.loss_and_grad(&theta, &target, &mut grad);
        loss += mb.weights[r] * l;
        for (j, g) in grad.iter().enumerate() {
            dz[(k * nq + j) * a + act] = kappa * mb.weights[r] * g / bs;
        }
        tds.push(l);
    }
    (dz, loss, tds)
}

/// What a shard's targets bootstrap from, row by row: double DQN's (or plain DQN's) Q′(s′, a′),
/// or Munchausen's soft value of s′ and bonus on (s, a) ([`super::munchausen`]).
enum Targets<'a> {
    Greedy {
        a: usize,
        q2t: &'a [f32],
        q2o: &'a [f32],
    },
    Munchausen {
        m: &'a MunchausenConfig,
        a: usize,
        q2t: &'a [f32],
        /// Q′(s, ·), the target network's values of the rows' own observations.
        qt: Vec<f32>,
    },
}

impl Targets<'_> {
    /// Row `k`'s bootstrap value: Q′(s′, argmax of `q2o`), or Munchausen's V′_τ(s′).
    fn next_value(&self, k: usize) -> f32 {
        match self {
            Targets::Greedy { a, q2t, q2o } => {
                let row = k * a..(k + 1) * a;
                q2t[row.start + argmax(&q2o[row])]
            }
            Targets::Munchausen { m, a, q2t, .. } => m.soft_value(&q2t[k * a..(k + 1) * a]),
        }
    }
    /// Row `k`'s reward bonus for its action `act`: 0, or Munchausen's α·clip(τ ln π′(a|s)).
    fn bonus(&self, k: usize, act: usize) -> f32 {
        match self {
            Targets::Greedy { .. } => 0.0,
            Targets::Munchausen { m, a, qt, .. } => m.bonus(&qt[k * a..(k + 1) * a], act),
        }
    }
}

/// The online pass on the shard's s (on `sh.tape`, for the backward pass) and its Q rows, with
/// the targets' inputs. Munchausen needs Q′(s, ·) too: the target network passes s first and the
/// online network reuses that pass's im2col ([`ConvNet::forward_tape_again`]).
fn online_and_targets<'a>(
    sh: &mut Shard,
    (q_net, target): (&ConvNet, &ConvNet),
    n: usize,
    cfg: &'a DqnConfig,
    a: usize,
    (q2t, q2o): (&'a [f32], &'a [f32]),
) -> (Vec<f32>, Targets<'a>) {
    let targets = match &cfg.munchausen {
        Some(m) => {
            target.forward_tape(&sh.s, n, &mut sh.tape);
            let qt = combine(sh.tape.output(), a, cfg.dueling);
            q_net.forward_tape_again(&mut sh.tape);
            Targets::Munchausen { m, a, q2t, qt }
        }
        None => {
            q_net.forward_tape(&sh.s, n, &mut sh.tape);
            Targets::Greedy { a, q2t, q2o }
        }
    };
    (combine(sh.tape.output(), a, cfg.dueling), targets)
}

/// [`shard_td`] on every shard of the learner, shard k > 0 on the learner's pool (with subnormals
/// flushed, as on the calling thread). Shard 0's gradient goes into the learner's, the others' stay
/// in their shards until [`sum_and_step`] (or [`add_shard_grads`]) adds them in shard order, so the
/// numbers depend on the shard count, never on the threads' timing.
fn sharded_td(
    l: &mut Learner,
    rb: &Replay,
    mb: &Minibatch,
    cfg: &DqnConfig,
    ak: (usize, f32),
) -> Vec<ShardOut> {
    let bs = mb.idx.len();
    let (a, kappa) = ak;
    let (chunk, n) = shard_split(bs, l.shards.len());
    let Learner {
        q,
        target,
        grads,
        shards,
        pool,
        ..
    } = l;
    let nets = (&*q, &*target);
    let (first, rest) = shards.split_at_mut(1);
    let mut outs: Vec<Option<ShardOut>> = (0..n).map(|_| None).collect();
    let (out0, out_rest) = outs.split_at_mut(1);
    // Every shard's pass differs only in its shard, gradient and rows (a `Copy` closure: shared refs).
    let td = move |sh: &mut Shard, g: &mut ConvNet, rows| {
        Some(shard_td(sh, g, nets, rb, mb, rows, cfg, (a, kappa, bs)))
    };
    let mut first_shard = || out0[0] = td(&mut first[0], grads, 0..chunk.min(bs));
    match pool {
        Some(pool) if n > 1 => pool.in_place_scope(|scope| {
            for (k, (sh, slot)) in rest.iter_mut().zip(out_rest).enumerate() {
                let rows = (k + 1) * chunk..((k + 2) * chunk).min(bs);
                scope.spawn(move |_| {
                    let _ftz = dense::FlushSubnormals::new();
                    let mut g = sh.grads.take().expect("a shard's gradient");
                    *slot = td(sh, &mut g, rows);
                    sh.grads = Some(g);
                });
            }
            first_shard();
        }),
        _ => first_shard(),
    }
    outs.into_iter()
        .map(|o| o.expect("every shard ran"))
        .collect()
}

/// `bs` rows on `threads` shards: shards of `chunk` rows, the last one shorter (5 rows on 4
/// threads are 2 + 2 + 1), so `n` ≤ `threads` of them hold rows. Returns (chunk, n).
fn shard_split(bs: usize, threads: usize) -> (usize, usize) {
    let chunk = bs.div_ceil(threads.min(bs));
    (chunk, bs.div_ceil(chunk))
}

/// The gradients of the `used` shards after the first added into the learner's in shard order
/// (and zeroed).
fn add_shard_grads(l: &mut Learner, used: usize) {
    for sh in l.shards.iter_mut().skip(1).take(used - 1) {
        let g = sh.grads.as_mut().expect("a shard's gradient");
        for (dst, src) in l.grads.params_mut().zip(g.params_mut()) {
            dst.iter_mut().zip(src.iter_mut()).for_each(|(d, s)| {
                *d += *s;
                *s = 0.0;
            });
        }
    }
}

/// One parameter tensor's share of [`sum_and_step`]: its parameters, the learner's gradient, the
/// shards' gradients still to add (in shard order) and Adam's moments.
struct StepPart<'a> {
    p: &'a mut [f32],
    g: &'a mut [f32],
    shards: Vec<&'a mut [f32]>,
    m: &'a mut [f32],
    v: &'a mut [f32],
}

impl<'a> StepPart<'a> {
    /// Cut in two at the middle: the lower and the upper half.
    fn halves(self) -> (StepPart<'a>, StepPart<'a>) {
        let at = self.p.len() / 2;
        let (p0, p1) = self.p.split_at_mut(at);
        let (g0, g1) = self.g.split_at_mut(at);
        let (m0, m1) = self.m.split_at_mut(at);
        let (v0, v1) = self.v.split_at_mut(at);
        let (s0, s1) = self.shards.into_iter().map(|s| s.split_at_mut(at)).unzip();
        let lower = StepPart {
            p: p0,
            g: g0,
            shards: s0,
            m: m0,
            v: v0,
        };
        (
            lower,
            StepPart {
                p: p1,
                g: g1,
                shards: s1,
                m: m1,
                v: v1,
            },
        )
    }

    /// g ← g + Σ shards (each zeroed), Adam's step along g, g ← 0, block by block (in cache).
    /// Compiled for AVX-512 too and chosen at run time (16 lanes instead of the default target's
    /// 4: its square roots and divisions were 14 % of a `--dqn-preset small` Pong step); every
    /// operation is elementwise and Rust never fuses a multiply with an add, so both give the
    /// same bits.
    fn run(self, step: &AdamStep) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU supports the feature the function is compiled for.
            return unsafe { self.run_avx512(step) };
        }
        self.run_plain(step)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn run_avx512(self, step: &AdamStep) {
        self.run_plain(step)
    }

    #[inline(always)]
    fn run_plain(self, step: &AdamStep) {
        const BLOCK: usize = 2048;
        let StepPart {
            p,
            g,
            mut shards,
            m,
            v,
        } = self;
        for (b, ((p, g), (m, v))) in p
            .chunks_mut(BLOCK)
            .zip(g.chunks_mut(BLOCK))
            .zip(m.chunks_mut(BLOCK).zip(v.chunks_mut(BLOCK)))
            .enumerate()
        {
            for s in shards.iter_mut() {
                let s = &mut s[b * BLOCK..b * BLOCK + g.len()];
                g.iter_mut().zip(s.iter_mut()).for_each(|(d, s)| {
                    *d += *s;
                    *s = 0.0;
                });
            }
            step.apply_inline(p, g, m, v);
            g.fill(0.0);
        }
    }
}

/// Adam's step along the learner's gradient, the gradients of shards 1..`fold` added into it
/// first (in shard order, as [`add_shard_grads`] does; `fold` ≤ 1: none), then every gradient
/// zeroed. With two or more shards each tensor's upper half is summed and stepped on a second
/// thread. Every step is elementwise, so the bits are those of the sum then the step on one thread.
fn sum_and_step(l: &mut Learner, lr: f64, fold: usize) {
    let step = l.adam.next_step(lr);
    let Learner {
        q,
        grads,
        adam,
        shards,
        pool,
        ..
    } = l;
    let mut shard_params: Vec<_> = shards
        .iter_mut()
        .skip(1)
        .take(fold.saturating_sub(1))
        .map(|sh| sh.grads.as_mut().expect("a shard's gradient").params_mut())
        .collect();
    let parts = q
        .params_mut()
        .zip(grads.params_mut())
        .zip(adam.moments_mut())
        .map(|((p, g), (m, v))| StepPart {
            p,
            g,
            shards: shard_params
                .iter_mut()
                .map(|it| &mut it.next().expect("a shard's tensor")[..])
                .collect(),
            m,
            v,
        });
    let Some(pool) = pool else {
        parts.for_each(|part| part.run(&step));
        return;
    };
    let (lower, upper): (Vec<_>, Vec<_>) = parts.map(StepPart::halves).unzip();
    pool.in_place_scope(|scope| {
        scope.spawn(|_| {
            let _ftz = dense::FlushSubnormals::new();
            upper.into_iter().for_each(|part| part.run(&step));
        });
        lower.into_iter().for_each(|part| part.run(&step));
    });
}

/// One minibatch update at radius `eps` (RADIAL's term when > 0); returns the loss.
fn update(
    l: &mut Learner,
    rb: &mut Replay,
    cfg: &DqnConfig,
    a: usize,
    (eps, beta, lr): (f32, f64, f64),
    rng: &mut ChaCha12Rng,
) -> f32 {
    let bs = cfg.batch_size;
    let (idx, weights) = rb.sample_batch(bs, cfg.n_step, beta, rng);
    let windows: Vec<(f32, f32, usize)> = idx
        .iter()
        .map(|&i| {
            rb.window(i, cfg.n_step, cfg.gamma)
                .expect("a sampled window")
        })
        .collect();
    let mb = Minibatch {
        idx,
        weights,
        windows,
    };
    let kappa = match (&cfg.radial, eps > 0.0) {
        (Some(r), true) => r.kappa,
        _ => 1.0,
    };
    let outs = sharded_td(l, rb, &mb, cfg, (a, kappa));
    let used = outs.len();
    let (mut loss, mut tds, mut q) = (0f32, Vec::with_capacity(bs), Vec::with_capacity(bs * a));
    for (sum, shard_tds, shard_q) in outs {
        loss += sum;
        tds.extend(shard_tds);
        q.extend(shard_q);
    }
    if let Some(p) = &mut rb.prio {
        mb.idx.iter().zip(&tds).for_each(|(&i, &d)| p.update(i, d));
    }
    let mut loss = kappa * loss / bs as f32;
    let radial = kappa < 1.0;
    if radial {
        add_shard_grads(l, used);
        let s: Vec<f32> = l
            .shards
            .iter()
            .flat_map(|sh| sh.s.iter().copied())
            .collect();
        let actions: Vec<usize> = mb.idx.iter().map(|&i| rb.actions[i]).collect();
        loss += radial_term(l, &s, &q, &actions, (a, cfg.dueling), eps, 1.0 - kappa);
    }
    sum_and_step(l, lr, if radial { 0 } else { used });
    loss
}

/// RADIAL's L_adv (module doc) on the batch `s` with its Q values and actions, weighted by `w`:
/// adds its gradient into the learner's and returns w·L_adv.
fn radial_term(
    l: &mut Learner,
    s: &[f32],
    q: &[f32],
    actions: &[usize],
    (a, dueling): (usize, bool),
    eps: f32,
    w: f32,
) -> f32 {
    let bs = actions.len();
    let lo: Vec<f32> = s.iter().map(|v| (v - eps).max(0.0)).collect();
    let hi: Vec<f32> = s.iter().map(|v| (v + eps).min(1.0)).collect();
    let c = dueling.then(|| dueling_matrix(a));
    let combine = c.as_deref().map(|c| (c, a));
    l.q.ibp_tape_into(&lo, &hi, bs, combine, &mut l.ibp);
    let (bl, bh) = l.ibp.bounds();
    let (mut dlo, mut dhi, mut adv) = (vec![0f32; bs * a], vec![0f32; bs * a], 0f32);
    for (k, &at) in actions.iter().enumerate() {
        for b in (0..a).filter(|&b| b != at) {
            let qd = (q[k * a + at] - q[k * a + b]).max(0.0);
            let overlap = bh[k * a + b] - bl[k * a + at] + 0.5 * qd;
            if overlap > 0.0 && qd > 0.0 {
                adv += qd * overlap;
                dhi[k * a + b] += w * qd / bs as f32;
                dlo[k * a + at] -= w * qd / bs as f32;
            }
        }
    }
    l.q.ibp_backward(&mut l.ibp, &dlo, &dhi, &mut l.grads);
    w * adv / bs as f32
}

/// Trains DQN in `env` (image observations, discrete actions) for `cfg.total_steps` steps;
/// `on_log` sees a row at every episode end and every 1,000 steps.
pub fn train(
    env: &mut dyn Env,
    cfg: &DqnConfig,
    on_log: &mut dyn FnMut(&DqnLogRow),
) -> Result<DqnPolicy> {
    train_loop(env, cfg, (None, None), on_log)
}

/// A run's checkpoint: the folder (`every` counts agent steps) and the fingerprint that
/// identifies the run (env, wrappers, settings) beside `cfg`.
pub struct DqnCheckpoint<'a> {
    pub ck: &'a TrainCheckpoint,
    pub run: serde_json::Value,
}

/// A periodic evaluation, SB3's `EvalCallback`: after every `every` agent steps (not after the
/// last one: the caller evaluates the returned policy) the loop hands `run` the step count and a
/// copy of the online network as a policy. It sees neither the loop's random numbers nor its
/// environment, so a run's numbers do not depend on it; it runs on the loop's thread, with
/// subnormals flushed as in training. An error it returns stops the run.
pub struct DqnEval<'a> {
    pub every: usize,
    pub run: &'a mut dyn FnMut(usize, &DqnPolicy) -> Result<()>,
}

/// [`train`], checkpointing into `ck` every `ck.every` steps and resuming bit-exactly from the
/// checkpoint found there ([`super::dqn_checkpoint`]); a resumed run first hands `on_log` the
/// rows logged before the checkpoint, and `eval` only the evaluations after it. The checkpoint
/// is left in place: the caller removes it once it has saved the results.
pub fn train_resumable(
    env: &mut dyn Env,
    cfg: &DqnConfig,
    ck: &DqnCheckpoint,
    on_log: &mut dyn FnMut(&DqnLogRow),
    eval: Option<&mut DqnEval>,
) -> Result<DqnPolicy> {
    if ck.ck.every == 0 {
        return Err(AlgoError::Invalid("DQN: checkpoint every ≥ 1 step".into()));
    }
    if eval.as_ref().is_some_and(|e| e.every == 0) {
        return Err(AlgoError::Invalid("DQN: evaluate every ≥ 1 step".into()));
    }
    train_loop(env, cfg, (Some(ck), eval), on_log)
}

/// The running episode: the current observation and its return so far.
struct Episode {
    obs: Obs,
    ret: f64,
}

/// Steps `env` with `action`, stores the transition and moves `ep` on (resetting at an
/// episode's end); returns the return of the episode that ended, if one did. Training and a
/// resume's replay share it, so that a replay rebuilds the buffer exactly.
fn env_step(
    env: &mut dyn Env,
    rb: &mut Replay,
    ep: &mut Episode,
    action: usize,
) -> Result<Option<f64>> {
    let s = env.step(&Action::Discrete(action))?;
    ep.ret += s.reward;
    let end = s.terminated || s.truncated;
    let last = end
        .then(|| image_bytes(&s.obs).map(<[u8]>::to_vec))
        .transpose()?;
    rb.push(
        image_bytes(&ep.obs)?,
        action,
        s.reward as f32,
        s.terminated,
        last,
    );
    if end {
        let ret = std::mem::take(&mut ep.ret);
        ep.obs = env.reset(None)?.0;
        return Ok(Some(ret));
    }
    ep.obs = s.obs;
    Ok(None)
}

/// The first step to take, the log so far, the last loss and the running random action.
type Start = (usize, Vec<RowBits>, f32, Running);

/// The state a run starts from: fresh, or a checkpoint's, with the environment and the buffer
/// rebuilt by replaying its recorded actions.
fn start(
    env: &mut dyn Env,
    cfg: &DqnConfig,
    (ck, a): (Option<&DqnCheckpoint>, usize),
    (l, rb, ep, rng): (&mut Learner, &mut Replay, &mut Episode, &mut ChaCha12Rng),
) -> Result<Start> {
    let Some(c) = ck else {
        return Ok((0, Vec::new(), 0.0, Running::default()));
    };
    let Some(r) = dqn_checkpoint::load(c.ck, &fingerprint(c, cfg), &l.q, (a, rb.cap))? else {
        return Ok((0, Vec::new(), 0.0, Running::default()));
    };
    for &action in &r.actions {
        env_step(env, rb, ep, action)?;
    }
    let obs_hash = dqn_checkpoint::fnv1a(image_bytes(&ep.obs)?);
    if ep.ret.to_bits() != r.state.episode_return || obs_hash != r.state.obs_hash {
        return Err(dqn_checkpoint::replay_mismatch(c.ck));
    }
    match (&mut rb.prio, &r.priorities) {
        (Some(p), Some((leaves, max_p))) => p.restore(leaves, *max_p),
        (None, None) => {}
        _ => return Err(dqn_checkpoint::replay_mismatch(c.ck)),
    }
    *rng = r.state.rng.restore().map_err(|m| AlgoError::Checkpoint {
        path: c.ck.dir.display().to_string(),
        message: m,
    })?;
    (l.q, l.target, l.adam) = (r.q, r.target, r.adam);
    let loss = f32::from_bits(r.state.loss);
    Ok((r.state.steps, r.state.log, loss, r.state.explore))
}

/// The loop of [`train`] and [`train_resumable`].
fn train_loop(
    env: &mut dyn Env,
    cfg: &DqnConfig,
    (ck, mut eval): (Option<&DqnCheckpoint>, Option<&mut DqnEval>),
    on_log: &mut dyn FnMut(&DqnLogRow),
) -> Result<DqnPolicy> {
    let (shape, a) = check(env, cfg)?;
    let dim = shape.0 * shape.1 * shape.2;
    let _ftz = dense::FlushSubnormals::new();
    let mut rng = ChaCha12Rng::seed_from_u64(cfg.seed);
    let outputs = cfg.quantile_count() * (a + usize::from(cfg.dueling));
    let q = ConvNet::new(shape, &cfg.conv, &cfg.hidden, outputs, rng.random())?;
    warn_unseen(&q);
    let mut l = Learner::new(q, cfg.update_threads);
    if let Some(e) = cfg.adam_eps {
        l.adam.epsilon = e;
    }
    let mut rb = Replay::new(dim, cfg.buffer_size, cfg.per.as_ref());
    let mut ep = Episode {
        obs: env.reset(Some(cfg.seed))?.0,
        ret: 0.0,
    };
    let mut explorer = Explorer::new(cfg.ez_mu, a)?;
    let (first, mut log, mut loss, running) =
        start(env, cfg, (ck, a), (&mut l, &mut rb, &mut ep, &mut rng))?;
    explorer.running = running;
    log.iter().for_each(|r| on_log(&row_of(r)));
    let mut pending = Vec::new();
    let explore = (cfg.eps_fraction * cfg.total_steps as f64).max(1.0);
    for step in first..cfg.total_steps {
        let eps = cfg.eps_start + (cfg.eps_end - cfg.eps_start) * (step as f64 / explore).min(1.0);
        let action = explorer.act(eps, &mut rng, || {
            l.q.forward_tape(&scaled(&ep.obs)?, 1, &mut l.tape_act);
            let out = l.tape_act.output();
            Ok(argmax(&q_from_output(
                out,
                a,
                cfg.dueling,
                cfg.quantile_count(),
            )))
        })?;
        let ended = env_step(env, &mut rb, &mut ep, action)?;
        if ck.is_some() {
            pending.push(action); // the actions since the last checkpoint, for its record
        }
        if step >= cfg.learning_starts && step % cfg.train_freq == 0 && rb.len > cfg.n_step {
            let eps = cfg
                .radial
                .as_ref()
                .map_or(0.0, |r| r.eps_at(step, cfg.total_steps));
            let beta = cfg
                .per
                .as_ref()
                .map_or(1.0, |p| p.beta_at(step, cfg.total_steps));
            let lr = cfg.learning_rate_at(step);
            for _ in 0..cfg.gradient_steps {
                loss = update(&mut l, &mut rb, cfg, a, (eps, beta, lr), &mut rng);
            }
        }
        if step % cfg.target_update == 0 {
            l.target = l.q.clone();
        }
        if ended.is_some() || step % 1000 == 0 {
            let row = (step, eps.to_bits(), loss.to_bits(), ended.map(f64::to_bits));
            on_log(&row_of(&row));
            log.push(row);
        }
        match ck {
            Some(c) if (step + 1) % c.ck.every == 0 && step + 1 < cfg.total_steps => {
                let (run, rest) = ((&l, &rb, &ep, &rng), (loss, &log[..], explorer.running));
                save_checkpoint(c, cfg, step + 1, run, (rest, &pending))?;
                pending.clear();
            }
            _ => {}
        }
        match eval.as_deref_mut() {
            Some(e) if (step + 1) % e.every == 0 && step + 1 < cfg.total_steps => {
                (e.run)(step + 1, &policy_of(l.q.clone(), a, cfg))?;
            }
            _ => {}
        }
    }
    Ok(policy_of(l.q, a, cfg))
}

/// Says on stderr when the convolutions never read the frame's last rows or columns
/// ([`ConvNet::unseen_input`]): the agent cannot see what is drawn there.
fn warn_unseen(q: &ConvNet) {
    let (rows, cols) = q.unseen_input();
    if rows + cols > 0 {
        let (h, w, _) = q.input;
        eprintln!(
            "warning: the convolutions never read the last {rows} of the frame's {h} rows and the \
             last {cols} of its {w} columns; what is drawn there is invisible to the agent \
             (choose a frame side n with (n − kernel) divisible by the stride at every layer)"
        );
    }
}

/// Saves the state of the run after `steps` steps into `c`, with the actions taken since the
/// last checkpoint (`pending`) for a resume to replay.
fn save_checkpoint(
    c: &DqnCheckpoint,
    cfg: &DqnConfig,
    steps: usize,
    (l, rb, ep, rng): (&Learner, &Replay, &Episode, &ChaCha12Rng),
    ((loss, log, running), pending): ((f32, &[RowBits], Running), &[usize]),
) -> Result<()> {
    let hash = dqn_checkpoint::fnv1a(image_bytes(&ep.obs)?);
    let state = DqnSaved::new(
        fingerprint(c, cfg),
        steps,
        RngState::of(rng),
        (loss, ep.ret, hash),
        log.to_vec(),
        running,
    );
    let prio = rb.prio.as_ref().map(|p| p.snapshot(rb.cap));
    let nets = (&l.q, &l.target, &l.adam);
    dqn_checkpoint::save(c.ck, &state, nets, pending, prio.as_ref())
}

/// The greedy policy of the network `net` trained with `cfg` over `a` actions.
fn policy_of(net: ConvNet, a: usize, cfg: &DqnConfig) -> DqnPolicy {
    DqnPolicy {
        net,
        actions: a,
        dueling: cfg.dueling,
        quantiles: cfg.quantile_count(),
    }
}

/// The fingerprint a checkpoint is kept under: the caller's run description and the settings.
fn fingerprint(c: &DqnCheckpoint, cfg: &DqnConfig) -> serde_json::Value {
    serde_json::json!({"run": c.run, "dqn": cfg})
}

fn row_of(&(step, eps, loss, ret): &RowBits) -> DqnLogRow {
    DqnLogRow {
        step,
        epsilon: f64::from_bits(eps),
        loss: f32::from_bits(loss),
        episodic_return: ret.map(f64::from_bits),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use serl_envs::{BoxSpace, DType, Discrete, Image, Info, Step};

    /// A contextual bandit on a 1 × 2 image: the lit pixel names the rewarded action (+1, else
    /// 0); episodes of 8 steps.
    struct Lights {
        rng: StdRng,
        good: usize,
        t: usize,
        obs_space: Space,
        act_space: Space,
    }

    impl Lights {
        fn new() -> Self {
            Self {
                rng: StdRng::seed_from_u64(0),
                good: 0,
                t: 0,
                obs_space: Space::Box(BoxSpace::uniform(0.0, 255.0, vec![1, 2, 1], DType::U8)),
                act_space: Space::Discrete(Discrete { n: 2 }),
            }
        }
        fn obs(&mut self) -> Obs {
            self.good = self.rng.random_range(0..2);
            let mut data = vec![0u8; 2];
            data[self.good] = 255;
            Obs::Image(Image {
                height: 1,
                width: 2,
                channels: 1,
                data,
            })
        }
    }

    impl Env for Lights {
        fn reset(&mut self, seed: Option<u64>) -> serl_envs::Result<(Obs, Info)> {
            if let Some(s) = seed {
                self.rng = StdRng::seed_from_u64(s);
            }
            self.t = 0;
            Ok((self.obs(), Info::default()))
        }
        fn step(&mut self, action: &Action) -> serl_envs::Result<Step> {
            let Action::Discrete(a) = *action else {
                panic!()
            };
            let reward = if a == self.good { 1.0 } else { 0.0 };
            self.t += 1;
            Ok(Step {
                obs: self.obs(),
                reward,
                terminated: self.t == 8,
                truncated: false,
                info: Info::default(),
            })
        }
        fn observation_space(&self) -> &Space {
            &self.obs_space
        }
        fn action_space(&self) -> &Space {
            &self.act_space
        }
        fn id(&self) -> &str {
            "Lights"
        }
    }

    /// A minibatch cut into 2 or 3 shards on their own threads gives the one-thread gradient up
    /// to the rounding of its sums and the same TD errors in the batch's order (the priorities'
    /// update), and repeats bit for bit.
    /// The AVX-512 build of the shard sum and Adam step gives the default build's bits (a length
    /// past one 2,048 block and not a multiple of 16, two shards, moments of all signs).
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_avx512_adam_step_has_the_plain_steps_bits() {
        if !std::arch::is_x86_feature_detected!("avx512f") {
            return;
        }
        let n = 2048 + 1000 + 5;
        let mut rng = StdRng::seed_from_u64(3);
        let mut draw = || -> Vec<f32> { (0..n).map(|_| rng.random_range(-1.0..1.0)).collect() };
        let (p, g, m, s0, s1) = (draw(), draw(), draw(), draw(), draw());
        let v: Vec<f32> = draw().iter().map(|x| x * x * 1e-3).collect();
        let mut adam = Adam::for_params([p.clone()].iter());
        let step = adam.next_step(3e-4);
        let run = |avx512: bool| {
            let (mut p, mut g, mut m, mut v) = (p.clone(), g.clone(), m.clone(), v.clone());
            let (mut s0, mut s1) = (s0.clone(), s1.clone());
            let part = StepPart {
                p: &mut p,
                g: &mut g,
                shards: vec![&mut s0, &mut s1],
                m: &mut m,
                v: &mut v,
            };
            if avx512 {
                // SAFETY: checked above.
                unsafe { part.run_avx512(&step) }
            } else {
                part.run_plain(&step)
            }
            [&p, &g, &m, &v, &s0, &s1].map(|x| bits_of(x))
        };
        let (plain, wide) = (run(false), run(true));
        assert_ne!(plain[0], bits_of(&p), "the step moved the parameters");
        assert_eq!(plain, wide);
    }

    fn bits_of(x: &[f32]) -> Vec<u32> {
        x.iter().map(|f| f.to_bits()).collect()
    }

    #[test]
    fn sharded_updates_match_the_one_thread_update() {
        let spec = [ConvSpec {
            channels: 4,
            kernel: 3,
            stride: 1,
        }];
        let q = ConvNet::new((6, 6, 2), &spec, &[8], 4, 7).unwrap();
        let mut rng = ChaCha12Rng::seed_from_u64(3);
        let mut rb = Replay::new(72, 200, Some(&PerConfig::default()));
        for t in 0..150 {
            let obs: Vec<u8> = (0..72).map(|_| rng.random()).collect();
            let end = t % 37 == 36;
            rb.push(
                &obs,
                rng.random_range(0..3),
                rng.random_range(-1.0..1.0),
                end,
                end.then(|| obs.clone()),
            );
        }
        let cfg = DqnConfig {
            n_step: 2,
            per: Some(PerConfig::default()),
            ..DqnConfig::default()
        };
        let mut draw = ChaCha12Rng::seed_from_u64(11);
        let (idx, weights) = rb.sample_batch(32, 2, 0.4, &mut draw);
        let windows = idx
            .iter()
            .map(|&i| rb.window(i, 2, 0.99).unwrap())
            .collect();
        let mb = Minibatch {
            idx,
            weights,
            windows,
        };
        // The gradient and the TD errors of the minibatch, on `threads` shards.
        let grad = |threads: usize| {
            let mut l = Learner::new(q.clone(), threads);
            l.target = ConvNet::new((6, 6, 2), &spec, &[8], 4, 8).unwrap();
            let outs = sharded_td(&mut l, &rb, &mb, &cfg, (3, 1.0));
            add_shard_grads(&mut l, shard_split(32, threads).1);
            let tds: Vec<f32> = outs.into_iter().flat_map(|o| o.1).collect();
            (
                l.grads.params().flatten().copied().collect::<Vec<f32>>(),
                tds,
            )
        };
        let (one, tds1) = grad(1);
        let scale = one.iter().fold(0f32, |m, g| m.max(g.abs()));
        assert!(scale > 1e-3, "a gradient to compare: {scale}");
        for threads in [2, 3] {
            let (g, tds) = grad(threads);
            assert_eq!(
                tds, tds1,
                "{threads} shards: the same TD errors in the batch's order"
            );
            let worst = g
                .iter()
                .zip(&one)
                .map(|(a, b)| (a - b).abs())
                .fold(0f32, f32::max);
            assert!(
                worst <= 1e-5 * scale,
                "{threads} shards: {worst} of {scale}"
            );
            assert_eq!(grad(threads).0, g, "{threads} shards repeat");
        }
        let five = Minibatch {
            idx: mb.idx[..5].to_vec(),
            weights: mb.weights[..5].to_vec(),
            windows: mb.windows[..5].to_vec(),
        };
        let mut l = Learner::new(q.clone(), 4);
        l.target = ConvNet::new((6, 6, 2), &spec, &[8], 4, 8).unwrap();
        let tds: Vec<f32> = sharded_td(&mut l, &rb, &five, &cfg, (3, 1.0))
            .into_iter()
            .flat_map(|o| o.1)
            .collect();
        assert_eq!(tds, tds1[..5], "5 rows on 4 threads: shards of 2, 2 and 1");
        // The fused sum and Adam step on two threads: the bits of the sum, then the step, on one.
        for (threads, rows) in [(2, &mb), (3, &mb), (4, &five)] {
            let stepped = |fused: bool| {
                let mut l = Learner::new(q.clone(), threads);
                for _ in 0..3 {
                    sharded_td(&mut l, &rb, rows, &cfg, (3, 1.0));
                    let used = shard_split(rows.idx.len(), threads).1;
                    if fused {
                        sum_and_step(&mut l, 1e-2, used);
                    } else {
                        add_shard_grads(&mut l, used);
                        l.adam.step_params(1e-2, l.q.params_mut(), l.grads.params());
                        l.grads.params_mut().for_each(|g| g.fill(0.0));
                    }
                }
                let zero = std::iter::once(&l.grads)
                    .chain(l.shards.iter().filter_map(|sh| sh.grads.as_ref()))
                    .all(|g| g.params().flatten().all(|&v| v == 0.0));
                assert!(
                    zero,
                    "{threads} threads: every gradient zeroed after the step"
                );
                let bits = |n: &ConvNet| n.params().flatten().map(|v| v.to_bits()).collect();
                (bits(&l.q), l.adam.m.concat(), l.adam.v.concat())
            };
            let (fused, plain): ((Vec<u32>, _, _), _) = (stepped(true), stepped(false));
            assert_eq!(fused, plain, "{threads} threads: fused step");
        }
        let (mut l, mut rb2) = (Learner::new(q.clone(), 2), rb.clone());
        update(
            &mut l,
            &mut rb2,
            &cfg,
            3,
            (0.0, 0.4, cfg.learning_rate),
            &mut ChaCha12Rng::seed_from_u64(1),
        );
        assert!(
            l.grads.params().flatten().all(|g| *g == 0.0),
            "an update leaves no gradient"
        );
        let bad = DqnConfig {
            update_threads: 33,
            ..cfg
        };
        assert!(bad.validate().is_err());
    }

    /// `learning_rate_end` decays the rate linearly from `learning_starts` to the last step and
    /// is refused when not positive; unset, the rate is constant; `gradient_steps = 0` is refused.
    #[test]
    fn the_learning_rate_decays_from_learning_starts_to_the_last_step() {
        let cfg = DqnConfig {
            total_steps: 1010,
            learning_starts: 10,
            learning_rate: 1e-3,
            learning_rate_end: Some(1e-4),
            ..DqnConfig::default()
        };
        let at = |s| cfg.learning_rate_at(s);
        assert_eq!(
            (at(0), at(10), at(1010), at(5000)),
            (1e-3, 1e-3, 1e-4, 1e-4)
        );
        assert!((at(510) - 5.5e-4).abs() < 1e-12, "{}", at(510));
        assert!(cfg.validate().is_ok());
        let constant = DqnConfig {
            learning_rate_end: None,
            ..cfg.clone()
        };
        assert_eq!(constant.learning_rate_at(700), 1e-3);
        let short = DqnConfig {
            learning_rate_decay_steps: Some(100),
            ..cfg.clone()
        };
        let at = |s| short.learning_rate_at(s);
        assert_eq!((at(10), at(110), at(700)), (1e-3, 1e-4, 1e-4));
        assert!((at(60) - 5.5e-4).abs() < 1e-12, "{}", at(60));
        let two = DqnConfig {
            learning_rate_final: Some(1e-5),
            ..short.clone()
        };
        let at = |s| two.learning_rate_at(s);
        assert_eq!(
            (at(60), at(110), at(1010), at(5000)),
            (short.learning_rate_at(60), 1e-4, 1e-5, 1e-5)
        );
        assert!((at(560) - 5.5e-5).abs() < 1e-12, "{}", at(560));
        assert!(two.validate().is_ok());
        for alone in [
            DqnConfig {
                learning_rate_end: None,
                ..two.clone()
            },
            DqnConfig {
                learning_rate_decay_steps: None,
                ..two.clone()
            },
            DqnConfig {
                learning_rate_final: Some(0.0),
                ..two.clone()
            },
        ] {
            assert!(alone.validate().is_err(), "{alone:?}");
        }
        let zero = DqnConfig {
            learning_rate_decay_steps: Some(0),
            ..cfg.clone()
        };
        assert!(zero.validate().is_err());
        for bad in [0.0, -1e-4, f64::NAN] {
            let c = DqnConfig {
                learning_rate_end: Some(bad),
                ..cfg.clone()
            };
            assert!(c.validate().is_err(), "learning_rate_end = {bad}");
        }
        let none = DqnConfig {
            gradient_steps: 0,
            ..cfg
        };
        assert!(none.validate().is_err());
    }

    /// A small MLP DQN for the bandit, `steps` long.
    fn bandit_config(steps: usize) -> DqnConfig {
        DqnConfig {
            total_steps: steps,
            learning_starts: 200,
            buffer_size: 2000,
            target_update: 200,
            learning_rate: 1e-3,
            conv: vec![],
            hidden: vec![16],
            gamma: 0.5,
            ..DqnConfig::default()
        }
    }

    /// n-step windows: returns and discounts by hand, cut at an episode's end, none past the
    /// newest step.
    #[test]
    fn n_step_windows_stop_at_episode_ends() {
        let mut rb = Replay::new(1, 8, None);
        for (r, term) in [(1.0, false), (2.0, false), (4.0, true), (8.0, false)] {
            rb.push(&[0], 0, r, term, term.then(|| vec![9]));
        }
        let w = |i, n| rb.window(i, n, 0.5);
        assert_eq!(w(0, 1), Some((1.0, 0.5, 0)));
        assert_eq!(w(0, 2), Some((2.0, 0.25, 1)));
        assert_eq!(w(0, 5), Some((3.0, 0.0, 2)), "cut at the terminal step");
        assert_eq!(w(3, 1), None, "the newest step's successor is not stored");
        assert_eq!(w(1, 3), Some((4.0, 0.0, 2)));
    }

    /// DQN (dueling, double) learns the bandit: the greedy policy picks the lit action; the
    /// dueling head's gradient is the transpose of its forward map; a seed repeats the run.
    #[test]
    fn dqn_learns_a_contextual_bandit_and_repeats_with_a_seed() {
        let cfg = bandit_config(3000);
        let p = train(&mut Lights::new(), &cfg, &mut |_| {}).unwrap();
        let per = DqnConfig {
            per: Some(PerConfig::default()),
            ..cfg.clone()
        };
        let p_per = train(&mut Lights::new(), &per, &mut |_| {}).unwrap();
        let twice = DqnConfig {
            gradient_steps: 2,
            learning_rate_end: Some(1e-4),
            ..cfg.clone()
        };
        let p_twice = train(&mut Lights::new(), &twice, &mut |_| {}).unwrap();
        assert_ne!(
            p_twice.net.params().collect::<Vec<_>>(),
            p.net.params().collect::<Vec<_>>()
        );
        for good in 0..2 {
            let mut data = vec![0u8; 2];
            data[good] = 255;
            let obs = Obs::Image(Image {
                height: 1,
                width: 2,
                channels: 1,
                data,
            });
            assert_eq!(p.act(&obs).unwrap(), good);
            assert_eq!(p_per.act(&obs).unwrap(), good, "with prioritized replay");
            assert_eq!(
                p_twice.act(&obs).unwrap(),
                good,
                "2 updates a step, lr decayed"
            );
        }
        let again = train(&mut Lights::new(), &cfg, &mut |_| {}).unwrap();
        assert_eq!(
            p.net.params().collect::<Vec<_>>(),
            again.net.params().collect::<Vec<_>>()
        );
        // ⟨uncombine(dq), out⟩ = ⟨dq, combine(out)⟩ for the linear dueling map.
        let out = [0.3f32, -1.0, 2.0, 0.5];
        let dq = [0.7f32, -0.2, 1.1];
        let lhs: f32 = uncombine(&dq, 3, true)
            .iter()
            .zip(&out)
            .map(|(a, b)| a * b)
            .sum();
        let rhs: f32 = dq
            .iter()
            .zip(combine(&out, 3, true))
            .map(|(a, b)| a * b)
            .sum();
        assert!((lhs - rhs).abs() < 1e-6);
        assert!(
            train(
                &mut Lights::new(),
                &DqnConfig {
                    batch_size: 0,
                    ..cfg
                },
                &mut |_| {}
            )
            .is_err()
        );
    }

    /// Munchausen DQN learns the bandit too; it is refused beside double DQN, whose target it
    /// replaces, and with a temperature of 0.
    #[test]
    fn munchausen_dqn_learns_the_bandit_and_refuses_double() {
        let cfg = DqnConfig {
            munchausen: Some(MunchausenConfig::default()),
            double: false,
            ..bandit_config(3000)
        };
        let p = train(&mut Lights::new(), &cfg, &mut |_| {}).unwrap();
        let plain = train(&mut Lights::new(), &bandit_config(3000), &mut |_| {}).unwrap();
        assert_ne!(
            p.net.params().collect::<Vec<_>>(),
            plain.net.params().collect::<Vec<_>>()
        );
        for good in 0..2 {
            let obs = Obs::Image(Image {
                height: 1,
                width: 2,
                channels: 1,
                data: lit(good).iter().map(|&v| (v * 255.0) as u8).collect(),
            });
            assert_eq!(p.act(&obs).unwrap(), good);
        }
        let double = DqnConfig {
            double: true,
            ..cfg.clone()
        };
        let Err(err) = train(&mut Lights::new(), &double, &mut |_| {}) else {
            panic!("Munchausen beside double DQN was accepted");
        };
        assert!(err.to_string().contains("double=false"), "{err}");
        let cold = DqnConfig {
            munchausen: Some(MunchausenConfig {
                tau: 0.0,
                ..Default::default()
            }),
            ..cfg
        };
        assert!(cold.validate().is_err());
    }

    /// `adam_eps` reaches the optimiser (another ε, other weights; burn's 1e-5 given explicitly,
    /// the same weights as unset), stays out of the JSON while unset, and is refused unless
    /// positive.
    #[test]
    fn adam_eps_sets_the_optimisers_epsilon_and_is_checked() {
        let run = |adam_eps| {
            let cfg = DqnConfig {
                adam_eps,
                ..bandit_config(400)
            };
            let p = train(&mut Lights::new(), &cfg, &mut |_| {}).unwrap();
            p.net.params().flatten().copied().collect::<Vec<f32>>()
        };
        let unset = run(None);
        assert_eq!(unset, run(Some(1e-5)));
        assert_ne!(unset, run(Some(1.5e-4)));
        let json = serde_json::to_string(&DqnConfig::default()).unwrap();
        assert!(!json.contains("adam_eps"), "{json}");
        assert!(
            DqnConfig::default()
                .keys()
                .contains(&"adam_eps".to_string())
        );
        for bad in [0.0, -1e-4, f32::NAN, f32::INFINITY] {
            let c = DqnConfig {
                adam_eps: Some(bad),
                ..DqnConfig::default()
            };
            assert!(c.validate().is_err(), "adam_eps = {bad}");
        }
    }

    /// QR-DQN (dueling, double, N = 8) learns the bandit; its policy keeps its quantiles through
    /// a save and acts on their mean; beside Munchausen or RADIAL, and with N = 0, it is refused.
    #[test]
    fn qr_dqn_learns_the_bandit_and_saves_its_quantiles() {
        let cfg = DqnConfig {
            quantiles: Some(QuantileConfig { n: 8, kappa: 1.0 }),
            ..bandit_config(3000)
        };
        let p = train(&mut Lights::new(), &cfg, &mut |_| {}).unwrap();
        let plain = train(&mut Lights::new(), &bandit_config(3000), &mut |_| {}).unwrap();
        assert_eq!((p.quantiles, p.net.output_size()), (8, 8 * 3));
        let dir = std::env::temp_dir().join(format!("qr-dqn-{}", std::process::id()));
        p.save(&dir, serde_json::json!({})).unwrap();
        let (back, _) = DqnPolicy::load(&dir).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        for good in 0..2 {
            let x = lit(good);
            let obs = Obs::Image(Image {
                height: 1,
                width: 2,
                channels: 1,
                data: x.iter().map(|&v| (v * 255.0) as u8).collect(),
            });
            assert_eq!(p.act(&obs).unwrap(), good);
            assert_eq!(back.act(&obs).unwrap(), good);
            // The returns are deterministic: the quantiles' mean learns plain DQN's Q.
            let (q, want) = (back.q_values(&x, 1), plain.q_values(&x, 1));
            assert!((q[good] - want[good]).abs() < 0.2, "{q:?} vs {want:?}");
        }
        for bad in [
            DqnConfig {
                munchausen: Some(MunchausenConfig::default()),
                double: false,
                ..cfg.clone()
            },
            DqnConfig {
                radial: Some(RadialConfig::default()),
                ..cfg.clone()
            },
            DqnConfig {
                quantiles: Some(QuantileConfig { n: 0, kappa: 1.0 }),
                ..cfg.clone()
            },
        ] {
            assert!(bad.validate().is_err(), "{bad:?}");
        }
    }

    /// A run interrupted after three checkpoints and started again ends with the network and
    /// log of the run that was never interrupted, with uniform and with prioritized replay (its
    /// priorities restored); another run's settings and a damaged action record are refused.
    #[test]
    fn an_interrupted_run_resumes_bit_exactly() {
        // εz-greedy with a high ε: random actions are running at the checkpoints.
        let cfg = DqnConfig {
            n_step: 3,
            ez_mu: 2.0,
            eps_end: 0.3,
            ..bandit_config(1500)
        };
        resumes_bit_exactly(&cfg, "uniform");
        let per = DqnConfig {
            per: Some(PerConfig::default()),
            ..cfg
        };
        resumes_bit_exactly(&per, "per");
    }

    fn resumes_bit_exactly(cfg: &DqnConfig, tag: &str) {
        use std::panic::{AssertUnwindSafe, catch_unwind};
        let cfg = cfg.clone();
        let name = format!("serl-dqn-resume-{tag}-{}", std::process::id());
        let dir = std::env::temp_dir().join(name);
        let _ = std::fs::remove_dir_all(&dir);
        let ck = TrainCheckpoint {
            dir: dir.clone(),
            every: 250,
        };
        let run = DqnCheckpoint {
            ck: &ck,
            run: serde_json::json!({"env": "lights"}),
        };
        let mut full_log = Vec::new();
        let full = train(&mut Lights::new(), &cfg, &mut |r| full_log.push(r.clone())).unwrap();
        // Evaluations every 300 steps: the interrupted run makes those at 300, 600 and 900, the
        // resumed one (from the checkpoint at 750) those at 900 and 1200, with the same network
        // at 900; the numbers are the run's without them.
        type Seen = Vec<(usize, Vec<Vec<f32>>)>;
        fn recorder(v: &mut Seen) -> impl FnMut(usize, &DqnPolicy) -> Result<()> + '_ {
            move |step, p| {
                v.push((step, p.net.params().cloned().collect()));
                Ok(())
            }
        }
        let mut seen = Vec::new();
        let mut record = recorder(&mut seen);
        let mut every_300 = DqnEval {
            every: 300,
            run: &mut record,
        };
        let cut = catch_unwind(AssertUnwindSafe(|| {
            let stop = &mut |r: &DqnLogRow| assert!(r.step < 900, "interrupted");
            train_resumable(&mut Lights::new(), &cfg, &run, stop, Some(&mut every_300))
        }));
        assert!(cut.is_err());
        assert!(
            ck.exists(),
            "checkpoints were written before the interruption"
        );
        let mut log = Vec::new();
        let mut after = Vec::new();
        let mut record_after = recorder(&mut after);
        let mut again = DqnEval {
            every: 300,
            run: &mut record_after,
        };
        let keep = &mut |r: &DqnLogRow| log.push(r.clone());
        let resumed = train_resumable(&mut Lights::new(), &cfg, &run, keep, Some(&mut again));
        let resumed = resumed.unwrap();
        assert_eq!(
            full.net.params().collect::<Vec<_>>(),
            resumed.net.params().collect::<Vec<_>>()
        );
        assert_eq!(full_log, log);
        drop((record, record_after)); // they borrow `seen` and `after`
        let steps = |v: &Seen| v.iter().map(|e| e.0).collect::<Vec<_>>();
        assert_eq!(steps(&seen), [300, 600, 900]);
        assert_eq!(steps(&after), [900, 1200]);
        assert_eq!(seen[2], after[0]);
        let other = DqnConfig {
            learning_rate: 2e-3,
            ..cfg.clone()
        };
        let refused = train_resumable(&mut Lights::new(), &other, &run, &mut |_| {}, None);
        assert!(
            matches!(refused, Err(AlgoError::Checkpoint { .. })),
            "{:?}",
            refused.err()
        );
        let record = dir.join("actions.f32");
        let bytes = std::fs::read(&record).unwrap();
        std::fs::write(&record, &bytes[..bytes.len() / 2]).unwrap();
        let damaged = train_resumable(&mut Lights::new(), &cfg, &run, &mut |_| {}, None);
        assert!(
            matches!(damaged, Err(AlgoError::Checkpoint { .. })),
            "{:?}",
            damaged.err()
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    fn lit(good: usize) -> Vec<f32> {
        let mut x = vec![0f32; 2];
        x[good] = 1.0;
        x
    }

    /// RADIAL-DQN learns the bandit with a margin certified by IBP over the ε-ball: the lit
    /// action's lower bound is above the other's upper bound; ε follows its schedule.
    #[test]
    fn radial_dqn_certifies_its_greedy_action() {
        let r = RadialConfig {
            eps: 0.1,
            start_fraction: 0.2,
            ramp_fraction: 0.3,
            ..RadialConfig::default()
        };
        assert_eq!(r.eps_at(100, 1000), 0.0);
        assert!((r.eps_at(350, 1000) - 0.05).abs() < 1e-6);
        assert_eq!(r.eps_at(900, 1000), 0.1);
        let cfg = DqnConfig {
            radial: Some(r),
            ..bandit_config(4000)
        };
        let p = train(&mut Lights::new(), &cfg, &mut |_| {}).unwrap();
        let c = dueling_matrix(2);
        for good in 0..2 {
            let x = lit(good);
            let lo: Vec<f32> = x.iter().map(|v| (v - 0.1f32).max(0.0)).collect();
            let hi: Vec<f32> = x.iter().map(|v| (v + 0.1f32).min(1.0)).collect();
            let t = p.net.ibp_tape(&lo, &hi, 1, Some((&c, 2)));
            let (bl, bh) = t.bounds();
            assert!(bl[good] > bh[1 - good], "lit {good}: {bl:?} {bh:?}");
        }
        let bad = DqnConfig {
            radial: Some(RadialConfig {
                kappa: 1.5,
                ..RadialConfig::default()
            }),
            ..cfg
        };
        let e = train(&mut Lights::new(), &bad, &mut |_| {}).err().unwrap();
        assert!(e.to_string().contains("RADIAL-DQN"), "{e}");
        // Three-step returns learn the bandit too.
        let p = train(
            &mut Lights::new(),
            &DqnConfig {
                n_step: 3,
                ..bandit_config(3000)
            },
            &mut |_| {},
        )
        .unwrap();
        let obs = |good: usize| {
            let mut data = vec![0u8; 2];
            data[good] = 255;
            Obs::Image(Image {
                height: 1,
                width: 2,
                channels: 1,
                data,
            })
        };
        assert_eq!((p.act(&obs(0)).unwrap(), p.act(&obs(1)).unwrap()), (0, 1));
    }
}
