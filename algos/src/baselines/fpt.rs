//! FPT, Few-shot Policy Transfer (Shukla et al. 2023, "Few-shot Policy Transfer through State
//! Mapping and Behavior Cloning") as the Lapse paper runs it (appendix B.3): the original learns a
//! CycleGAN state map between the domains and clones the source policy's behaviour through it into
//! a target-domain policy; the paper replaces CycleGAN by pix2pix on D_n's paired observations.
//! Per stage n:
//!
//! 1. a translator g_n : S_{n+1} → S_n, pix2pix on D_n (the same losses as [`super::rl_gan`]);
//! 2. targets a_i = π_n(g_n(s^i_{n+1})) for every s^i_{n+1} of D_n (π_n the current policy on
//!    S_n, clipped to the action box);
//! 3. π_{n+1} = behaviour cloning of those targets on S_{n+1}
//!    ([`crate::backbones::behaviour_cloning`], TD3+BC's actor and optimiser).
//!
//! Unlike RL-GAN, the translators are not kept: each stage's policy acts on S_{n+1} directly and the
//! next stage clones it. π_0 is the protocol's (Wocar-PPO by default, as Lapse and Offline: the
//! paper does not say which; the same π_0 makes the comparison one of adaptation). The original's
//! filter that keeps successful source trajectories is left out: every trajectory of D_n is the
//! deployed policy's own behaviour.
use crate::backbones::behaviour_cloning::{self, BcConfig, Demonstrations};
use crate::backbones::ppo::PpoPolicy;
use crate::backbones::td3_bc::Td3BcPolicy;
use crate::error::{AlgoError, Result};
use crate::lapse::reconstruction::ReconConfig;
use serde::{Deserialize, Serialize};
use serl_evolutions::Dataset;
use std::collections::BTreeMap;
use std::path::Path;

const FORMAT: &str = "serl-bench/fpt-policy/1";
const META: &str = "fpt.json";

/// `[fpt]`: the translator (pix2pix's weights) and the cloning.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FptConfig {
    pub translation: ReconConfig,
    pub clone: BcConfig,
}

impl Default for FptConfig {
    fn default() -> Self {
        Self {
            translation: super::pix2pix(),
            clone: BcConfig::default(),
        }
    }
}

/// π_0 and, after the first stage, the cloned policy on the current stage.
pub struct FptPolicy {
    pub pi0: PpoPolicy,
    pub cloned: Option<Td3BcPolicy>,
    pub max_action: f32,
}

impl FptPolicy {
    pub fn new(pi0: PpoPolicy, max_action: f32) -> Self {
        Self {
            pi0,
            cloned: None,
            max_action,
        }
    }
    pub fn obs_dim(&self) -> usize {
        self.cloned
            .as_ref()
            .map_or(self.pi0.obs_rms.mean.len(), |c| c.obs_dim())
    }
    /// π_n's action: the cloned actor's, or π_0's mean before the first stage.
    pub fn act(&self, obs: &[f64]) -> Result<Vec<f32>> {
        if obs.len() != self.obs_dim() {
            return Err(AlgoError::Invalid(format!(
                "fpt acts on {} values, got {}",
                self.obs_dim(),
                obs.len()
            )));
        }
        Ok(match &self.cloned {
            Some(c) => c.act(obs),
            None => self.pi0.mean(obs),
        })
    }

    /// One stage: g_n, the targets π_n(g_n(s_{n+1})) and the cloned π_{n+1}. Reports
    /// `translation/final_loss`, `clone/final_loss` and `clone/target_gap` (the mean squared
    /// difference between the targets and D_n's executed actions: how much the translation
    /// changes what π_n would do).
    pub fn adapt(
        &mut self,
        data: &Dataset,
        cfg: &FptConfig,
        seed: u64,
        progress: &mut dyn FnMut(&str, f64),
    ) -> Result<BTreeMap<String, f64>> {
        let (p, g, mut report) =
            super::translate_stage(data, self.obs_dim(), &cfg.translation, seed, progress)?;
        let ma = self.max_action;
        let mut targets = Vec::with_capacity(data.actions.len());
        for s in g.reconstruct_batch(p.new)?.chunks(p.old_dim) {
            targets.extend(self.act(s)?.into_iter().map(|a| a.clamp(-ma, ma)));
        }
        let gap = targets
            .iter()
            .zip(&data.actions)
            .map(|(t, a)| (t - a.clamp(-ma, ma)).powi(2) as f64)
            .sum::<f64>()
            / targets.len().max(1) as f64;
        report.insert("clone/target_gap".into(), gap);
        let bc = BcConfig {
            seed: seed.wrapping_add(1),
            ..cfg.clone.clone()
        };
        let (total, every) = (bc.iterations.max(1) as f64, (bc.iterations / 20).max(1));
        let act_dim = data.meta.action_dim;
        let mut last = f32::NAN;
        let demos = Demonstrations {
            obs: p.new,
            targets: &targets,
            obs_dim: p.new_dim,
            act_dim,
        };
        let cloned = behaviour_cloning::train(&demos, ma, &bc, every, &mut |i, l| {
            last = l;
            progress("cloning", i as f64 / total)
        })?;
        report.insert("clone/final_loss".into(), last as f64);
        self.cloned = Some(cloned);
        Ok(report)
    }

    /// Writes `pi0/`, `cloned/` (after a stage) and `fpt.json` into `dir`.
    pub fn save(&self, dir: &Path) -> Result<()> {
        self.pi0.save(&dir.join("pi0"))?;
        if let Some(c) = &self.cloned {
            c.save(&dir.join("cloned"))?;
        }
        let meta = serde_json::json!({
            "pi0_obs_dim": self.pi0.obs_rms.mean.len(),
            "act_dim": self.pi0.log_std.len(),
            "cloned_obs_dim": self.cloned.as_ref().map(|c| c.obs_dim()),
            "max_action": self.max_action,
        });
        super::write_meta(dir, META, FORMAT, meta)
    }

    /// Reads a policy saved by [`save`](Self::save).
    pub fn load(dir: &Path) -> Result<FptPolicy> {
        let m = super::read_meta(dir, META, FORMAT)?;
        let (d0, ad) = (m.usize("pi0_obs_dim")?, m.usize("act_dim")?);
        let max_action = m.f32("max_action")?;
        let cloned = match m.v["cloned_obs_dim"].as_u64() {
            Some(d) => Some(Td3BcPolicy::load(&dir.join("cloned"), d as usize, ad)?),
            None => None,
        };
        Ok(FptPolicy {
            pi0: PpoPolicy::load(&dir.join("pi0"), d0, ad)?,
            cloned,
            max_action,
        })
    }
}
