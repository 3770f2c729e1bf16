//! Learning backbones, one file each, readable top to bottom (CleanRL's style).
//!
//! - [`ppo`]: PPO for continuous actions (Schulman et al. 2017), CleanRL/Wocar settings;
//! - [`td3_bc`]: TD3+BC for offline learning (Fujimoto & Gu 2021).
pub mod ppo;
pub mod td3_bc;
