//! The zoo: one object-safe [`Agent`] trait every SERL method implements, a [`Zoo`] registry of
//! algorithms by name with TOML configs (defaults per algorithm and preset, `--config` files,
//! `--set key=value` overrides), and the SERL protocol runner ([`protocol`], paper §4.2, C.4,
//! Alg. 3) with its π_0 cache and resumable run folders.
//!
//! Every method is a [`Method`] declaration: its typed config sections (the schema `--config` and
//! `--set` are checked against before any work), ablation switches, per-stage report columns and
//! charts; the runner, the command line and the plots obey the declaration and know no method by
//! name. Third-party crates add methods without editing this crate: implement [`Agent`], then
//! [`Zoo::register`] a [`Method`] before handing the zoo to `serl_bench::cli::main_with`.
pub mod agent;
pub mod agents;
pub mod config;
pub mod error;
pub mod method;
pub mod protocol;
pub mod registry;
pub mod report;

pub use agent::{Agent, Report, StageInfo};
pub use error::{Result, ZooError};
pub use method::{Ablation, Method, Section, StageChart, StageColumn, Variant};
pub use registry::Zoo;
