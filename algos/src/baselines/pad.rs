//! PAD, Policy Adaptation during Deployment (Hansen et al. 2021), as the Lapse paper runs it
//! (appendix B.3, Eq. 31). The policy is π = (π_e, π_a, π_s): an encoder e_t = π_e(s_t), an
//! action head a_t = π_a(e_t) and an inverse-dynamics head π_s(e_t, e_{t+1}) that predicts a_t.
//!
//! - In M_0, π_0 is learned with L = L_RL(π_e, π_a) + L_SS(π_e, π_s), L_SS = ‖a_t − π_s(π_e(s_t),
//!   π_e(s_{t+1}))‖² (the mean squared error, MuJoCo): PPO whose loss gains L_SS through its
//!   `extra_loss` hook ([`PadHooks`]), its gradient flowing into the encoder as well as π_s. PAD is
//!   not a robust method: its PPO is plain PPO with Lapse's budget (`[pretrain] algo = "ppo"`).
//! - At each evolution, "we optimize the policy with the self-supervised objective L_SS alone" on
//!   D_n's transitions (s_{n+1}, a, s′_{n+1}): only the encoder learns, π_a and π_s are frozen.
//!
//! The split, our choice (the paper's MuJoCo networks are PPO's 64-64 tanh MLPs, which have no
//! separate encoder): π_e is the actor's hidden layers (tanh after each), π_a its linear output
//! layer; π_s is a ReLU MLP on [e_t, e_{t+1}] (`ss_hidden`, 64 by default) with its own Adam.
//! S_{n+1} has another size than S_n, so the encoder's input layer is re-made at each stage:
//! a fresh layer of the same width (PyTorch's default init, seeded per stage) on inputs
//! standardised with D_n's mean and std (+1e-3, clipped at ±obs_clip as PPO's), the deeper
//! encoder layers carried over from π_n and fine-tuned with it. Pretraining is not checkpointed:
//! an interrupted PAD pretraining (≈ 1–2 minutes) starts over.
use crate::backbones::ppo::{self, PpoPolicy};
use crate::backbones::ppo_hooks::{Minibatch, PpoHooks, Rollout};
use crate::error::{AlgoError, Result};
use crate::lapse::offline::transitions;
use crate::nn::dense::{self, Adam, Dense, Tape};
use crate::nn::{Activation, MlpConfig, device, load_mlp, save_mlp};
use crate::pi0::PretrainConfig;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha12Rng;
use serde::{Deserialize, Serialize};
use serl_envs::Kwargs;
use serl_evolutions::Dataset;
use std::cell::RefCell;
use std::collections::BTreeMap;
use std::path::Path;
use std::rc::Rc;

const FORMAT: &str = "serl-bench/pad-policy/1";
const META: &str = "pad.json";

/// `[pad]`: the self-supervised head and the adaptation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PadConfig {
    /// Weight of L_SS beside PPO's loss in M_0 (Eq. 31: 1).
    pub ss_weight: f32,
    /// Hidden widths of π_s (ReLU).
    pub ss_hidden: Vec<usize>,
    /// π_s's Adam learning rate in M_0.
    pub ss_learning_rate: f64,
    /// Encoder steps on L_SS per stage.
    pub iterations: usize,
    pub batch_size: usize,
    /// The encoder's Adam learning rate during adaptation.
    pub learning_rate: f64,
}

impl Default for PadConfig {
    fn default() -> Self {
        Self {
            ss_weight: 1.0,
            ss_hidden: vec![64],
            ss_learning_rate: 3e-4,
            iterations: 10_000,
            batch_size: 256,
            learning_rate: 3e-4,
        }
    }
}

/// π = (π_e, π_a, π_s) with the input standardisation of the current stage.
pub struct PadPolicy {
    /// The hidden layers, their output before the last tanh (the Dense's last layer is linear).
    pub encoder: Dense,
    pub action_head: Dense,
    pub ss_head: Dense,
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
    pub obs_clip: f32,
}

/// e = tanh(π_e's last pre-activation) for `rows` standardised inputs, with the tape.
fn encode(enc: &Dense, x: &[f32], rows: usize, tape: &mut Tape) -> Vec<f32> {
    enc.forward_tape(x, rows, tape);
    tape.output().iter().map(|z| z.tanh()).collect()
}

/// L_SS on a batch and its gradients: ∂/∂encoder (added into `enc_grads`) and ∂/∂π_s (added
/// into `head_grads` when given). `x_t`, `x_t1` are standardised s_t and s_{t+1} rows.
fn ss_loss(
    enc: &Dense,
    head: &Dense,
    (x_t, x_t1, a): (&[f32], &[f32], &[f32]),
    weight: f32,
    enc_grads: &mut Dense,
    head_grads: Option<&mut Dense>,
) -> f32 {
    let (rows, ad, h) = (
        a.len() / head.output_size(),
        head.output_size(),
        enc.output_size(),
    );
    let x: Vec<f32> = x_t.iter().chain(x_t1).copied().collect();
    let (mut et, mut ht) = (Tape::default(), Tape::default());
    let e = encode(enc, &x, 2 * rows, &mut et);
    let pair: Vec<f32> = (0..rows)
        .flat_map(|i| {
            e[i * h..(i + 1) * h]
                .iter()
                .chain(&e[(rows + i) * h..(rows + i + 1) * h])
        })
        .copied()
        .collect();
    head.forward_tape(&pair, rows, &mut ht);
    let m = (rows * ad) as f32;
    let pred = ht.output();
    let loss = pred
        .iter()
        .zip(a)
        .map(|(p, a)| (p - a).powi(2))
        .sum::<f32>()
        / m;
    let d: Vec<f32> = pred
        .iter()
        .zip(a)
        .map(|(p, a)| weight * 2.0 * (p - a) / m)
        .collect();
    let d_pair = head
        .backward(&ht, &d, head_grads, true)
        .expect("input gradient");
    let mut de = vec![0f32; 2 * rows * h];
    for i in 0..rows {
        de[i * h..(i + 1) * h].copy_from_slice(&d_pair[i * 2 * h..i * 2 * h + h]);
        de[(rows + i) * h..(rows + i + 1) * h]
            .copy_from_slice(&d_pair[i * 2 * h + h..(i + 1) * 2 * h]);
    }
    de.iter_mut().zip(&e).for_each(|(g, e)| *g *= 1.0 - e * e);
    enc.backward(&et, &de, Some(enc_grads), false);
    loss
}

/// The actor's hidden layers (π_e) and its output layer (π_a).
fn split(actor: &Dense) -> (Dense, Dense) {
    let k = actor.w.len() - 1;
    let part = |r: std::ops::Range<usize>, sizes: &[usize]| Dense {
        sizes: sizes.to_vec(),
        activation: actor.activation,
        w: actor.w[r.clone()].to_vec(),
        b: actor.b[r].to_vec(),
    };
    (
        part(0..k, &actor.sizes[..=k]),
        part(k..k + 1, &actor.sizes[k..]),
    )
}

/// π_s, its optimiser and its mean loss, shared between the hooks and the caller of pretraining.
pub struct SsHead {
    pub net: Dense,
    grads: Dense,
    adam: Adam,
    loss_sum: f32,
    updates: usize,
}

/// PPO's hooks for PAD's pretraining: L_SS added to every minibatch's loss (module docs).
pub struct PadHooks {
    /// Filled when the hooks are made; the caller of pretraining takes π_s from it afterwards.
    head: Rc<RefCell<Option<SsHead>>>,
    next_obs: Vec<f32>,
    actions: Vec<f32>,
    weight: f32,
    lr: f64,
}

impl PpoHooks for PadHooks {
    fn on_rollout(&mut self, r: &Rollout) {
        self.next_obs = r.next_obs.to_vec();
        self.actions = r.actions.to_vec();
        if let Some(h) = self.head.borrow_mut().as_mut() {
            (h.loss_sum, h.updates) = (0.0, 0);
        }
    }
    fn extra_loss(&mut self, actor: &Dense, mb: &Minibatch, grads: &mut Dense) -> Option<f32> {
        let (od, ad) = (actor.input_size(), actor.output_size());
        let x_t1 = crate::backbones::gather_rows(&self.next_obs, od, mb.rows);
        let a = crate::backbones::gather_rows(&self.actions, ad, mb.rows);
        let (enc, _) = split(actor);
        let mut enc_grads = enc.zeros_like();
        let mut slot = self.head.borrow_mut();
        let h = slot.as_mut().expect("π_s is made with the hooks");
        let loss = ss_loss(
            &enc,
            &h.net,
            (mb.obs, &x_t1, &a),
            self.weight,
            &mut enc_grads,
            Some(&mut h.grads),
        );
        h.adam.step(self.lr, &mut h.net, &h.grads);
        dense::zero(&mut h.grads);
        (h.loss_sum, h.updates) = (h.loss_sum + loss, h.updates + 1);
        for k in 0..enc_grads.w.len() {
            grads.w[k]
                .iter_mut()
                .zip(&enc_grads.w[k])
                .for_each(|(g, d)| *g += d);
            grads.b[k]
                .iter_mut()
                .zip(&enc_grads.b[k])
                .for_each(|(g, d)| *g += d);
        }
        Some(self.weight * loss)
    }
}

/// Trains π_0 = (π_e, π_a, π_s) in `env_id` (PPO + L_SS); `progress` hears ("pretrain", fraction).
/// Reports `pretrain/final_train_return` and `pretrain/final_ss_loss`.
pub fn pretrain(
    env_id: &str,
    seed: u64,
    pre: &PretrainConfig,
    cfg: &PadConfig,
    progress: &mut dyn FnMut(&str, f64),
) -> Result<(PadPolicy, BTreeMap<String, f64>)> {
    if pre.algo != "ppo" {
        return Err(AlgoError::Invalid(format!(
            "pad trains π_0 by PPO + L_SS: [pretrain] algo must be `ppo`, got `{}`",
            pre.algo
        )));
    }
    let ppo_cfg = pre.wocar(env_id, seed).ppo;
    let h = *ppo_cfg.hidden.last().ok_or_else(|| {
        AlgoError::Invalid("pad: PPO's actor needs a hidden layer (the encoder)".into())
    })?;
    let head: Rc<RefCell<Option<SsHead>>> = Rc::new(RefCell::new(None));
    let slot = head.clone();
    let (weight, lr, hidden) = (cfg.ss_weight, cfg.ss_learning_rate, cfg.ss_hidden.clone());
    let make = move |_od: usize, ad: usize, rng: &mut ChaCha12Rng| {
        let sizes: Vec<usize> = std::iter::once(2 * h).chain(hidden).chain([ad]).collect();
        let net =
            Dense::from_mlp(&MlpConfig::new(sizes, Activation::Relu).init_with(&device(), rng));
        *slot.borrow_mut() = Some(SsHead {
            grads: net.zeros_like(),
            adam: Adam::new(&net),
            net,
            loss_sum: 0.0,
            updates: 0,
        });
        PadHooks {
            head: slot,
            next_obs: Vec::new(),
            actions: Vec::new(),
            weight,
            lr,
        }
    };
    let total = ppo_cfg.total_steps.max(1) as f64;
    let mut last_return = f64::NAN;
    let (pi0, _) = ppo::train_with_hooks(env_id, &Kwargs::new(), &ppo_cfg, make, None, &mut |r| {
        if let Some(x) = r.episodic_return {
            last_return = x;
        }
        progress("pretrain", r.global_step as f64 / total)
    })?;
    let ss = head.borrow_mut().take().expect("the hooks were made");
    let report = BTreeMap::from([
        ("pretrain/final_train_return".to_string(), last_return),
        (
            "pretrain/final_ss_loss".to_string(),
            (ss.loss_sum / ss.updates.max(1) as f32) as f64,
        ),
    ]);
    Ok((PadPolicy::from_pi0(&pi0, ss.net), report))
}

impl PadPolicy {
    /// π_0 split into π_e and π_a, with PPO's frozen observation statistics.
    pub fn from_pi0(pi0: &PpoPolicy, ss_head: Dense) -> Self {
        let (encoder, action_head) = split(&Dense::from_mlp(&pi0.actor));
        PadPolicy {
            encoder,
            action_head,
            ss_head,
            mean: pi0.obs_rms.mean.iter().map(|m| *m as f32).collect(),
            std: pi0
                .obs_rms
                .var
                .iter()
                .map(|v| (v + 1e-8).sqrt() as f32)
                .collect(),
            obs_clip: pi0.obs_clip as f32,
        }
    }
    pub fn obs_dim(&self) -> usize {
        self.encoder.input_size()
    }
    fn standardise(&self, rows: &[f32]) -> Vec<f32> {
        let d = self.obs_dim();
        rows.chunks(d)
            .flat_map(|r| {
                r.iter()
                    .zip(self.mean.iter().zip(&self.std))
                    .map(|(v, (m, s))| ((v - m) / s).clamp(-self.obs_clip, self.obs_clip))
                    .collect::<Vec<_>>()
            })
            .collect()
    }
    /// a = π_a(π_e(s)).
    pub fn act(&self, obs: &[f64]) -> Result<Vec<f32>> {
        if obs.len() != self.obs_dim() {
            return Err(AlgoError::Invalid(format!(
                "pad acts on {} values, got {}",
                self.obs_dim(),
                obs.len()
            )));
        }
        let x = self.standardise(&obs.iter().map(|v| *v as f32).collect::<Vec<_>>());
        let e: Vec<f32> = self
            .encoder
            .forward_one(&x)
            .iter()
            .map(|z| z.tanh())
            .collect();
        Ok(self.action_head.forward_one(&e))
    }

    /// One stage: a new input layer for S_{n+1}, then the encoder alone trained on L_SS over D_n's
    /// transitions in S_{n+1}. Reports `ss/first_loss` and `ss/final_loss` (means over the first
    /// and last 5 % of the steps).
    pub fn adapt(
        &mut self,
        data: &Dataset,
        cfg: &PadConfig,
        seed: u64,
        progress: &mut dyn FnMut(&str, f64),
    ) -> Result<BTreeMap<String, f64>> {
        let t = transitions(data, true)?;
        let (n, nd, ad) = (t.len(), t.obs_dim, t.act_dim);
        if n < 2 || ad != self.action_head.output_size() {
            return Err(AlgoError::Invalid(format!(
                "pad: D_n has {n} transitions of {ad} actions; the policy needs ≥ 2 of {}",
                self.action_head.output_size()
            )));
        }
        let mut rng = StdRng::seed_from_u64(seed);
        let width = self.encoder.sizes[1];
        let fresh = Dense::from_mlp(
            &MlpConfig::new(vec![nd, width], Activation::Tanh).init(&device(), &mut rng),
        );
        self.encoder.w[0] = fresh.w[0].clone();
        self.encoder.b[0] = fresh.b[0].clone();
        self.encoder.sizes[0] = nd;
        let rows64: Vec<f64> = t.obs.iter().map(|v| *v as f64).collect();
        (self.mean, self.std) = crate::lapse::reconstruction::stats(&rows64, nd);
        let (x, x1) = (self.standardise(&t.obs), self.standardise(&t.next_obs));
        let mut grads = self.encoder.zeros_like();
        let mut adam = Adam::new(&self.encoder);
        let rows = cfg.batch_size.min(n);
        let window = (cfg.iterations / 20).max(1);
        let (mut first, mut last) = (0f32, 0f32);
        let _ftz = dense::FlushSubnormals::new();
        for it in 0..cfg.iterations {
            let idx: Vec<usize> = (0..rows).map(|_| rng.random_range(0..n)).collect();
            let g = |src: &[f32], w| crate::backbones::gather_rows(src, w, &idx);
            let b = (g(&x, nd), g(&x1, nd), g(&t.actions, ad));
            let loss = ss_loss(
                &self.encoder,
                &self.ss_head,
                (&b.0, &b.1, &b.2),
                1.0,
                &mut grads,
                None,
            );
            adam.step(cfg.learning_rate, &mut self.encoder, &grads);
            dense::zero(&mut grads);
            if it < window {
                first += loss / window as f32;
            }
            if it >= cfg.iterations - window {
                last += loss / window as f32;
            }
            if (it + 1) % window == 0 {
                progress("self-supervision", (it + 1) as f64 / cfg.iterations as f64);
            }
        }
        Ok(BTreeMap::from([
            ("ss/first_loss".to_string(), first as f64),
            ("ss/final_loss".to_string(), last as f64),
        ]))
    }

    /// Writes `encoder.mlp`, `action_head.mlp`, `ss_head.mlp` and `pad.json` into `dir`.
    pub fn save(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir)
            .map_err(crate::error::io(format!("creating {}", dir.display())))?;
        for (name, net) in self.nets() {
            let cfg = MlpConfig::new(net.sizes.clone(), net.activation);
            save_mlp(
                &dir.join(format!("{name}.mlp")),
                &format!("pad/{name}"),
                &cfg,
                &net.to_mlp(&device()),
            )?;
        }
        let meta = serde_json::json!({
            "mean": self.mean, "std": self.std, "obs_clip": self.obs_clip,
            "sizes": self.nets().map(|(_, n)| n.sizes.clone()),
        });
        super::write_meta(dir, META, FORMAT, meta)
    }

    fn nets(&self) -> [(&'static str, &Dense); 3] {
        [
            ("encoder", &self.encoder),
            ("action_head", &self.action_head),
            ("ss_head", &self.ss_head),
        ]
    }

    /// Reads a policy saved by [`save`](Self::save).
    pub fn load(dir: &Path) -> Result<PadPolicy> {
        let m = super::read_meta(dir, META, FORMAT)?;
        let sizes: [Vec<usize>; 3] = m.field("sizes")?;
        let acts = [Activation::Tanh, Activation::Tanh, Activation::Relu];
        let mut nets = Vec::new();
        for ((name, s), a) in ["encoder", "action_head", "ss_head"]
            .iter()
            .zip(&sizes)
            .zip(acts)
        {
            let cfg = MlpConfig::new(s.clone(), a);
            nets.push(Dense::from_mlp(&load_mlp(
                &dir.join(format!("{name}.mlp")),
                &format!("pad/{name}"),
                &cfg,
                &device(),
            )?));
        }
        let (mean, std): (Vec<f32>, Vec<f32>) = (m.field("mean")?, m.field("std")?);
        let d = sizes[0].first().copied().unwrap_or(0);
        if mean.len() != d || std.len() != d || std.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(
                m.error("standardisation statistics of the wrong size or non-positive".into())
            );
        }
        let ss_head = nets.pop().expect("three nets");
        let action_head = nets.pop().expect("three nets");
        let encoder = nets.pop().expect("three nets");
        Ok(PadPolicy {
            encoder,
            action_head,
            ss_head,
            mean,
            std,
            obs_clip: m.f32("obs_clip")?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn net(sizes: Vec<usize>, a: Activation, seed: u64) -> Dense {
        let mut rng = StdRng::seed_from_u64(seed);
        Dense::from_mlp(&MlpConfig::new(sizes, a).init(&device(), &mut rng))
    }

    /// L_SS's hand-written gradients in the encoder and in π_s match central finite differences
    /// (f64 sums of f32 losses, step 1e-3), and the action of the split actor equals the actor's.
    #[test]
    fn ss_gradients_match_finite_differences_and_the_split_is_the_actor() {
        let (od, ad, rows) = (3, 2, 5);
        let actor = net(vec![od, 4, 4, ad], Activation::Tanh, 1);
        let (enc, action_head) = split(&actor);
        let head = net(vec![8, 6, ad], Activation::Relu, 2);
        let mut rng = StdRng::seed_from_u64(3);
        let mut draw =
            |n: usize| -> Vec<f32> { (0..n).map(|_| rng.random_range(-1.0..1.0)).collect() };
        let (x, x1, a) = (draw(rows * od), draw(rows * od), draw(rows * ad));
        let x0 = &x[..od];
        let e: Vec<f32> = enc.forward_one(x0).iter().map(|z| z.tanh()).collect();
        let got = action_head.forward_one(&e);
        let want = actor.forward_one(x0);
        for (g, w) in got.iter().zip(&want) {
            assert!((g - w).abs() < 1e-6, "{got:?} vs {want:?}");
        }
        let (mut ge, mut gh) = (enc.zeros_like(), head.zeros_like());
        ss_loss(&enc, &head, (&x, &x1, &a), 1.0, &mut ge, Some(&mut gh));
        let loss = |e: &Dense, h: &Dense| {
            let mut z = e.zeros_like();
            ss_loss(e, h, (&x, &x1, &a), 1.0, &mut z, None) as f64
        };
        let h = 1e-3f32;
        for (k, i) in [(0usize, 0usize), (0, 5), (1, 3)] {
            let (mut p, mut m) = (enc.clone(), enc.clone());
            p.w[k][i] += h;
            m.w[k][i] -= h;
            let fd = (loss(&p, &head) - loss(&m, &head)) / (2.0 * h as f64);
            assert!(
                (fd - ge.w[k][i] as f64).abs() < 2e-3 * (1.0 + fd.abs()),
                "encoder w[{k}][{i}]: {fd} vs {}",
                ge.w[k][i]
            );
        }
        for (k, i) in [(0usize, 1usize), (1, 2)] {
            let (mut p, mut m) = (head.clone(), head.clone());
            p.w[k][i] += h;
            m.w[k][i] -= h;
            let fd = (loss(&enc, &p) - loss(&enc, &m)) / (2.0 * h as f64);
            assert!(
                (fd - gh.w[k][i] as f64).abs() < 2e-3 * (1.0 + fd.abs()),
                "π_s w[{k}][{i}]: {fd} vs {}",
                gh.w[k][i]
            );
        }
    }
}
