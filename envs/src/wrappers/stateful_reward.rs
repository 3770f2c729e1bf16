//! Reward wrappers with state (`gymnasium/wrappers/stateful_reward.py`).
use super::forward_env;
use super::stateful_observation::RunningMeanStd;
use crate::core::{Action, Env, Info, Obs, PhysicsState, Step};
use crate::error::Result;

/// Scales rewards so that their discounted return has roughly unit variance
/// (`gymnasium.wrappers.NormalizeReward`): a running variance of the discounted return
/// g ← γ·g·(1 − terminated) + r, and r / √(var + ε) with ε = 1e-8. The raw reward is kept in
/// `info["raw_reward"]`.
pub struct NormalizeReward<E> {
    env: E,
    gamma: f64,
    ret: f64,
    rms: RunningMeanStd,
    eps: f64,
}

impl<E: Env> NormalizeReward<E> {
    pub fn new(env: E, gamma: f64) -> Self {
        Self {
            env,
            gamma,
            ret: 0.0,
            rms: RunningMeanStd::new(1),
            eps: 1e-8,
        }
    }
    /// The running statistics of the discounted return.
    pub fn stats(&self) -> &RunningMeanStd {
        &self.rms
    }
}

impl<E: Env> Env for NormalizeReward<E> {
    fn reset(&mut self, seed: Option<u64>) -> Result<(Obs, Info)> {
        self.env.reset(seed)
    }
    fn step(&mut self, action: &Action) -> Result<Step> {
        let mut s = self.env.step(action)?;
        self.ret = self.ret * self.gamma * (1.0 - f64::from(u8::from(s.terminated))) + s.reward;
        self.rms.update(&[self.ret]);
        s.info.insert("raw_reward", s.reward);
        s.reward /= (self.rms.var[0] + self.eps).sqrt();
        Ok(s)
    }
    fn set_physics_state(&mut self, state: &PhysicsState) -> Result<Obs> {
        self.env.set_physics_state(state)
    }
    forward_env!(spaces);
}
