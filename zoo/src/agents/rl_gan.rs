//! The RL-GAN baseline (paper §4.1, B.3): a plain-PPO π_0 reused through a pix2pix translation per
//! stage, π_{n+1} = π_n ∘ g_n. The learning is [`serl_algos::baselines::rl_gan`]; the agent is
//! [`super::reuse::ReuseAgent`].
use super::reuse::ReusePolicy;
use crate::agent::{Progress, Report};
use serl_algos::Result;
use serl_algos::backbones::ppo::PpoPolicy;
use serl_algos::baselines::rl_gan::{RlGanConfig, RlGanPolicy};
use serl_evolutions::Dataset;
use std::path::Path;

impl ReusePolicy for RlGanPolicy {
    type Config = RlGanConfig;
    const NAME: &'static str = "rl-gan";
    const SECTION: &'static str = "rl_gan";
    fn new(pi0: PpoPolicy, _max_action: f32) -> Self {
        RlGanPolicy::new(pi0)
    }
    fn pi0(&self) -> &PpoPolicy {
        &self.pi0
    }
    fn act(&self, obs: &[f64]) -> Result<Vec<f32>> {
        RlGanPolicy::act(self, obs)
    }
    fn adapt(
        &mut self,
        data: &Dataset,
        cfg: &RlGanConfig,
        seed: u64,
        p: Progress,
    ) -> Result<Report> {
        RlGanPolicy::adapt(self, data, cfg, seed, p)
    }
    fn save(&self, dir: &Path) -> Result<()> {
        RlGanPolicy::save(self, dir)
    }
    fn load(dir: &Path) -> Result<Self> {
        RlGanPolicy::load(dir)
    }
}
