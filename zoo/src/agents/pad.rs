//! The PAD baseline (paper §4.1, B.3, Eq. 31): π_0 = (π_e, π_a, π_s) by PPO + an inverse-dynamics
//! loss, then per stage the encoder alone trained on that loss over D_n. The learning is
//! [`serl_algos::baselines::pad`]; this agent holds the policy.
use super::pretrain::PretrainConfig;
use crate::agent::{Agent, Progress, Report, StageInfo, vector};
use crate::config::section;
use crate::error::{Result, ZooError};
use serl_algos::baselines::pad::{self, PadConfig, PadPolicy};
use serl_envs::{Action, Obs};
use serl_evolutions::Dataset;
use std::path::Path;
use toml::Table;

pub struct PadAgent {
    pretrain: PretrainConfig,
    cfg: PadConfig,
    policy: Option<PadPolicy>,
}

pub fn make(config: &Table, env_id: &str) -> Result<Box<dyn Agent>> {
    super::lapse::max_action(env_id)?;
    let cfg: PadConfig = section(config, "pad")?;
    serl_algos::options::Options::validate(&cfg)
        .map_err(|e| ZooError::Config(format!("[pad] {e}")))?;
    let pretrain: PretrainConfig = section(config, "pretrain")?;
    if pretrain.algo != "ppo" {
        return Err(ZooError::Config(format!(
            "pad trains π_0 by PPO + its self-supervised loss: [pretrain] algo must be \"ppo\", got \"{}\"",
            pretrain.algo
        )));
    }
    Ok(Box::new(PadAgent {
        pretrain,
        cfg,
        policy: None,
    }))
}

impl PadAgent {
    fn policy(&self) -> Result<&PadPolicy> {
        self.policy
            .as_ref()
            .ok_or_else(|| ZooError::Config("pad: no π_0 yet (pretrain or load first)".into()))
    }
}

impl Agent for PadAgent {
    /// π_0 depends on `[pretrain]` and on π_s's settings in M_0.
    fn pretrain_key(&self) -> String {
        let c = &self.cfg;
        serde_json::json!({
            "pretrain": self.pretrain,
            "pad": {"ss_weight": c.ss_weight, "ss_hidden": c.ss_hidden, "ss_learning_rate": c.ss_learning_rate},
        })
        .to_string()
    }
    fn pretrain(
        &mut self,
        env_id: &str,
        seed: u64,
        _log_dir: &Path,
        progress: Progress,
    ) -> Result<Report> {
        let (p, rep) = pad::pretrain(env_id, seed, &self.pretrain, &self.cfg, progress)?;
        self.policy = Some(p);
        Ok(rep)
    }
    fn save_pretrained(&self, dir: &Path) -> Result<()> {
        Ok(self.policy()?.save(dir)?)
    }
    fn load_pretrained(&mut self, dir: &Path, env_id: &str) -> Result<()> {
        let p = PadPolicy::load(dir)?;
        let want = serl_envs::make(env_id)?.observation_space().flat_dim();
        if p.obs_dim() != want {
            return Err(ZooError::Config(format!(
                "the cached PAD π_0 in {} acts on {} values, {env_id} gives {want}",
                dir.display(),
                p.obs_dim()
            )));
        }
        self.policy = Some(p);
        Ok(())
    }
    fn act(&self, obs: &Obs) -> Result<Action> {
        let a = self.policy()?.act(vector(obs, "pad")?)?;
        Ok(Action::Continuous(a))
    }
    fn adapt(&mut self, data: &Dataset, info: &StageInfo, progress: Progress) -> Result<Report> {
        let cfg = self.cfg.clone();
        let p = self
            .policy
            .as_mut()
            .ok_or_else(|| ZooError::Config("pad: adapt before pretrain".into()))?;
        Ok(p.adapt(data, &cfg, info.seed, progress)?)
    }
    fn save(&self, dir: &Path) -> Result<()> {
        Ok(self.policy()?.save(dir)?)
    }
    fn load(&mut self, dir: &Path) -> Result<()> {
        self.policy = Some(PadPolicy::load(dir)?);
        Ok(())
    }
}
