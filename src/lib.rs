//! serl-bench: a benchmark for state-evolvable reinforcement learning (SERL).
//!
//! The workspace crates, from the bottom up:
//! - [`envs`]: Gymnasium-style environments (the MuJoCo v5 tasks at parity, wrappers, vector env);
//! - [`evolutions`]: state-evolution operators and schedules;
//! - [`algos`]: networks, backbones, Lapse and the baselines;
//! - [`zoo`]: the algorithm registry and the SERL protocol runner.
//!
//! This package adds the `serl-bench` binary ([`cli`]) and PNG plots ([`plot`]).
pub mod cli;
pub mod plot;

pub use serl_algos as algos;
pub use serl_envs as envs;
pub use serl_evolutions as evolutions;
pub use serl_zoo as zoo;
