//! The FPT baseline (paper §4.1, B.3): per stage a pix2pix translation S_{n+1} → S_n, then the
//! current policy's actions on translated observations cloned into π_{n+1} on S_{n+1}. The learning
//! is [`serl_algos::baselines::fpt`]; the agent is [`super::reuse::ReuseAgent`].
use super::reuse::ReusePolicy;
use crate::agent::{Progress, Report};
use serl_algos::Result;
use serl_algos::backbones::ppo::PpoPolicy;
use serl_algos::baselines::fpt::{FptConfig, FptPolicy};
use serl_evolutions::Dataset;
use std::path::Path;

impl ReusePolicy for FptPolicy {
    type Config = FptConfig;
    const NAME: &'static str = "fpt";
    const SECTION: &'static str = "fpt";
    fn new(pi0: PpoPolicy, max_action: f32) -> Self {
        FptPolicy::new(pi0, max_action)
    }
    fn pi0(&self) -> &PpoPolicy {
        &self.pi0
    }
    fn act(&self, obs: &[f64]) -> Result<Vec<f32>> {
        FptPolicy::act(self, obs)
    }
    fn adapt(&mut self, data: &Dataset, cfg: &FptConfig, seed: u64, p: Progress) -> Result<Report> {
        FptPolicy::adapt(self, data, cfg, seed, p)
    }
    fn save(&self, dir: &Path) -> Result<()> {
        FptPolicy::save(self, dir)
    }
    fn load(dir: &Path) -> Result<Self> {
        FptPolicy::load(dir)
    }
}
