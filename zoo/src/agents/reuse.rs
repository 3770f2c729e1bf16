//! The agent of the baselines that reuse a PPO-trained π_0 (`[pretrain]`, cached like Lapse's) and
//! carry one policy object of their own from stage to stage (RL-GAN, FPT): [`ReuseAgent`] does the
//! protocol's part — π_0, acting, saving — once; each method supplies its policy type through
//! [`ReusePolicy`].
use super::pretrain::PretrainConfig;
use crate::agent::{Agent, Progress, Report, StageInfo, vector};
use crate::config::section;
use crate::error::{Result, ZooError};
use serl_algos::backbones::ppo::PpoPolicy;
use serl_algos::options::Options;
use serl_envs::{Action, Obs};
use serl_evolutions::Dataset;
use std::path::Path;
use toml::Table;

/// A method's policy as [`ReuseAgent`] drives it (the method's `algos` type).
pub trait ReusePolicy: Sized + 'static {
    /// The method's config section.
    type Config: Options + Clone + 'static;
    /// The method's name, in messages, and its config section's name.
    const NAME: &'static str;
    const SECTION: &'static str;
    fn new(pi0: PpoPolicy, max_action: f32) -> Self;
    fn pi0(&self) -> &PpoPolicy;
    fn act(&self, obs: &[f64]) -> serl_algos::Result<Vec<f32>>;
    fn adapt(
        &mut self,
        data: &Dataset,
        cfg: &Self::Config,
        seed: u64,
        progress: Progress,
    ) -> serl_algos::Result<Report>;
    fn save(&self, dir: &Path) -> serl_algos::Result<()>;
    fn load(dir: &Path) -> serl_algos::Result<Self>;
}

pub struct ReuseAgent<P: ReusePolicy> {
    pretrain: PretrainConfig,
    cfg: P::Config,
    policy: Option<P>,
    max_action: f32,
}

/// The agent of `P` from a resolved config (its section checked first).
pub fn make<P: ReusePolicy>(config: &Table, env_id: &str) -> Result<Box<dyn Agent>> {
    let cfg: P::Config = section(config, P::SECTION)?;
    cfg.validate()
        .map_err(|e| ZooError::Config(format!("[{}] {e}", P::SECTION)))?;
    Ok(Box::new(ReuseAgent::<P> {
        pretrain: section(config, "pretrain")?,
        cfg,
        policy: None,
        max_action: super::lapse::max_action(env_id)?,
    }))
}

impl<P: ReusePolicy> ReuseAgent<P> {
    fn policy(&self) -> Result<&P> {
        self.policy.as_ref().ok_or_else(|| {
            ZooError::Config(format!("{}: no π_0 yet (pretrain or load first)", P::NAME))
        })
    }
}

impl<P: ReusePolicy> Agent for ReuseAgent<P> {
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
        self.policy = Some(P::new(pi0, self.max_action));
        Ok(rep)
    }
    fn save_pretrained(&self, dir: &Path) -> Result<()> {
        Ok(self.policy()?.pi0().save(dir)?)
    }
    fn load_pretrained(&mut self, dir: &Path, env_id: &str) -> Result<()> {
        let pi0 = super::pretrain::load_pi0(dir, env_id)?;
        self.policy = Some(P::new(pi0, self.max_action));
        Ok(())
    }
    fn act(&self, obs: &Obs) -> Result<Action> {
        let a = self.policy()?.act(vector(obs, P::NAME)?)?;
        Ok(Action::Continuous(a))
    }
    fn adapt(&mut self, data: &Dataset, info: &StageInfo, progress: Progress) -> Result<Report> {
        let cfg = self.cfg.clone();
        let p = self
            .policy
            .as_mut()
            .ok_or_else(|| ZooError::Config(format!("{}: adapt before pretrain", P::NAME)))?;
        Ok(p.adapt(data, &cfg, info.seed, progress)?)
    }
    fn save(&self, dir: &Path) -> Result<()> {
        Ok(self.policy()?.save(dir)?)
    }
    fn load(&mut self, dir: &Path) -> Result<()> {
        self.policy = Some(P::load(dir)?);
        Ok(())
    }
}
