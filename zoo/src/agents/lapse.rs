//! The Lapse agent: π_0 by Wocar-PPO, then per stage [`serl_algos::lapse::adapt`] (g_n, π^off_{n+1},
//! κ_{n+1}, the ensemble and its pruning). Ablations are settings of `[lapse]`: `no_recon`,
//! `no_offline`, `fixed_kappa`; `--no-robust` is `[pretrain] algo = "ppo"`.
use super::pretrain::PretrainConfig;
use crate::agent::{Agent, Progress, Report, StageInfo, vector};
use crate::config::section;
use crate::error::{Result, ZooError};
use serl_algos::lapse::{self, LapseConfig, LapsePolicy};
use serl_envs::{Action, Obs};
use serl_evolutions::Dataset;
use std::path::Path;
use toml::Table;

pub struct LapseAgent {
    pretrain: PretrainConfig,
    cfg: LapseConfig,
    policy: Option<LapsePolicy>,
    max_action: f32,
}

/// Largest |bound| of the env's action box (1 for the MuJoCo tasks).
pub fn max_action(env_id: &str) -> Result<f32> {
    let env = serl_envs::make(env_id)?;
    match env.action_space() {
        serl_envs::Space::Box(b) => Ok(b
            .high
            .iter()
            .chain(&b.low)
            .fold(0f64, |m, v| m.max(v.abs())) as f32),
        _ => Err(ZooError::Config(format!(
            "{env_id} has discrete actions; this agent needs continuous ones"
        ))),
    }
}

pub fn make(config: &Table, env_id: &str) -> Result<Box<dyn Agent>> {
    let cfg: LapseConfig = section(config, "lapse")?;
    serl_algos::options::Options::validate(&cfg)
        .map_err(|e| ZooError::Config(format!("[lapse] {e}")))?;
    Ok(Box::new(LapseAgent {
        pretrain: section(config, "pretrain")?,
        cfg,
        policy: None,
        max_action: max_action(env_id)?,
    }))
}

impl LapseAgent {
    fn policy(&self) -> Result<&LapsePolicy> {
        self.policy
            .as_ref()
            .ok_or_else(|| ZooError::Config("lapse: no π_0 yet (pretrain or load first)".into()))
    }
}

impl Agent for LapseAgent {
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
        self.policy = Some(LapsePolicy::new(pi0, self.max_action));
        Ok(rep)
    }
    fn save_pretrained(&self, dir: &Path) -> Result<()> {
        Ok(self.policy()?.pi0.save(dir)?)
    }
    fn load_pretrained(&mut self, dir: &Path, env_id: &str) -> Result<()> {
        let pi0 = super::pretrain::load_pi0(dir, env_id)?;
        self.policy = Some(LapsePolicy::new(pi0, self.max_action));
        Ok(())
    }
    fn act(&self, obs: &Obs) -> Result<Action> {
        let a = self.policy()?.act(vector(obs, "lapse")?)?;
        Ok(Action::Continuous(a))
    }
    fn adapt(&mut self, data: &Dataset, info: &StageInfo, progress: Progress) -> Result<Report> {
        let cfg = self.cfg.clone();
        let policy = self
            .policy
            .as_mut()
            .ok_or_else(|| ZooError::Config("lapse: adapt before pretrain".into()))?;
        let ratio = if info.j0 > 0.0 {
            info.j_n / info.j0
        } else {
            1.0
        };
        Ok(lapse::adapt(
            policy, &cfg, data, info.n, ratio, info.seed, progress,
        )?)
    }
    fn variants(&self) -> Vec<&'static str> {
        let mut v = Vec::new();
        if !self.cfg.no_recon {
            v.push("recon");
        }
        if !self.cfg.no_offline {
            v.push("offline");
        }
        v
    }
    fn act_variant(&self, variant: &str, obs: &Obs) -> Result<Action> {
        let (p, v) = (self.policy()?, vector(obs, "lapse")?);
        let a = match variant {
            "recon" => p.act_recon(v)?,
            "offline" => p.act_offline(v)?,
            other => return Err(ZooError::Config(format!("lapse has no variant `{other}`"))),
        };
        Ok(Action::Continuous(a))
    }
    fn save(&self, dir: &Path) -> Result<()> {
        Ok(self.policy()?.save(dir)?)
    }
    fn load(&mut self, dir: &Path) -> Result<()> {
        self.policy = Some(LapsePolicy::load(dir)?);
        Ok(())
    }
}
