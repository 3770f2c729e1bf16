//! Any function of the observation (`gymnasium.wrappers.TransformObservation`).
use super::forward_env;
use crate::core::{Action, Env, Info, Obs, PhysicsState, Step};
use crate::error::Result;
use crate::spaces::Space;

/// Applies `f` to every observation; `observation_space` is the space of `f`'s outputs.
pub struct TransformObservation<E, F> {
    env: E,
    f: F,
    space: Space,
}

impl<E: Env, F: FnMut(Obs) -> Obs + Send> TransformObservation<E, F> {
    pub fn new(env: E, f: F, observation_space: Space) -> Self {
        Self {
            env,
            f,
            space: observation_space,
        }
    }
}

impl<E: Env, F: FnMut(Obs) -> Obs + Send> Env for TransformObservation<E, F> {
    fn reset(&mut self, seed: Option<u64>) -> Result<(Obs, Info)> {
        let (obs, info) = self.env.reset(seed)?;
        Ok(((self.f)(obs), info))
    }
    fn step(&mut self, action: &Action) -> Result<Step> {
        let mut step = self.env.step(action)?;
        step.obs = (self.f)(step.obs);
        Ok(step)
    }
    fn set_physics_state(&mut self, state: &PhysicsState) -> Result<Obs> {
        let obs = self.env.set_physics_state(state)?;
        Ok((self.f)(obs))
    }
    fn observation_space(&self) -> &Space {
        &self.space
    }
    fn action_space(&self) -> &Space {
        self.env.action_space()
    }
    forward_env!();
}
