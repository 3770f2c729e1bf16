//! The Offline baseline (paper B.3): π_0 as Lapse's; at every stage, TD3+BC (α = 2.5, no
//! smoothing) trained on D_n's transitions in S_{n+1} alone becomes π_{n+1}. The learning is
//! [`serl_algos::offline_baseline`]; this agent holds the policies.
use super::lapse::max_action;
use super::pretrain::PretrainConfig;
use crate::agent::{Agent, Progress, Report, StageInfo, vector};
use crate::config::section;
use crate::error::{Result, ZooError};
use serl_algos::backbones::ppo::PpoPolicy;
use serl_algos::backbones::td3_bc::{Td3BcConfig, Td3BcPolicy};
use serl_algos::offline_baseline;
use serl_envs::{Action, Obs};
use serl_evolutions::Dataset;
use std::path::Path;
use toml::Table;

pub struct OfflineAgent {
    pretrain: PretrainConfig,
    td3: Td3BcConfig,
    pi0: Option<PpoPolicy>,
    current: Option<Td3BcPolicy>,
    max_action: f32,
}

pub fn make(config: &Table, env_id: &str) -> Result<Box<dyn Agent>> {
    let td3: Td3BcConfig = section(config, "offline")?;
    serl_algos::options::Options::validate(&td3)
        .map_err(|e| ZooError::Config(format!("[offline] {e}")))?;
    Ok(Box::new(OfflineAgent {
        pretrain: section(config, "pretrain")?,
        td3,
        pi0: None,
        current: None,
        max_action: max_action(env_id)?,
    }))
}

impl Agent for OfflineAgent {
    fn pretrain_key(&self) -> String {
        serde_json::to_string(&self.pretrain).expect("json")
    }
    fn pretrain(
        &mut self,
        env_id: &str,
        seed: u64,
        log_dir: &Path,
        progress: Progress,
    ) -> Result<Report> {
        let (pi0, rep) = self.pretrain.run(env_id, seed, log_dir, progress)?;
        self.pi0 = Some(pi0);
        Ok(rep)
    }
    fn save_pretrained(&self, dir: &Path) -> Result<()> {
        let p = self
            .pi0
            .as_ref()
            .ok_or_else(|| ZooError::Config("offline: no π_0".into()))?;
        Ok(p.save(dir)?)
    }
    fn load_pretrained(&mut self, dir: &Path, env_id: &str) -> Result<()> {
        self.pi0 = Some(super::pretrain::load_pi0(dir, env_id)?);
        Ok(())
    }
    fn act(&self, obs: &Obs) -> Result<Action> {
        td3_or_pi0_act(self.current.as_ref(), self.pi0.as_ref(), obs, "offline")
    }
    fn adapt(&mut self, data: &Dataset, info: &StageInfo, progress: Progress) -> Result<Report> {
        let (p, rep) =
            offline_baseline::adapt(data, self.max_action, &self.td3, info.seed, progress)?;
        self.current = Some(p);
        Ok(rep)
    }
    fn save(&self, dir: &Path) -> Result<()> {
        match &self.current {
            Some(p) => Ok(p.save(&dir.join("offline"))?),
            None => self.save_pretrained(&dir.join("pi0")),
        }
    }
    fn load(&mut self, dir: &Path) -> Result<()> {
        self.current = Some(Td3BcPolicy::load_saved(&dir.join("offline"))?);
        Ok(())
    }
}

/// The action of an agent whose π_n is a TD3+BC policy once a stage is adapted and π_0's mean
/// before (Offline, CUP); `who` names the agent in errors.
pub(super) fn td3_or_pi0_act(
    current: Option<&Td3BcPolicy>,
    pi0: Option<&PpoPolicy>,
    obs: &Obs,
    who: &str,
) -> Result<Action> {
    let v = vector(obs, who)?;
    match (current, pi0) {
        (Some(p), _) => Ok(Action::Continuous(p.act(v))),
        (None, Some(p)) => Ok(Action::Continuous(p.mean(v))),
        _ => Err(ZooError::Config(format!("{who}: no policy yet"))),
    }
}
