//! The environment registry: versioned ids, short aliases and keyword overrides
//! (Gymnasium's `gym.make(id, **kwargs)` / `gym.registry`).
use crate::core::Env;
use crate::error::{EnvError, Result, closest};
use crate::kwargs::{KwReader, Kwargs};
use crate::mujoco::{
    MujocoEnv, Task, ant_v5::AntV5, half_cheetah_v5::HalfCheetahV5, hopper_v5::HopperV5,
    walker2d_v5::Walker2dV5,
};
use crate::wrappers::TimeLimit;

/// A registered environment.
pub struct EnvSpec {
    /// Versioned id, e.g. `Hopper-v5`.
    pub id: &'static str,
    /// Short names that resolve to `id` (case-insensitive).
    pub aliases: &'static [&'static str],
    /// `TimeLimit` added by `make` (`max_episode_steps` keyword overrides it; 0 disables it).
    pub max_episode_steps: usize,
    pub description: &'static str,
    make: fn(&mut KwReader) -> Result<Box<dyn Env>>,
}

fn mujoco<T: Task>(kw: &mut KwReader) -> Result<Box<dyn Env>> {
    Ok(Box::new(MujocoEnv::<T>::from_kwargs(kw)?))
}

static REGISTRY: &[EnvSpec] = &[
    EnvSpec {
        id: "Hopper-v5",
        aliases: &["hopper"],
        max_episode_steps: 1000,
        description: "one-legged hopper, 11-dim observation, 3 actuators (Gymnasium 1.4.0 Hopper-v5)",
        make: mujoco::<HopperV5>,
    },
    EnvSpec {
        id: "HalfCheetah-v5",
        aliases: &["halfcheetah", "half_cheetah", "cheetah"],
        max_episode_steps: 1000,
        description: "planar cheetah, 17-dim observation, 6 actuators, never terminates (Gymnasium 1.4.0 HalfCheetah-v5)",
        make: mujoco::<HalfCheetahV5>,
    },
    EnvSpec {
        id: "Walker2d-v5",
        aliases: &["walker2d", "walker"],
        max_episode_steps: 1000,
        description: "planar biped, 17-dim observation, 6 actuators (Gymnasium 1.4.0 Walker2d-v5)",
        make: mujoco::<Walker2dV5>,
    },
    EnvSpec {
        id: "Ant-v5",
        aliases: &["ant"],
        max_episode_steps: 1000,
        description: "quadruped, 105-dim observation with contact forces, 8 actuators (Gymnasium 1.4.0 Ant-v5)",
        make: mujoco::<AntV5>,
    },
    EnvSpec {
        id: "PongNative-v0",
        aliases: &["pong"],
        max_episode_steps: 108_000,
        description: "Atari 2600 Pong's mechanics in Rust, 210×160 RGB frames, one frame per step, 6 actions (docs/games/pong.md)",
        make: |kw| {
            Ok(Box::new(
                crate::arcade::Arcade::<crate::arcade::Pong>::from_kwargs(kw)?,
            ))
        },
    },
    EnvSpec {
        id: "FreewayNative-v0",
        aliases: &["freeway"],
        max_episode_steps: 108_000,
        description: "Atari 2600 Freeway's mechanics in Rust, 210×160 RGB frames, one frame per step, 3 actions, 8,160-frame game (docs/games/freeway.md)",
        make: |kw| {
            Ok(Box::new(
                crate::arcade::Arcade::<crate::arcade::Freeway>::from_kwargs(kw)?,
            ))
        },
    },
    EnvSpec {
        id: "RoadRunnerNative-v0",
        aliases: &["roadrunner", "road_runner"],
        max_episode_steps: 108_000,
        description: "Atari 2600 Road Runner's mechanics in Rust, 210×160 RGB frames, one frame per step, 18 actions, 3 lives (docs/games/roadrunner.md)",
        make: |kw| {
            Ok(Box::new(
                crate::arcade::Arcade::<crate::arcade::RoadRunner>::from_kwargs(kw)?,
            ))
        },
    },
    EnvSpec {
        id: "BankHeistNative-v0",
        aliases: &["bankheist", "bank_heist"],
        max_episode_steps: 108_000,
        description: "Atari 2600 Bank Heist's mechanics in Rust, 210×160 RGB frames, one frame per step, 18 actions, 4 lives (docs/games/bankheist.md)",
        make: |kw| {
            Ok(Box::new(
                crate::arcade::Arcade::<crate::arcade::BankHeist>::from_kwargs(kw)?,
            ))
        },
    },
];

/// Every registered environment.
pub fn registry() -> &'static [EnvSpec] {
    REGISTRY
}

/// The spec for an id or alias, or an error listing the known ids with the closest match.
pub fn spec(id: &str) -> Result<&'static EnvSpec> {
    let lower = id.to_ascii_lowercase();
    REGISTRY
        .iter()
        .find(|s| {
            s.id == id || s.id.to_ascii_lowercase() == lower || s.aliases.contains(&lower.as_str())
        })
        .ok_or_else(|| {
            let names = REGISTRY
                .iter()
                .flat_map(|s| std::iter::once(s.id).chain(s.aliases.iter().copied()));
            let suggestion =
                closest(id, names).map(|n| spec(&n).map(|s| s.id.to_string()).unwrap_or(n));
            EnvError::UnknownId {
                id: id.to_string(),
                suggestion,
                known: REGISTRY.iter().map(|s| s.id.to_string()).collect(),
            }
        })
}

/// `gym.make(id)`: the environment wrapped in `TimeLimit(max_episode_steps)`.
pub fn make(id: &str) -> Result<Box<dyn Env>> {
    make_with(id, &Kwargs::new())
}

/// `gym.make(id, **kwargs)`. Besides the task's own keywords, `max_episode_steps` sets the time
/// limit (0 = none). Unknown keywords are rejected with the closest known one.
pub fn make_with(id: &str, kwargs: &Kwargs) -> Result<Box<dyn Env>> {
    let spec = spec(id)?;
    let mut kw = KwReader::new(spec.id, kwargs);
    let limit = kw.usize("max_episode_steps", spec.max_episode_steps)?;
    let env = (spec.make)(&mut kw)?;
    kw.finish()?;
    Ok(if limit > 0 {
        Box::new(TimeLimit::new(env, limit))
    } else {
        env
    })
}

/// The keywords `id` accepts, with their defaults (for `serl-bench env info`).
pub fn keywords(id: &str) -> Result<Vec<(&'static str, String)>> {
    let spec = spec(id)?;
    let empty = Kwargs::new();
    let mut kw = KwReader::new(spec.id, &empty);
    kw.usize("max_episode_steps", spec.max_episode_steps)?;
    (spec.make)(&mut kw)?;
    Ok(kw.known().to_vec())
}
