//! Learning backbones, one file each, readable top to bottom (CleanRL's style).
//!
//! - [`ppo`]: PPO for continuous actions (Schulman et al. 2017), CleanRL/Wocar settings.
pub mod ppo;
