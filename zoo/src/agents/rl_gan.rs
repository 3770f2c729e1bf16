//! The RL-GAN baseline (paper §4.1, B.3): a plain-PPO π_0 reused through a pix2pix translation per
//! stage, π_{n+1} = π_n ∘ g_n. The learning is [`serl_algos::baselines::rl_gan`]; this agent holds
//! the policy.
use super::pretrain::PretrainConfig;
use crate::agent::{Agent, Progress, Report, StageInfo, vector};
use crate::config::section;
use crate::error::{Result, ZooError};
use serl_algos::baselines::rl_gan::{RlGanConfig, RlGanPolicy};
use serl_envs::{Action, Obs};
use serl_evolutions::Dataset;
use std::path::Path;
use toml::Table;

pub struct RlGanAgent {
    pretrain: PretrainConfig,
    cfg: RlGanConfig,
    policy: Option<RlGanPolicy>,
}

pub fn make(config: &Table, env_id: &str) -> Result<Box<dyn Agent>> {
    super::lapse::max_action(env_id)?;
    let cfg: RlGanConfig = section(config, "rl_gan")?;
    serl_algos::options::Options::validate(&cfg)
        .map_err(|e| ZooError::Config(format!("[rl_gan] {e}")))?;
    Ok(Box::new(RlGanAgent {
        pretrain: section(config, "pretrain")?,
        cfg,
        policy: None,
    }))
}

impl RlGanAgent {
    fn policy(&self) -> Result<&RlGanPolicy> {
        self.policy
            .as_ref()
            .ok_or_else(|| ZooError::Config("rl-gan: no π_0 yet (pretrain or load first)".into()))
    }
}

impl Agent for RlGanAgent {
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
        self.policy = Some(RlGanPolicy::new(pi0));
        Ok(rep)
    }
    fn save_pretrained(&self, dir: &Path) -> Result<()> {
        Ok(self.policy()?.pi0.save(dir)?)
    }
    fn load_pretrained(&mut self, dir: &Path, env_id: &str) -> Result<()> {
        self.policy = Some(RlGanPolicy::new(super::pretrain::load_pi0(dir, env_id)?));
        Ok(())
    }
    fn act(&self, obs: &Obs) -> Result<Action> {
        let a = self.policy()?.act(vector(obs, "rl-gan")?)?;
        Ok(Action::Continuous(a))
    }
    fn adapt(&mut self, data: &Dataset, info: &StageInfo, progress: Progress) -> Result<Report> {
        let cfg = self.cfg.clone();
        let p = self
            .policy
            .as_mut()
            .ok_or_else(|| ZooError::Config("rl-gan: adapt before pretrain".into()))?;
        Ok(p.adapt(data, &cfg, info.seed, progress)?)
    }
    fn save(&self, dir: &Path) -> Result<()> {
        Ok(self.policy()?.save(dir)?)
    }
    fn load(&mut self, dir: &Path) -> Result<()> {
        self.policy = Some(RlGanPolicy::load(dir)?);
        Ok(())
    }
}
