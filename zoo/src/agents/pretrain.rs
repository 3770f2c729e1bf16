//! π_0 for the vector tasks: Wocar-PPO (Lapse Eq. 5, C.1) or plain PPO, trained online in M_0.
//! The `[pretrain]` section and its training live in `algos` ([`serl_algos::pi0`]); this file
//! re-exports the config and loads a saved π_0.
use crate::error::Result;
use serl_algos::backbones::ppo::PpoPolicy;
pub use serl_algos::pi0::PretrainConfig;
use std::path::Path;

/// Loads a π_0 saved for `env_id` (its observation and action sizes checked).
pub fn load_pi0(dir: &Path, env_id: &str) -> Result<PpoPolicy> {
    let env = serl_envs::make(env_id)?;
    Ok(PpoPolicy::load(
        dir,
        env.observation_space().flat_dim(),
        env.action_space().flat_dim(),
    )?)
}
