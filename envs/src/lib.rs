//! Gymnasium-style environments for serl-bench.
//!
//! - [`Env`]: `reset(seed) -> (obs, info)`, `step(action) -> Step { obs, reward, terminated, truncated, info }`,
//!   spaces ([`Space::Box`], [`Space::Discrete`]), and a **sensor panel** of named feature groups
//!   that state evolutions remove and add;
//! - [`make`] / [`make_with`]: the registry of versioned ids (`Hopper-v5`, `HalfCheetah-v5`,
//!   `Walker2d-v5`, `Ant-v5`) with aliases and keyword overrides;
//! - [`wrappers`]: `TimeLimit`, `RecordEpisodeStatistics`, `NormalizeObservation`, `ClipAction`,
//!   `TransformObservation`; [`vector`]: N copies stepped together with autoreset, on one or two cores;
//! - [`mujoco`]: the four MuJoCo tasks at Gymnasium 1.4.0 v5 parity (MuJoCo 3.17.0);
//! - [`arcade`]: native arcade games with Atari-like 210 × 160 frames (`PongNative-v0`, `FreewayNative-v0`, `BankHeistNative-v0`,
//!   `RoadRunnerNative-v0`);
//! - [`trace`]: replay a state and a list of actions (what `serl-bench env trace` and the parity tests run).
//!
//! ```no_run
//! use serl_envs::{make, Env};
//! let mut env = make("hopper")?;
//! let (obs, _info) = env.reset(Some(0))?;
//! let mut rng = rand::rng();
//! let step = env.step(&env.action_space().sample_action(&mut rng))?;
//! println!("{} -> reward {}", obs.as_vector().unwrap().len(), step.reward);
//! # Ok::<(), serl_envs::EnvError>(())
//! ```
pub mod arcade;
pub mod checker;
pub mod core;
pub mod error;
pub mod kwargs;
pub mod mujoco;
pub mod registry;
pub mod spaces;
pub mod trace;
pub mod vector;
pub mod wrappers;

pub use crate::core::{
    Action, Env, Image, Info, Obs, PhysicsState, SensorGroup, Step, sensor_index,
};
pub use error::{EnvError, Result};
pub use kwargs::{KwValue, Kwargs, parse_kwargs};
pub use registry::{EnvSpec, keywords, make, make_with, registry, spec};
pub use spaces::{BoxSpace, DType, Discrete, Space};
