//! Networks (burn), learning backbones (PPO, Wocar-PPO, TD3+BC, DQN, ...), Lapse and the baselines.
//!
//! Laid out now so that the layering is visible; filled by the backbones issue and the Lapse issue.
pub use serl_evolutions as evolutions;
