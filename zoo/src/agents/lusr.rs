//! The LUSR baseline (paper §4.1, B.3): per stage a cycle-consistent VAE over D_n's paired
//! observations and TD3+BC on the new stage's domain-general content codes. The learning is
//! [`serl_algos::baselines::lusr`]; the agent is [`super::reuse::ReuseAgent`].
use super::reuse::ReusePolicy;
use crate::agent::{Progress, Report};
use serl_algos::Result;
use serl_algos::backbones::ppo::PpoPolicy;
use serl_algos::baselines::lusr::{LusrConfig, LusrPolicy};
use serl_evolutions::Dataset;
use std::path::Path;

impl ReusePolicy for LusrPolicy {
    type Config = LusrConfig;
    const NAME: &'static str = "lusr";
    const SECTION: &'static str = "lusr";
    fn new(pi0: PpoPolicy, max_action: f32) -> Self {
        LusrPolicy::new(pi0, max_action)
    }
    fn pi0(&self) -> &PpoPolicy {
        &self.pi0
    }
    fn act(&self, obs: &[f64]) -> Result<Vec<f32>> {
        LusrPolicy::act(self, obs)
    }
    fn adapt(
        &mut self,
        data: &Dataset,
        cfg: &LusrConfig,
        seed: u64,
        p: Progress,
    ) -> Result<Report> {
        LusrPolicy::adapt(self, data, cfg, seed, p)
    }
    fn save(&self, dir: &Path) -> Result<()> {
        LusrPolicy::save(self, dir)
    }
    fn load(dir: &Path) -> Result<Self> {
        LusrPolicy::load(dir)
    }
}
