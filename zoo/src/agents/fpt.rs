//! The FPT baseline (paper §4.1, B.3): per stage a pix2pix translation S_{n+1} → S_n, then the
//! current policy's actions on translated observations cloned into π_{n+1} on S_{n+1}. The learning
//! is [`serl_algos::baselines::fpt`]; this agent holds the policy.
use super::pretrain::PretrainConfig;
use crate::agent::{Agent, Progress, Report, StageInfo, vector};
use crate::config::section;
use crate::error::{Result, ZooError};
use serl_algos::baselines::fpt::{FptConfig, FptPolicy};
use serl_envs::{Action, Obs};
use serl_evolutions::Dataset;
use std::path::Path;
use toml::Table;

pub struct FptAgent {
    pretrain: PretrainConfig,
    cfg: FptConfig,
    policy: Option<FptPolicy>,
    max_action: f32,
}

pub fn make(config: &Table, env_id: &str) -> Result<Box<dyn Agent>> {
    let cfg: FptConfig = section(config, "fpt")?;
    serl_algos::options::Options::validate(&cfg)
        .map_err(|e| ZooError::Config(format!("[fpt] {e}")))?;
    Ok(Box::new(FptAgent {
        pretrain: section(config, "pretrain")?,
        cfg,
        policy: None,
        max_action: super::lapse::max_action(env_id)?,
    }))
}

impl FptAgent {
    fn policy(&self) -> Result<&FptPolicy> {
        self.policy
            .as_ref()
            .ok_or_else(|| ZooError::Config("fpt: no π_0 yet (pretrain or load first)".into()))
    }
}

impl Agent for FptAgent {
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
        self.policy = Some(FptPolicy::new(pi0, self.max_action));
        Ok(rep)
    }
    fn save_pretrained(&self, dir: &Path) -> Result<()> {
        Ok(self.policy()?.pi0.save(dir)?)
    }
    fn load_pretrained(&mut self, dir: &Path, env_id: &str) -> Result<()> {
        let pi0 = super::pretrain::load_pi0(dir, env_id)?;
        self.policy = Some(FptPolicy::new(pi0, self.max_action));
        Ok(())
    }
    fn act(&self, obs: &Obs) -> Result<Action> {
        let a = self.policy()?.act(vector(obs, "fpt")?)?;
        Ok(Action::Continuous(a))
    }
    fn adapt(&mut self, data: &Dataset, info: &StageInfo, progress: Progress) -> Result<Report> {
        let cfg = self.cfg.clone();
        let p = self
            .policy
            .as_mut()
            .ok_or_else(|| ZooError::Config("fpt: adapt before pretrain".into()))?;
        Ok(p.adapt(data, &cfg, info.seed, progress)?)
    }
    fn save(&self, dir: &Path) -> Result<()> {
        Ok(self.policy()?.save(dir)?)
    }
    fn load(&mut self, dir: &Path) -> Result<()> {
        self.policy = Some(FptPolicy::load(dir)?);
        Ok(())
    }
}
