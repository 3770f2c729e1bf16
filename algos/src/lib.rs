//! Networks (burn), learning backbones (PPO, Wocar-PPO, TD3+BC, DQN, ...), Lapse and the baselines.
//!
//! So far: [`nn`] — the MLP builder, interval bound propagation and versioned checkpoints. The
//! backbones and Lapse follow in the backbones and Lapse issues.
pub mod backbones;
pub mod error;
pub mod lapse;
pub mod nn;
pub mod options;

pub use error::{AlgoError, Result};

pub use serl_evolutions as evolutions;
