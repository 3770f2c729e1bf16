//! LUSR, Latent Unified State Representation (Xing et al. 2021), as the Lapse paper runs it
//! (appendix B.3): "we learn disentangled latent representations and the offline policy using the
//! collected dataset D_n". The original trains one cycle-consistent VAE over images of several
//! domains, splitting a state into a domain-general content code c (a VAE latent) and a
//! domain-specific class code k, and learns the policy on c. Here the two domains are S_n and
//! S_{n+1}, whose sizes differ, so each domain d has its own encoder E_d(s) → (μ_d, log σ²_d, k_d)
//! and decoder G_d(c, k) → s, the content space shared. Per stage, on D_n's pairs (s_n, s_{n+1})
//! standardised per dimension:
//!
//! - forward loss (LUSR's): for each domain, c ~ N(μ_d, σ²_d) decoded with the class code of
//!   *another* sample of the same domain (the batch rolled by one), ‖G_d(c, k′_d) − s_d‖² + β·KL(
//!   N(μ_d, σ²_d) ‖ N(0, I)), both summed over dimensions and averaged over the batch, β = 10
//!   (LUSR's value);
//! - cross loss (the pairing SERL gives, our addition): the content of one domain decodes the other,
//!   with the other's class code of another sample as in the forward loss,
//!   ‖G_{n+1}(μ_n, k′_{n+1}) − s_{n+1}‖² + ‖G_n(μ_{n+1}, k′_n) − s_n‖². (With the same sample's class
//!   code, as before 2026-12-22, the class code alone carried the state: the content posterior
//!   collapsed to the prior, KL 0.000 on Hopper s0 stages 1–2, and the policy on it returned
//!   0.2 % of J_0.)
//! - backward (cycle) loss (LUSR's): z ~ N(0, I) decoded with both domains' class codes and
//!   re-encoded, ‖μ_n(G_n(z, k_n)) − μ_{n+1}(G_{n+1}(z, k_{n+1}))‖₁ summed over c, weight
//!   `cycle_weight` (1);
//! - then the policy: TD3+BC (α 0, behaviour cloning, as the Offline baseline) on D_n's transitions in content
//!   space, (μ_{n+1}(s_{n+1}), a, r, μ_{n+1}(s′_{n+1})). π_{n+1}(s) = TD3+BC(μ_{n+1}(s)).
//!
//! Sizes: content 16, class code 8 (LUSR's), encoders and decoders ReLU 256-256, Adam 3e-4, batch
//! 256, 10,000 iterations (Lapse's per-stage budget). π_0 is the protocol's (Wocar-PPO, shared with
//! Lapse), acting until the first stage.
//!
//! The representation trains on nn::dense (hand-written backpropagation, [`loss_and_grads`]), not
//! burn's autodiff, like the other loops; the test below checks the gradient against burn's
//! autodiff of the same loss. At these sizes the products dominate either way (ten passes of
//! 256 × 256 layers on 256 rows, ≈ 1.4 GFLOP an iteration): on Hopper 1,000 iterations took 29 s
//! against burn's 34 s, measured side by side on the same loaded machine; stage 1's losses agree
//! to 4 digits.
use crate::backbones::gather_rows;
use crate::backbones::ppo::PpoPolicy;
use crate::backbones::td3_bc::{
    self, Td3BcConfig, Td3BcPolicy, Transitions, concat_rows as concat,
};
use crate::error::{AlgoError, Result};
use crate::lapse::offline::transitions;
use crate::lapse::reconstruction::stats;
use crate::nn::{
    Activation, Adam, Dense, MlpConfig, Tape, dense::FlushSubnormals, device, load_mlp, save_mlp,
};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use serl_evolutions::Dataset;
use std::collections::BTreeMap;
use std::path::Path;

const FORMAT: &str = "serl-bench/lusr-policy/1";
const META: &str = "lusr.json";

/// `[lusr]`: the representation and the offline policy on it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LusrConfig {
    pub content_dim: usize,
    pub class_dim: usize,
    pub hidden: Vec<usize>,
    /// β on the KL term of the forward loss.
    pub beta: f32,
    pub cycle_weight: f32,
    pub iterations: usize,
    pub batch_size: usize,
    pub learning_rate: f64,
    /// TD3+BC on the content codes.
    pub policy: Td3BcConfig,
}

impl Default for LusrConfig {
    fn default() -> Self {
        Self {
            content_dim: 16,
            class_dim: 8,
            hidden: vec![256, 256],
            beta: 10.0,
            cycle_weight: 1.0,
            iterations: 10_000,
            batch_size: 256,
            learning_rate: 3e-4,
            policy: Td3BcConfig::default(),
        }
    }
}

/// π_0, then per stage the new domain's content encoder and the policy on its codes.
pub struct LusrPolicy {
    pub pi0: PpoPolicy,
    pub stage: Option<Stage>,
    pub max_action: f32,
}

/// One stage's representation and policy.
pub struct Stage {
    /// E_{n+1}; its first `content_dim` outputs are μ.
    pub encoder: Dense,
    pub encoder_config: MlpConfig,
    pub content_dim: usize,
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
    pub policy: Td3BcPolicy,
}

impl Stage {
    /// μ_{n+1}(s) for rows of raw observations.
    fn content(&self, rows: &[f32]) -> Vec<f32> {
        content(&self.encoder, self.content_dim, &self.mean, &self.std, rows)
    }
}

/// The content means μ(s) of `rows` (raw units) under `encoder` and its standardisation.
fn content(encoder: &Dense, c: usize, mean: &[f32], std: &[f32], rows: &[f32]) -> Vec<f32> {
    let x = standardise(rows, mean, std);
    let out = encoder.forward(&x, rows.len() / mean.len());
    out.chunks(encoder.output_size())
        .flat_map(|r| r[..c].to_vec())
        .collect()
}

fn standardise(rows: &[f32], mean: &[f32], std: &[f32]) -> Vec<f32> {
    rows.chunks(mean.len())
        .flat_map(|r| {
            r.iter()
                .zip(mean.iter().zip(std))
                .map(|(v, (m, s))| (v - m) / s)
                .collect::<Vec<_>>()
        })
        .collect()
}

fn stats32(rows: &[f32], d: usize) -> (Vec<f32>, Vec<f32>) {
    stats(&rows.iter().map(|v| *v as f64).collect::<Vec<_>>(), d)
}

impl LusrPolicy {
    pub fn new(pi0: PpoPolicy, max_action: f32) -> Self {
        Self {
            pi0,
            stage: None,
            max_action,
        }
    }
    pub fn obs_dim(&self) -> usize {
        self.stage
            .as_ref()
            .map_or(self.pi0.obs_rms.mean.len(), |s| s.mean.len())
    }
    pub fn act(&self, obs: &[f64]) -> Result<Vec<f32>> {
        if obs.len() != self.obs_dim() {
            return Err(AlgoError::Invalid(format!(
                "lusr acts on {} values, got {}",
                self.obs_dim(),
                obs.len()
            )));
        }
        Ok(match &self.stage {
            None => self.pi0.mean(obs),
            Some(s) => {
                let c = s.content(&obs.iter().map(|v| *v as f32).collect::<Vec<_>>());
                s.policy
                    .act(&c.iter().map(|v| *v as f64).collect::<Vec<_>>())
            }
        })
    }

    /// One stage: the representation on D_n's pairs, then TD3+BC on the content codes of D_n's
    /// transitions in S_{n+1}. Reports `lusr/recon_loss`, `lusr/kl`, `lusr/cross_loss`,
    /// `lusr/cycle_loss` (means over the last 5 % of the iterations), `offline/critic_loss`.
    pub fn adapt(
        &mut self,
        data: &Dataset,
        cfg: &LusrConfig,
        seed: u64,
        progress: &mut dyn FnMut(&str, f64),
    ) -> Result<BTreeMap<String, f64>> {
        let old = transitions(data, false)?;
        let new = transitions(data, true)?;
        if old.obs_dim != self.obs_dim() {
            return Err(AlgoError::Invalid(format!(
                "D_n was collected on {} observations, the policy acts on {}",
                old.obs_dim,
                self.obs_dim()
            )));
        }
        let (encoder, (mean, std), mut report) =
            train_representation(&old, &new, cfg, seed, progress)?;
        let (c, nd) = (cfg.content_dim, new.obs_dim);
        let latent = Transitions {
            obs_dim: c,
            obs: content(&encoder, c, &mean, &std, &new.obs),
            next_obs: content(&encoder, c, &mean, &std, &new.next_obs),
            ..new
        };
        let tc = Td3BcConfig {
            seed: seed.wrapping_add(1),
            ..cfg.policy.clone()
        };
        let total = tc.iterations.max(1) as f64;
        let (policy, log) = td3_bc::train(
            &latent,
            self.max_action,
            &tc,
            (tc.iterations / 20).max(1),
            &mut |r| progress("offline", r.iteration as f64 / total),
        )?;
        if let Some(l) = log.last().filter(|l| !l.critic_loss.is_nan()) {
            report.insert("offline/critic_loss".into(), l.critic_loss as f64);
        }
        self.stage = Some(Stage {
            encoder,
            encoder_config: enc_config(nd, cfg),
            content_dim: c,
            mean,
            std,
            policy,
        });
        Ok(report)
    }

    /// Writes `pi0/` and, after a stage, `encoder.mlp`, `policy/` and `lusr.json` into `dir`.
    pub fn save(&self, dir: &Path) -> Result<()> {
        self.pi0.save(&dir.join("pi0"))?;
        let mut meta = serde_json::json!({
            "stage": false, "max_action": self.max_action,
            "pi0_obs_dim": self.pi0.obs_rms.mean.len(), "act_dim": self.pi0.log_std.len(),
        });
        let Some(s) = &self.stage else {
            return super::write_meta(dir, META, FORMAT, meta);
        };
        let enc = s.encoder.to_mlp(&device());
        save_mlp(
            &dir.join("encoder.mlp"),
            "lusr/encoder",
            &s.encoder_config,
            &enc,
        )?;
        s.policy.save(&dir.join("policy"))?;
        for (k, x) in [
            ("stage", serde_json::json!(true)),
            ("content_dim", s.content_dim.into()),
            ("mean", serde_json::json!(s.mean)),
            ("std", serde_json::json!(s.std)),
            ("encoder", serde_json::json!(s.encoder_config.sizes)),
        ] {
            meta[k] = x;
        }
        super::write_meta(dir, META, FORMAT, meta)
    }

    /// Reads a policy saved by [`save`](Self::save).
    pub fn load(dir: &Path) -> Result<LusrPolicy> {
        let m = super::read_meta(dir, META, FORMAT)?;
        let pi0 = PpoPolicy::load(
            &dir.join("pi0"),
            m.usize("pi0_obs_dim")?,
            m.usize("act_dim")?,
        )?;
        let max_action = m.f32("max_action")?;
        if m.v["stage"] != true {
            return Ok(LusrPolicy::new(pi0, max_action));
        }
        let enc_sizes: Vec<usize> = m.field("encoder")?;
        let c = m.usize("content_dim")?;
        let encoder_config = MlpConfig::new(enc_sizes, Activation::Relu);
        let enc = load_mlp(
            &dir.join("encoder.mlp"),
            "lusr/encoder",
            &encoder_config,
            &device(),
        )?;
        let (mean, std): (Vec<f32>, Vec<f32>) = (m.field("mean")?, m.field("std")?);
        if mean.len() != encoder_config.sizes[0] || std.len() != mean.len() {
            return Err(m.error("standardisation statistics of the wrong size".into()));
        }
        let policy = Td3BcPolicy::load(&dir.join("policy"), c, pi0.log_std.len())?;
        Ok(LusrPolicy {
            pi0,
            max_action,
            stage: Some(Stage {
                encoder: Dense::from_mlp(&enc),
                encoder_config,
                content_dim: c,
                mean,
                std,
                policy,
            }),
        })
    }
}

/// An encoder (`out` = 2·content + class) or decoder MLP of the configured widths.
fn enc_config(input: usize, cfg: &LusrConfig) -> MlpConfig {
    mlp(input, 2 * cfg.content_dim + cfg.class_dim, cfg)
}

fn mlp(input: usize, output: usize, cfg: &LusrConfig) -> MlpConfig {
    let sizes = std::iter::once(input)
        .chain(cfg.hidden.iter().copied())
        .chain(std::iter::once(output))
        .collect();
    MlpConfig::new(sizes, Activation::Relu)
}

/// `rows · c` standard normal draws.
fn normal(rng: &mut StdRng, rows: usize, c: usize) -> Vec<f32> {
    (0..rows * c).map(|_| StandardNormal.sample(rng)).collect()
}

/// Column block `[from, from + w)` of rows of width `width`.
fn columns(x: &[f32], width: usize, from: usize, w: usize) -> Vec<f32> {
    x.chunks_exact(width)
        .flat_map(|r| r[from..from + w].iter().copied())
        .collect()
}

/// Adds `g` (rows of width `w`) into column block `[from, from + w)` of `dst` (rows of width
/// `width`), row i of `g` going to row (i + shift) mod rows of `dst` (shift 1 undoes a roll).
fn add_columns(dst: &mut [f32], width: usize, from: usize, g: &[f32], w: usize, shift: usize) {
    let rows = dst.len() / width;
    for (i, r) in g.chunks_exact(w).enumerate() {
        let j = (i + shift) % rows;
        dst[j * width + from..j * width + from + w]
            .iter_mut()
            .zip(r)
            .for_each(|(d, v)| *d += v);
    }
}

/// Rows rolled by one: row i takes row i + 1's values (the last takes the first's).
fn roll(x: &[f32], w: usize) -> Vec<f32> {
    x[w..].iter().chain(&x[..w]).copied().collect()
}

/// Σ_dims (y − x)² averaged over rows, and its gradient in y.
fn sq(y: &[f32], x: &[f32], rows: usize) -> (f32, Vec<f32>) {
    let value = y.iter().zip(x).map(|(y, x)| (y - x).powi(2)).sum::<f32>() / rows as f32;
    let grad = y
        .iter()
        .zip(x)
        .map(|(y, x)| 2.0 * (y - x) / rows as f32)
        .collect();
    (value, grad)
}

/// Index 0 is S_n's (old) domain, 1 S_{n+1}'s (new).
const DOMAINS: [usize; 2] = [0, 1];

/// The encoders and decoders of both domains.
#[derive(Clone, Debug)]
struct Nets {
    enc: [Dense; 2],
    dec: [Dense; 2],
}

impl Nets {
    fn zeros_like(&self) -> Nets {
        Nets {
            enc: self.enc.each_ref().map(Dense::zeros_like),
            dec: self.dec.each_ref().map(Dense::zeros_like),
        }
    }
    fn params(&self) -> impl Iterator<Item = &Vec<f32>> {
        self.enc.iter().chain(&self.dec).flat_map(Dense::params)
    }
    fn params_mut(&mut self) -> impl Iterator<Item = &mut Vec<f32>> {
        self.enc
            .iter_mut()
            .chain(&mut self.dec)
            .flat_map(Dense::params_mut)
    }
}

/// One minibatch: both domains' standardised rows and the iteration's noise — ε of the two
/// reparameterised samples and z of the cycle.
struct Batch {
    rows: usize,
    x: [Vec<f32>; 2],
    eps: [Vec<f32>; 2],
    z: Vec<f32>,
}

/// The forward passes of one domain, kept for the backward pass.
#[derive(Default)]
struct Passes {
    /// E_d(x_d) → (μ, log σ², k).
    enc: Tape,
    /// G_d(c_d, roll(k_d)), the forward loss.
    fwd: Tape,
    /// G_d(μ_e, k_d), the cross loss (e the other domain).
    cross: Tape,
    /// G_d(z, k_d), and E_d of it, the cycle loss.
    dec_z: Tape,
    enc_z: Tape,
}

/// The loss of one iteration (module docs) as [recon, KL, cross, cycle], its gradient added into
/// `grads`. Backpropagation by hand through every use of the four networks (nn::dense):
/// c = μ + e^{lv/2}·ε gives ∂c/∂μ = 1, ∂c/∂lv = ½e^{lv/2}·ε; KL's ∂/∂μ = μ, ∂/∂lv = ½(e^{lv} − 1);
/// |·|′ = sign (0 at 0, as burn's); a rolled class code sends its gradient back one row down.
/// The unit test checks all of it against burn's autodiff of the same loss.
fn loss_and_grads(nets: &Nets, grads: &mut Nets, b: &Batch, cfg: &LusrConfig) -> [f32; 4] {
    let (c, kd, n) = (cfg.content_dim, cfg.class_dim, b.rows);
    let h = 2 * c + kd;
    let mut p: [Passes; 2] = Default::default();
    for d in DOMAINS {
        nets.enc[d].forward_tape(&b.x[d], n, &mut p[d].enc);
    }
    let out = |d: usize, from, w| columns(p[d].enc.output(), h, from, w);
    let (mu, lv, k) = (
        DOMAINS.map(|d| out(d, 0, c)),
        DOMAINS.map(|d| out(d, c, c)),
        DOMAINS.map(|d| out(d, 2 * c, kd)),
    );
    let mut dh = DOMAINS.map(|_| vec![0f32; n * h]);
    let mut losses = [0f32; 4];
    let sign;
    (losses[3], sign) = cycle_forward(nets, &mut p, &b.z, &k, cfg);
    for d in DOMAINS {
        let e = 1 - d;
        // Both decodings below take another sample's class code: k_d rolled by one row.
        let k_rolled = roll(&k[d], kd);
        // Forward: ‖G_d(μ + e^{lv/2}ε, roll(k_d)) − x_d‖² + β·KL.
        let sd: Vec<f32> = lv[d].iter().map(|l| (0.5 * l).exp()).collect();
        let cd: Vec<f32> = (0..n * c).map(|j| mu[d][j] + sd[j] * b.eps[d][j]).collect();
        let fin = concat(&cd, &k_rolled, c, kd);
        nets.dec[d].forward_tape(&fin, n, &mut p[d].fwd);
        let (v, dy) = sq(p[d].fwd.output(), &b.x[d], n);
        losses[0] += v;
        let din = nets.dec[d]
            .backward(&p[d].fwd, &dy, Some(&mut grads.dec[d]), true)
            .expect("input gradient");
        let dc = columns(&din, c + kd, 0, c);
        let mut dlv: Vec<f32> = (0..n * c)
            .map(|j| dc[j] * 0.5 * sd[j] * b.eps[d][j])
            .collect();
        let mut dmu = dc;
        add_columns(&mut dh[d], h, 2 * c, &columns(&din, c + kd, c, kd), kd, 1);
        let (beta, rows) = (cfg.beta, n as f32);
        for j in 0..n * c {
            let ev = lv[d][j].exp();
            losses[1] += 0.5 * (ev + mu[d][j].powi(2) - lv[d][j] - 1.0) / rows;
            dmu[j] += beta * mu[d][j] / rows;
            dlv[j] += beta * 0.5 * (ev - 1.0) / rows;
        }
        add_columns(&mut dh[d], h, 0, &dmu, c, 0);
        add_columns(&mut dh[d], h, c, &dlv, c, 0);
        // Cross: ‖G_d(μ_e, roll(k_d)) − x_d‖².
        nets.dec[d].forward_tape(&concat(&mu[e], &k_rolled, c, kd), n, &mut p[d].cross);
        let (v, dy) = sq(p[d].cross.output(), &b.x[d], n);
        losses[2] += v;
        let din = nets.dec[d]
            .backward(&p[d].cross, &dy, Some(&mut grads.dec[d]), true)
            .expect("input gradient");
        add_columns(&mut dh[e], h, 0, &columns(&din, c + kd, 0, c), c, 0);
        add_columns(&mut dh[d], h, 2 * c, &columns(&din, c + kd, c, kd), kd, 1);
        // Cycle: ±w·sign/n on E_d(G_d(z, k_d))'s content, through both networks to k_d.
        let s = if d == 0 { 1.0 } else { -1.0 } * cfg.cycle_weight / rows;
        let mut dg = vec![0f32; n * h];
        add_columns(
            &mut dg,
            h,
            0,
            &sign.iter().map(|v| v * s).collect::<Vec<_>>(),
            c,
            0,
        );
        let dy = nets.enc[d]
            .backward(&p[d].enc_z, &dg, Some(&mut grads.enc[d]), true)
            .expect("input gradient");
        let din = nets.dec[d]
            .backward(&p[d].dec_z, &dy, Some(&mut grads.dec[d]), true)
            .expect("input gradient");
        add_columns(&mut dh[d], h, 2 * c, &columns(&din, c + kd, c, kd), kd, 0);
    }
    for d in DOMAINS {
        nets.enc[d].backward(&p[d].enc, &dh[d], Some(&mut grads.enc[d]), false);
    }
    losses
}

/// The cycle's forward passes E_d(G_d(z, k_d)) of both domains, recorded in `p` (their re-encodings
/// are compared with each other, so both run before any backward pass): the loss
/// Σ_c |μ_n(·) − μ_{n+1}(·)| averaged over rows, and the sign of each difference.
fn cycle_forward(
    nets: &Nets,
    p: &mut [Passes; 2],
    z: &[f32],
    k: &[Vec<f32>; 2],
    cfg: &LusrConfig,
) -> (f32, Vec<f32>) {
    let (c, kd) = (cfg.content_dim, cfg.class_dim);
    let n = z.len() / c;
    for d in DOMAINS {
        nets.dec[d].forward_tape(&concat(z, &k[d], c, kd), n, &mut p[d].dec_z);
        nets.enc[d].forward_tape(p[d].dec_z.output(), n, &mut p[d].enc_z);
    }
    let back = DOMAINS.map(|d| columns(p[d].enc_z.output(), 2 * c + kd, 0, c));
    let diff: Vec<f32> = back[0].iter().zip(&back[1]).map(|(a, b)| a - b).collect();
    let sign = diff
        .iter()
        .map(|&v| match v {
            v if v > 0.0 => 1.0,
            v if v < 0.0 => -1.0,
            _ => 0.0,
        })
        .collect();
    (diff.iter().map(|v| v.abs()).sum::<f32>() / n as f32, sign)
}

/// The cycle-consistent VAE of both domains on D_n's pairs (module docs), on nn::dense with one
/// Adam over the four networks (burn's, as the loop had on burn). Returns E_{n+1}, the new
/// domain's standardisation and the last losses.
#[allow(clippy::type_complexity)]
fn train_representation(
    old: &Transitions,
    new: &Transitions,
    cfg: &LusrConfig,
    seed: u64,
    progress: &mut dyn FnMut(&str, f64),
) -> Result<(Dense, (Vec<f32>, Vec<f32>), BTreeMap<String, f64>)> {
    let (n, od, nd, c) = (new.len(), old.obs_dim, new.obs_dim, cfg.content_dim);
    if n < 2 {
        return Err(AlgoError::Invalid(format!(
            "lusr: D_n has {n} rows, needs ≥ 2"
        )));
    }
    let _ftz = FlushSubnormals::new();
    let (so, sn) = (stats32(&old.obs, od), stats32(&new.obs, nd));
    let all = [
        standardise(&old.obs, &so.0, &so.1),
        standardise(&new.obs, &sn.0, &sn.1),
    ];
    let mut rng = StdRng::seed_from_u64(seed);
    let mut init = |m: MlpConfig| Dense::from_mlp(&m.init(&device(), &mut rng));
    let enc = [init(enc_config(od, cfg)), init(enc_config(nd, cfg))];
    let decoder = |o| mlp(c + cfg.class_dim, o, cfg);
    let dec = [init(decoder(od)), init(decoder(nd))];
    let mut nets = Nets { enc, dec };
    let mut grads = nets.zeros_like();
    let mut adam = Adam::for_params(nets.params());
    let rows = cfg.batch_size.clamp(2, n);
    let window = (cfg.iterations / 20).max(1);
    let mut last = [0f64; 4];
    for it in 0..cfg.iterations {
        let idx: Vec<usize> = (0..rows).map(|_| rng.random_range(0..n)).collect();
        let x = [(&all[0], od), (&all[1], nd)].map(|(a, w)| gather_rows(a, w, &idx));
        let eps = [normal(&mut rng, rows, c), normal(&mut rng, rows, c)];
        let z = normal(&mut rng, rows, c);
        let batch = Batch { rows, x, eps, z };
        let losses = loss_and_grads(&nets, &mut grads, &batch, cfg);
        if it + window >= cfg.iterations {
            for (s, v) in last.iter_mut().zip(losses) {
                *s += v as f64 / window.min(cfg.iterations) as f64;
            }
        }
        adam.step_params(cfg.learning_rate, nets.params_mut(), grads.params());
        grads.params_mut().for_each(|g| g.fill(0.0));
        if (it + 1) % window == 0 {
            progress("representation", (it + 1) as f64 / cfg.iterations as f64);
        }
    }
    let report = [
        "lusr/recon_loss",
        "lusr/kl",
        "lusr/cross_loss",
        "lusr/cycle_loss",
    ]
    .iter()
    .zip(last)
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    let [_, enc_new] = nets.enc;
    Ok((enc_new, sn, report))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::Mlp;
    use burn::tensor::{Device, Tensor, TensorData};

    fn t2(v: &[f32], r: usize, c: usize, d: &Device) -> Tensor<2> {
        Tensor::from_data(TensorData::new(v.to_vec(), [r, c]), d)
    }

    /// The iteration's loss written with burn tensors, the form the loop had before nn::dense:
    /// recon + β·KL + cross + w·cycle on the networks `[E_n, E_{n+1}, G_n, G_{n+1}]`.
    fn burn_loss(m: &[Mlp; 4], b: &Batch, cfg: &LusrConfig, dev: &Device) -> Tensor<1> {
        let (n, c, kd) = (b.rows, cfg.content_dim, cfg.class_dim);
        let xs = [0, 1].map(|d| t2(&b.x[d], n, b.x[d].len() / n, dev));
        let h = [0, 1].map(|d| m[d].forward(xs[d].clone()));
        let part = |d: usize, from, w| h[d].clone().narrow(1, from, w);
        let (mu, lv, k) = (
            [0, 1].map(|d| part(d, 0, c)),
            [0, 1].map(|d| part(d, c, c)),
            [0, 1].map(|d| part(d, 2 * c, kd)),
        );
        let sq = |a: Tensor<2>, b: Tensor<2>| (a - b).powi_scalar(2).sum_dim(1).mean();
        let roll =
            |x: Tensor<2>| Tensor::cat(vec![x.clone().narrow(0, 1, n - 1), x.narrow(0, 0, 1)], 0);
        let mut loss = Tensor::<1>::zeros([1], dev);
        for d in [0, 1] {
            let e = 1 - d;
            let cd = mu[d].clone() + (lv[d].clone() * 0.5).exp() * t2(&b.eps[d], n, c, dev);
            let fwd = m[2 + d].forward(Tensor::cat(vec![cd, roll(k[d].clone())], 1));
            let kl = ((lv[d].clone().exp() + mu[d].clone().powi_scalar(2) - lv[d].clone() - 1.0)
                * 0.5)
                .sum_dim(1)
                .mean();
            let cross = m[2 + d].forward(Tensor::cat(vec![mu[e].clone(), roll(k[d].clone())], 1));
            loss = loss + sq(fwd, xs[d].clone()) + kl * cfg.beta + sq(cross, xs[d].clone());
        }
        let back = [0, 1].map(|d| {
            let z = Tensor::cat(vec![t2(&b.z, n, c, dev), k[d].clone()], 1);
            m[d].forward(m[2 + d].forward(z)).narrow(1, 0, c)
        });
        let [bo, bn] = back;
        loss + (bo - bn).abs().sum_dim(1).mean() * cfg.cycle_weight
    }

    /// The hand-written gradient of every parameter of the four networks equals burn's autodiff
    /// of the same loss, and the four losses add up to burn's value.
    #[test]
    fn the_hand_written_gradient_equals_burns_autodiff() {
        let cfg = LusrConfig {
            hidden: vec![12, 10],
            content_dim: 3,
            class_dim: 2,
            beta: 0.7,
            cycle_weight: 1.3,
            ..LusrConfig::default()
        };
        let (n, od, nd, c) = (9, 4, 5, 3);
        let mut rng = StdRng::seed_from_u64(11);
        let mut init = |m: MlpConfig| Dense::from_mlp(&m.init(&device(), &mut rng));
        let nets = Nets {
            enc: [init(enc_config(od, &cfg)), init(enc_config(nd, &cfg))],
            dec: [init(mlp(c + 2, od, &cfg)), init(mlp(c + 2, nd, &cfg))],
        };
        let batch = Batch {
            rows: n,
            x: [normal(&mut rng, n, od), normal(&mut rng, n, nd)],
            eps: [normal(&mut rng, n, c), normal(&mut rng, n, c)],
            z: normal(&mut rng, n, c),
        };
        let mut grads = nets.zeros_like();
        let losses = loss_and_grads(&nets, &mut grads, &batch, &cfg);
        let dev = device().autodiff();
        let all: Vec<&Dense> = nets.enc.iter().chain(&nets.dec).collect();
        let m: [Mlp; 4] = std::array::from_fn(|i| all[i].to_mlp(&dev));
        let loss = burn_loss(&m, &batch, &cfg, &dev);
        let value = loss.clone().into_scalar::<f32>();
        let ours = losses[0] + cfg.beta * losses[1] + losses[2] + cfg.cycle_weight * losses[3];
        assert!(
            (value - ours).abs() < 1e-4 * value.abs().max(1.0),
            "{value} vs {ours}"
        );
        let g = loss.backward();
        let mine: Vec<&Dense> = grads.enc.iter().chain(&grads.dec).collect();
        for (net, (mlp, want)) in m.iter().zip(mine).enumerate() {
            for (l, layer) in mlp.layers.iter().enumerate() {
                let gw: Vec<f32> = layer
                    .weight
                    .grad(&g)
                    .unwrap()
                    .into_data()
                    .try_to_vec::<f32>()
                    .unwrap();
                let b = layer.bias.as_ref().unwrap();
                let gb: Vec<f32> = b.grad(&g).unwrap().into_data().try_to_vec::<f32>().unwrap();
                for (burn, ours) in [(gw, &want.w[l]), (gb, &want.b[l])] {
                    for (x, y) in burn.iter().zip(ours.iter()) {
                        assert!(
                            (x - y).abs() < 1e-4 + 1e-3 * x.abs(),
                            "net {net} layer {l}: {x} vs {y}"
                        );
                    }
                }
            }
        }
    }

    /// Pairs where S_{n+1} is a fixed linear map of S_n: longer training lowers the forward and
    /// the cross-domain reconstruction errors, and a seed repeats its numbers exactly.
    #[test]
    fn the_representation_learns_paired_domains_and_is_deterministic() {
        let mut rng = StdRng::seed_from_u64(5);
        let (n, od, nd) = (256, 4, 6);
        let old: Vec<f32> = (0..n * od).map(|_| rng.random_range(-1.0..1.0)).collect();
        let new: Vec<f32> = old
            .chunks(od)
            .flat_map(|s| {
                (0..nd).map(move |j| s[j % od] * (1.0 + j as f32) - 0.5 * s[(j + 1) % od])
            })
            .collect();
        let tr = |obs: Vec<f32>, d: usize| Transitions {
            obs_dim: d,
            act_dim: 1,
            next_obs: obs.clone(),
            obs,
            actions: vec![0.0; n],
            rewards: vec![0.0; n],
            terminals: vec![0.0; n],
        };
        let (a, b) = (tr(old, od), tr(new, nd));
        let cfg = |iterations| LusrConfig {
            hidden: vec![32, 32],
            content_dim: 4,
            class_dim: 2,
            beta: 0.1,
            batch_size: 64,
            learning_rate: 1e-3,
            iterations,
            ..LusrConfig::default()
        };
        let run = |it| {
            train_representation(&a, &b, &cfg(it), 3, &mut |_, _| {})
                .unwrap()
                .2
        };
        let (short, long) = (run(20), run(800));
        for k in ["lusr/recon_loss", "lusr/cross_loss"] {
            assert!(
                long[k] < 0.5 * short[k],
                "{k}: {} after 800 steps, {} after 20",
                long[k],
                short[k]
            );
        }
        assert_eq!(run(20), short);
    }
}
