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
//!   ‖G_{n+1}(μ_n, k_{n+1}) − s_{n+1}‖² + ‖G_n(μ_{n+1}, k_n) − s_n‖²;
//! - backward (cycle) loss (LUSR's): z ~ N(0, I) decoded with both domains' class codes and
//!   re-encoded, ‖μ_n(G_n(z, k_n)) − μ_{n+1}(G_{n+1}(z, k_{n+1}))‖₁ summed over c, weight
//!   `cycle_weight` (1);
//! - then the policy: TD3+BC (α 2.5, as the Offline baseline) on D_n's transitions in content
//!   space, (μ_{n+1}(s_{n+1}), a, r, μ_{n+1}(s′_{n+1})). π_{n+1}(s) = TD3+BC(μ_{n+1}(s)).
//!
//! Sizes: content 16, class code 8 (LUSR's), encoders and decoders ReLU 256-256, Adam 3e-4, batch
//! 256, 10,000 iterations (Lapse's per-stage budget). π_0 is the protocol's (Wocar-PPO, shared with
//! Lapse), acting until the first stage.
use crate::backbones::ppo::PpoPolicy;
use crate::backbones::td3_bc::{self, Td3BcConfig, Td3BcPolicy, Transitions};
use crate::error::{AlgoError, Result};
use crate::lapse::offline::transitions;
use crate::lapse::reconstruction::stats;
use crate::nn::{Activation, Dense, Mlp, MlpConfig, device, load_mlp, save_mlp};
use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Tensor, TensorData};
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

/// The encoders and decoders of both domains, trained together.
#[derive(Module, Debug)]
struct Nets {
    enc_old: Mlp,
    enc_new: Mlp,
    dec_old: Mlp,
    dec_new: Mlp,
}

fn t2(v: Vec<f32>, r: usize, c: usize, d: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(v, [r, c]), d)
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
        let (enc, (mean, std), mut report) = train_representation(&old, &new, cfg, seed, progress)?;
        let encoder = Dense::from_mlp(&enc);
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

/// `rows` standard normal draws of width `c` as a tensor.
fn normal(rng: &mut StdRng, rows: usize, c: usize, d: &Device) -> Tensor<2> {
    let v: Vec<f32> = (0..rows * c).map(|_| StandardNormal.sample(rng)).collect();
    t2(v, rows, c, d)
}

/// Rows rolled by one: row i takes row i + 1's values (the last takes the first's).
fn roll(x: Tensor<2>, rows: usize) -> Tensor<2> {
    Tensor::cat(vec![x.clone().narrow(0, 1, rows - 1), x.narrow(0, 0, 1)], 0)
}

/// Σ_dims (a − b)², averaged over rows.
fn sq(a: Tensor<2>, b: Tensor<2>) -> Tensor<1> {
    (a - b).powi_scalar(2).sum_dim(1).mean()
}

/// The cycle-consistent VAE of both domains on D_n's pairs (module docs). Returns E_{n+1}, the
/// new domain's standardisation and the last losses.
#[allow(clippy::type_complexity)]
fn train_representation(
    old: &Transitions,
    new: &Transitions,
    cfg: &LusrConfig,
    seed: u64,
    progress: &mut dyn FnMut(&str, f64),
) -> Result<(Mlp, (Vec<f32>, Vec<f32>), BTreeMap<String, f64>)> {
    let (n, od, nd, c, kd) = (
        new.len(),
        old.obs_dim,
        new.obs_dim,
        cfg.content_dim,
        cfg.class_dim,
    );
    if n < 2 {
        return Err(AlgoError::Invalid(format!(
            "lusr: D_n has {n} rows, needs ≥ 2"
        )));
    }
    let (so, sn) = (stats32(&old.obs, od), stats32(&new.obs, nd));
    let (xo_all, xn_all) = (
        standardise(&old.obs, &so.0, &so.1),
        standardise(&new.obs, &sn.0, &sn.1),
    );
    let dev = device().autodiff();
    let mut rng = StdRng::seed_from_u64(seed);
    let mut nets = Nets {
        enc_old: enc_config(od, cfg).init(&dev, &mut rng),
        enc_new: enc_config(nd, cfg).init(&dev, &mut rng),
        dec_old: mlp(c + kd, od, cfg).init(&dev, &mut rng),
        dec_new: mlp(c + kd, nd, cfg).init(&dev, &mut rng),
    };
    let mut opt = AdamConfig::new().init();
    let b = cfg.batch_size.clamp(2, n);
    let window = (cfg.iterations / 20).max(1);
    let mut last = [0f64; 4];
    for it in 0..cfg.iterations {
        let idx: Vec<usize> = (0..b).map(|_| rng.random_range(0..n)).collect();
        let xo = t2(
            crate::backbones::gather_rows(&xo_all, od, &idx),
            b,
            od,
            &dev,
        );
        let xn = t2(
            crate::backbones::gather_rows(&xn_all, nd, &idx),
            b,
            nd,
            &dev,
        );
        let split = |h: Tensor<2>| {
            (
                h.clone().narrow(1, 0, c),
                h.clone().narrow(1, c, c),
                h.narrow(1, 2 * c, kd),
            )
        };
        let (mu_o, lv_o, k_o) = split(nets.enc_old.forward(xo.clone()));
        let (mu_n, lv_n, k_n) = split(nets.enc_new.forward(xn.clone()));
        let sample = |mu: Tensor<2>, lv: Tensor<2>, rng: &mut StdRng| {
            mu + (lv * 0.5).exp() * normal(rng, b, c, &dev)
        };
        let kl = |mu: Tensor<2>, lv: Tensor<2>| {
            ((lv.clone().exp() + mu.powi_scalar(2) - lv - 1.0) * 0.5)
                .sum_dim(1)
                .mean()
        };
        let c_o = sample(mu_o.clone(), lv_o.clone(), &mut rng);
        let c_n = sample(mu_n.clone(), lv_n.clone(), &mut rng);
        let recon = sq(
            nets.dec_old
                .forward(Tensor::cat(vec![c_o, roll(k_o.clone(), b)], 1)),
            xo.clone(),
        ) + sq(
            nets.dec_new
                .forward(Tensor::cat(vec![c_n, roll(k_n.clone(), b)], 1)),
            xn.clone(),
        );
        let kls = kl(mu_o.clone(), lv_o) + kl(mu_n.clone(), lv_n);
        let cross = sq(
            nets.dec_new
                .forward(Tensor::cat(vec![mu_o, k_n.clone()], 1)),
            xn,
        ) + sq(
            nets.dec_old
                .forward(Tensor::cat(vec![mu_n, k_o.clone()], 1)),
            xo,
        );
        let z = normal(&mut rng, b, c, &dev);
        let back_o = nets
            .enc_old
            .forward(nets.dec_old.forward(Tensor::cat(vec![z.clone(), k_o], 1)));
        let back_n = nets
            .enc_new
            .forward(nets.dec_new.forward(Tensor::cat(vec![z, k_n], 1)));
        let cycle = (back_o.narrow(1, 0, c) - back_n.narrow(1, 0, c))
            .abs()
            .sum_dim(1)
            .mean();
        let loss = recon.clone()
            + kls.clone() * cfg.beta
            + cross.clone()
            + cycle.clone() * cfg.cycle_weight;
        if it + window >= cfg.iterations {
            for (s, t) in last.iter_mut().zip([recon, kls, cross, cycle]) {
                *s += t.into_scalar::<f32>() as f64 / window.min(cfg.iterations) as f64;
            }
        }
        let grads = GradientsParams::from_grads(loss.backward(), &nets);
        nets = opt.step(cfg.learning_rate, nets, grads);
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
    Ok((nets.valid().enc_new, sn, report))
}

#[cfg(test)]
mod tests {
    use super::*;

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
