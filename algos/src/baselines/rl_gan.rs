//! RL-GAN (Gamrian & Goldberg 2019, "Transfer Learning for Related Reinforcement Learning Tasks
//! via Image-to-Image Translation") as the Lapse paper runs it (appendix B.3): the original learns
//! an unpaired translation (UNIT / CycleGAN) from the target domain to the source domain and reuses
//! the source policy on translated observations; with D_n's paired observations the paper uses
//! pix2pix instead. Per stage n, a translator g_n : S_{n+1} → S_n is trained on D_n with
//!
//! - the discriminator loss ½[BCE(d(s_{n+1}, s_n), 1) + BCE(d(s_{n+1}, g_n(s_{n+1})), 0)],
//! - the generator loss BCE(d(s_{n+1}, g_n(s_{n+1})), 1) + λ ‖g_n(s_{n+1}) − s_n‖₁, λ = 100
//!   ([`super::pix2pix`]),
//!
//! and the policy is composed: π_{n+1} = π_n ∘ g_n = π_0 ∘ g_0 ∘ … ∘ g_n. π_0 is a plain PPO
//! policy ("without robust training", §4.1; the zoo's preset sets `[pretrain] algo = "ppo"`), acting
//! by its mean.
use crate::backbones::ppo::PpoPolicy;
use crate::error::{AlgoError, Result};
use crate::lapse::reconstruction::{ReconConfig, Reconstructor};
use serde::{Deserialize, Serialize};
use serl_evolutions::Dataset;
use std::collections::BTreeMap;
use std::path::Path;

const FORMAT: &str = "serl-bench/rl-gan-policy/1";
const META: &str = "rl_gan.json";

/// `[rl_gan]`: the translator's settings (pix2pix's weights by default).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RlGanConfig {
    pub translation: ReconConfig,
}

impl Default for RlGanConfig {
    fn default() -> Self {
        Self {
            translation: super::pix2pix(),
        }
    }
}

/// π_0 and the translators g_0 … g_{n-1} of the stages so far.
pub struct RlGanPolicy {
    pub pi0: PpoPolicy,
    pub translators: Vec<Reconstructor>,
}

impl RlGanPolicy {
    pub fn new(pi0: PpoPolicy) -> Self {
        Self {
            pi0,
            translators: Vec::new(),
        }
    }
    /// Size of the observations the policy acts on now (S_n's).
    pub fn obs_dim(&self) -> usize {
        self.translators
            .last()
            .map_or(self.pi0.obs_rms.mean.len(), |g| g.new_dim())
    }
    /// s_0 = g_0(… g_{n-1}(s_n)) for an observation of the current stage.
    pub fn translate(&self, obs: &[f64]) -> Result<Vec<f64>> {
        let mut s = obs.to_vec();
        for g in self.translators.iter().rev() {
            s = g.reconstruct(&s)?;
        }
        Ok(s)
    }
    /// π_0's mean action on the translated observation.
    pub fn act(&self, obs: &[f64]) -> Result<Vec<f32>> {
        if obs.len() != self.obs_dim() {
            return Err(AlgoError::Invalid(format!(
                "rl-gan acts on {} values, got {}",
                self.obs_dim(),
                obs.len()
            )));
        }
        Ok(self.pi0.mean(&self.translate(obs)?))
    }

    /// One stage: trains g_n on D_n (seeded by `seed`) and appends it. Reports
    /// `translation/final_loss` (the last logged L1 term, standardised units).
    pub fn adapt(
        &mut self,
        data: &Dataset,
        cfg: &RlGanConfig,
        seed: u64,
        progress: &mut dyn FnMut(&str, f64),
    ) -> Result<BTreeMap<String, f64>> {
        let (_, g, report) =
            super::translate_stage(data, self.obs_dim(), &cfg.translation, seed, progress)?;
        self.translators.push(g);
        Ok(report)
    }

    /// Writes `pi0/`, `g-0/` … and `rl_gan.json` (format, stage count, sizes) into `dir`.
    pub fn save(&self, dir: &Path) -> Result<()> {
        self.pi0.save(&dir.join("pi0"))?;
        for (k, g) in self.translators.iter().enumerate() {
            g.save(&dir.join(format!("g-{k}")))?;
        }
        let dims: Vec<usize> = std::iter::once(self.pi0.obs_rms.mean.len())
            .chain(self.translators.iter().map(|g| g.new_dim()))
            .collect();
        let meta = serde_json::json!({"act_dim": self.pi0.log_std.len(), "obs_dims": dims});
        super::write_meta(dir, META, FORMAT, meta)
    }

    /// Reads a policy saved by [`save`](Self::save).
    pub fn load(dir: &Path) -> Result<RlGanPolicy> {
        let m = super::read_meta(dir, META, FORMAT)?;
        let dims: Vec<usize> = serde_json::from_value(m.v["obs_dims"].clone())
            .map_err(|e| m.error(format!("corrupt obs_dims: {e}")))?;
        let act_dim = m.usize("act_dim")?;
        let Some(&d0) = dims.first() else {
            return Err(m.error("no observation sizes".into()));
        };
        let pi0 = PpoPolicy::load(&dir.join("pi0"), d0, act_dim)?;
        let translators = dims
            .windows(2)
            .enumerate()
            .map(|(k, w)| Reconstructor::load(&dir.join(format!("g-{k}")), w[1], w[0]))
            .collect::<Result<Vec<_>>>()?;
        Ok(RlGanPolicy { pi0, translators })
    }
}
