//! The environment API, after Gymnasium's `Env`: `reset(seed) -> (obs, info)` and
//! `step(action) -> (obs, reward, terminated, truncated, info)`.
use crate::error::{EnvError, Result};
use crate::spaces::Space;
use serde::{Deserialize, Serialize};
use std::borrow::Cow;

/// An image observation, row-major `height × width × channels`, one byte per value.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Image {
    pub height: usize,
    pub width: usize,
    pub channels: usize,
    pub data: Vec<u8>,
}

/// One observation: a float64 vector (MuJoCo tasks) or an image (pixel games).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Obs {
    Vector(Vec<f64>),
    Image(Image),
}

impl Obs {
    pub fn as_vector(&self) -> Option<&[f64]> {
        match self {
            Obs::Vector(v) => Some(v),
            Obs::Image(_) => None,
        }
    }
    pub fn as_vector_mut(&mut self) -> Option<&mut Vec<f64>> {
        match self {
            Obs::Vector(v) => Some(v),
            Obs::Image(_) => None,
        }
    }
    pub fn into_vector(self) -> Option<Vec<f64>> {
        match self {
            Obs::Vector(v) => Some(v),
            Obs::Image(_) => None,
        }
    }
    pub fn as_image(&self) -> Option<&Image> {
        match self {
            Obs::Image(i) => Some(i),
            Obs::Vector(_) => None,
        }
    }
}

/// One action. Continuous actions are float32, as Gymnasium's MuJoCo action spaces are.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Action {
    Continuous(Vec<f32>),
    Discrete(usize),
}

impl Action {
    pub fn kind(&self) -> &'static str {
        match self {
            Action::Continuous(_) => "continuous",
            Action::Discrete(_) => "discrete",
        }
    }
    /// Checks `self` against `space`: kind, length, finiteness and (for Discrete) range.
    /// Box bounds are not enforced, as in Gymnasium (MuJoCo clamps controls itself).
    pub fn validate(&self, space: &Space) -> Result<()> {
        match (self, space) {
            (Action::Continuous(a), Space::Box(b)) => {
                if a.len() != b.len() {
                    return Err(EnvError::ActionDim {
                        expected: b.len(),
                        got: a.len(),
                    });
                }
                if let Some((index, v)) = a.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                    return Err(EnvError::NonFiniteAction {
                        index,
                        value: *v as f64,
                    });
                }
                Ok(())
            }
            (Action::Discrete(a), Space::Discrete(d)) => {
                if d.contains(*a) {
                    Ok(())
                } else {
                    Err(EnvError::DiscreteOutOfRange { action: *a, n: d.n })
                }
            }
            (a, Space::Box(_)) => Err(EnvError::ActionKind {
                expected: "continuous",
                got: a.kind(),
            }),
            (a, Space::Discrete(_)) => Err(EnvError::ActionKind {
                expected: "discrete",
                got: a.kind(),
            }),
        }
    }
}

/// Named scalars about a step or reset (Gymnasium's `info` dict, restricted to numbers).
/// Keys are usually static names, so filling an `Info` allocates one vector and no strings.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Info {
    pub entries: Vec<(Cow<'static, str>, f64)>,
}

impl Info {
    pub fn get(&self, key: &str) -> Option<f64> {
        self.entries.iter().find(|(k, _)| k == key).map(|(_, v)| *v)
    }
    /// Sets `key` (replacing an earlier value).
    pub fn insert(&mut self, key: impl Into<Cow<'static, str>>, value: f64) {
        let key = key.into();
        match self.entries.iter_mut().find(|(k, _)| *k == key) {
            Some(e) => e.1 = value,
            None => self.entries.push((key, value)),
        }
    }
    pub fn with(mut self, key: &'static str, value: f64) -> Self {
        self.insert(key, value);
        self
    }
}

/// What `step` returns.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    pub obs: Obs,
    pub reward: f64,
    /// The MDP reached a terminal state: do not bootstrap.
    pub terminated: bool,
    /// The episode was cut (time limit): bootstrap from `obs`.
    pub truncated: bool,
    pub info: Info,
}

impl Step {
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// A named group of features a task can observe — a "sensor" (see `docs/sensor-panels.md`).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SensorGroup {
    /// e.g. `qpos/rootz`, `qvel/thigh_joint`, `cfrc_ext/foot`.
    pub name: String,
    pub dim: usize,
    /// Where the values come from, for people (e.g. `data.qvel[3], clipped to ±10`).
    pub source: String,
    /// Offset of the group in the task's default observation, if it is part of it.
    pub obs_offset: Option<usize>,
}

/// The physics state a simulator can be set to (Gymnasium's `set_state(qpos, qvel)`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PhysicsState {
    pub qpos: Vec<f64>,
    pub qvel: Vec<f64>,
}

/// A Gymnasium-style environment.
///
/// Wrappers implement `Env` too and forward what they do not change, so `sensor_panel`,
/// `read_sensors` and `set_physics_state` reach the simulator through any wrapper stack.
pub trait Env: Send {
    /// Starts an episode. `Some(seed)` reseeds the environment's generator; `None` continues it.
    fn reset(&mut self, seed: Option<u64>) -> Result<(Obs, Info)>;
    /// Advances one step.
    fn step(&mut self, action: &Action) -> Result<Step>;
    fn observation_space(&self) -> &Space;
    fn action_space(&self) -> &Space;
    /// The registered id (`Hopper-v5`), when made through the registry.
    fn id(&self) -> &str;
    /// Every sensor group the task can read, default observation included. Empty when not a
    /// sensor-panel task.
    fn sensor_panel(&self) -> &[SensorGroup] {
        &[]
    }
    /// Appends the current values of the panel groups `groups` (indices into `sensor_panel()`) to `out`.
    fn read_sensors(&self, groups: &[usize], out: &mut Vec<f64>) -> Result<()> {
        let _ = (groups, out);
        Err(EnvError::Unsupported("reading sensors"))
    }
    /// Sets the simulator state (then runs `mj_forward`) and returns the observation there.
    fn set_physics_state(&mut self, state: &PhysicsState) -> Result<Obs> {
        let _ = state;
        Err(EnvError::Unsupported("setting the physics state"))
    }
    /// The current simulator state.
    fn physics_state(&self) -> Result<PhysicsState> {
        Err(EnvError::Unsupported("reading the physics state"))
    }
}

/// `impl Env` for a pointer type that derefs to an env, forwarding every method.
macro_rules! forward_pointer_env {
    ($(#[$doc:meta])* $ty:ty) => {
        $(#[$doc])*
        impl<E: Env + ?Sized> Env for $ty {
            fn reset(&mut self, seed: Option<u64>) -> Result<(Obs, Info)> {
                (**self).reset(seed)
            }
            fn step(&mut self, action: &Action) -> Result<Step> {
                (**self).step(action)
            }
            fn observation_space(&self) -> &Space {
                (**self).observation_space()
            }
            fn action_space(&self) -> &Space {
                (**self).action_space()
            }
            fn id(&self) -> &str {
                (**self).id()
            }
            fn sensor_panel(&self) -> &[SensorGroup] {
                (**self).sensor_panel()
            }
            fn read_sensors(&self, groups: &[usize], out: &mut Vec<f64>) -> Result<()> {
                (**self).read_sensors(groups, out)
            }
            fn set_physics_state(&mut self, state: &PhysicsState) -> Result<Obs> {
                (**self).set_physics_state(state)
            }
            fn physics_state(&self) -> Result<PhysicsState> {
                (**self).physics_state()
            }
        }
    };
}

forward_pointer_env!(Box<E>);
forward_pointer_env!(
    /// A borrowed env is an env, so wrappers can be put around one for a while
    /// (`ClipAction::new(&mut *env)`).
    &mut E
);

/// Index of the panel group called `name`, or a typed error with the closest name.
pub fn sensor_index(panel: &[SensorGroup], name: &str) -> Result<usize> {
    panel
        .iter()
        .position(|g| g.name == name)
        .ok_or_else(|| EnvError::UnknownSensor {
            name: name.to_string(),
            suggestion: crate::error::closest(name, panel.iter().map(|g| g.name.as_str())),
            known: panel.iter().map(|g| g.name.clone()).collect(),
        })
}

impl std::fmt::Debug for dyn Env {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "Env({}, obs {}, action {})",
            self.id(),
            self.observation_space(),
            self.action_space()
        )
    }
}
