//! Action transforms (`gymnasium/wrappers/transform_action.py`).
use super::forward_env;
use crate::core::{Action, Env, Info, Obs, PhysicsState, Step};
use crate::error::Result;
use crate::spaces::Space;

/// Clips continuous actions to the action space's bounds (`gymnasium.wrappers.ClipAction`).
/// NaN is not clipped into range: the env inside rejects it.
pub struct ClipAction<E> {
    env: E,
    buf: Vec<f32>,
}

impl<E: Env> ClipAction<E> {
    pub fn new(env: E) -> Self {
        Self {
            env,
            buf: Vec::new(),
        }
    }
}

impl<E: Env> Env for ClipAction<E> {
    fn reset(&mut self, seed: Option<u64>) -> Result<(Obs, Info)> {
        self.env.reset(seed)
    }
    fn step(&mut self, action: &Action) -> Result<Step> {
        match (action, self.env.action_space()) {
            (Action::Continuous(a), Space::Box(b)) if a.len() == b.len() => {
                self.buf.clear();
                self.buf.extend_from_slice(a);
                b.clip_f32(&mut self.buf);
                let clipped = Action::Continuous(std::mem::take(&mut self.buf));
                let out = self.env.step(&clipped);
                if let Action::Continuous(v) = clipped {
                    self.buf = v;
                }
                out
            }
            _ => self.env.step(action),
        }
    }
    fn set_physics_state(&mut self, state: &PhysicsState) -> Result<Obs> {
        self.env.set_physics_state(state)
    }
    forward_env!(spaces);
}

/// Keeps the first `n` actions of a discrete action space (RADIAL-DQN's restricted action sets:
/// the first 4 of Pong's, the first 6 of Bank Heist's and Road Runner's); an action ≥ `n` is
/// refused.
pub struct RestrictActions<E> {
    env: E,
    space: Space,
}

impl<E: Env> RestrictActions<E> {
    pub fn new(env: E, n: usize) -> Result<Self> {
        match env.action_space() {
            Space::Discrete(d) if (1..=d.n).contains(&n) => Ok(Self {
                env,
                space: Space::Discrete(crate::spaces::Discrete { n }),
            }),
            other => Err(crate::error::EnvError::Invalid(format!(
                "RestrictActions keeps 1..=n of a discrete action space; asked for {n} of {other}"
            ))),
        }
    }
}

impl<E: Env> Env for RestrictActions<E> {
    fn reset(&mut self, seed: Option<u64>) -> Result<(Obs, Info)> {
        self.env.reset(seed)
    }
    fn step(&mut self, action: &Action) -> Result<Step> {
        action.validate(&self.space)?;
        self.env.step(action)
    }
    fn observation_space(&self) -> &Space {
        self.env.observation_space()
    }
    fn action_space(&self) -> &Space {
        &self.space
    }
    forward_env!();
}
