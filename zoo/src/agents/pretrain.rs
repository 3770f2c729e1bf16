//! π_0 for the vector tasks: Wocar-PPO (Lapse Eq. 5, C.1) or plain PPO, trained online in M_0.
use crate::agent::{Progress, Report};
use crate::error::{Result, ZooError};
use serde::{Deserialize, Serialize};
use serl_algos::backbones::ppo::{self, PpoPolicy};
use serl_algos::backbones::wocar_ppo::{self, WocarConfig};
use serl_envs::Kwargs;

/// `[pretrain]`: which backbone and its budget; everything else is Wocar's per-task setting.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PretrainConfig {
    /// `wocar-ppo` (the paper) or `ppo`.
    pub algo: String,
    pub steps: usize,
    pub num_steps: usize,
    pub num_minibatches: usize,
    pub update_epochs: usize,
}

impl Default for PretrainConfig {
    fn default() -> Self {
        Self {
            algo: "wocar-ppo".into(),
            steps: 1_000_000,
            num_steps: 2048,
            num_minibatches: 32,
            update_epochs: 10,
        }
    }
}

impl PretrainConfig {
    /// The full backbone config for `env_id` and `seed`.
    pub fn wocar(&self, env_id: &str, seed: u64) -> WocarConfig {
        let mut w = WocarConfig::for_env(env_id);
        w.ppo.total_steps = self.steps;
        w.ppo.num_steps = self.num_steps;
        w.ppo.num_minibatches = self.num_minibatches;
        w.ppo.update_epochs = self.update_epochs;
        w.ppo.seed = seed;
        w
    }
    /// Trains π_0; reports `pretrain/final_train_return` (mean of the last logged episodes).
    pub fn run(&self, env_id: &str, seed: u64, progress: Progress) -> Result<(PpoPolicy, Report)> {
        let w = self.wocar(env_id, seed);
        let total = w.ppo.total_steps.max(1) as f64;
        let mut last = f64::NAN;
        let mut cb = |r: &ppo::PpoLogRow| {
            if let Some(x) = r.episodic_return {
                last = x;
            }
            progress("pretrain", r.global_step as f64 / total);
        };
        let (policy, _) = match self.algo.as_str() {
            "wocar-ppo" => wocar_ppo::train(env_id, &Kwargs::new(), &w, &mut cb)?,
            "ppo" => ppo::train(env_id, &Kwargs::new(), &w.ppo, &mut cb)?,
            other => {
                return Err(ZooError::Config(format!(
                    "[pretrain] algo `{other}`: expected wocar-ppo or ppo"
                )));
            }
        };
        let mut rep = Report::new();
        rep.insert("pretrain/final_train_return".into(), last);
        Ok((policy, rep))
    }
}
