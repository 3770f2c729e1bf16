//! Networks (burn), learning backbones (PPO, Wocar-PPO, TD3+BC, DQN, ...), Lapse and the baselines.
//!
//! [`nn`] — the MLP builder, interval bound propagation and versioned checkpoints; [`backbones`] —
//! PPO with its hooks, Wocar-PPO, TD3+BC and training checkpoints; [`pi0`] — π_0 training, shared
//! by `serl-bench train` and the protocol; [`lapse`] — Lapse; [`offline_baseline`] — the Offline
//! baseline's learning; [`baselines`] — RL-GAN and FPT.
pub mod backbones;
pub mod baselines;
pub mod error;
pub mod lapse;
pub mod nn;
pub mod offline_baseline;
pub mod options;
pub mod pi0;

pub use error::{AlgoError, Result};

pub use serl_evolutions as evolutions;
