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

/// Keeps some of a discrete action space's actions, renumbered 0, 1, …: the first `n`
/// ([`RestrictActions::new`]; RADIAL-DQN's restricted action sets: the first 4 of Pong's, the
/// first 6 of Bank Heist's and Road Runner's) or any list of them ([`RestrictActions::subset`],
/// e.g. Pong's NOOP, RIGHT, LEFT without their FIRE twins); an action past the kept ones is
/// refused.
pub struct RestrictActions<E> {
    env: E,
    space: Space,
    keep: Vec<usize>,
}

impl<E: Env> RestrictActions<E> {
    pub fn new(env: E, n: usize) -> Result<Self> {
        Self::subset(env, &(0..n).collect::<Vec<_>>())
    }
    /// Keeps the actions `keep` (distinct, in the order given): action i is the env's `keep[i]`.
    pub fn subset(env: E, keep: &[usize]) -> Result<Self> {
        let distinct = keep
            .iter()
            .all(|a| keep.iter().filter(|b| *b == a).count() == 1);
        match env.action_space() {
            Space::Discrete(d) if !keep.is_empty() && distinct && keep.iter().all(|&a| a < d.n) => {
                Ok(Self {
                    env,
                    space: Space::Discrete(crate::spaces::Discrete { n: keep.len() }),
                    keep: keep.to_vec(),
                })
            }
            other => Err(crate::error::EnvError::Invalid(format!(
                "RestrictActions keeps distinct actions of a discrete action space, at least one; \
                 asked for {keep:?} of {other}"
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
        match action {
            Action::Discrete(i) => self.env.step(&Action::Discrete(self.keep[*i])),
            other => self.env.step(other),
        }
    }
    fn observation_space(&self) -> &Space {
        self.env.observation_space()
    }
    fn action_space(&self) -> &Space {
        &self.space
    }
    forward_env!();
}
