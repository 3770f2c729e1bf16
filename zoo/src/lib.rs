//! The zoo: one object-safe [`Agent`] trait every SERL method implements, a [`Zoo`] registry of
//! algorithms by name with TOML configs (defaults per algorithm and preset, `--config` files,
//! `--set key=value` overrides), and the SERL protocol runner ([`protocol`], paper §4.2, C.4,
//! Alg. 3) with its π_0 cache and resumable run folders.
//!
//! Third-party crates add algorithms without editing this crate: implement [`Agent`], then call
//! [`Zoo::register`] on a zoo before handing it to the command line (`serl_bench::cli::run_with`).
pub mod agent;
pub mod agents;
pub mod config;
pub mod error;
pub mod protocol;
pub mod registry;

pub use agent::{Agent, Report, StageInfo};
pub use error::{Result, ZooError};
pub use registry::{AlgoEntry, Zoo};
