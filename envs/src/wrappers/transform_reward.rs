//! Reward transforms (`gymnasium/wrappers/transform_reward.py`).
use super::forward_env;
use crate::core::{Action, Env, Info, Obs, Step};
use crate::error::{EnvError, Result};

/// Clips every reward to [`min`, `max`] (`gymnasium.wrappers.ClipReward`; DQN's reward clipping
/// with −1, 1). The raw reward is kept in `info["raw_reward"]`.
pub struct ClipReward<E> {
    env: E,
    min: f64,
    max: f64,
}

impl<E: Env> ClipReward<E> {
    pub fn new(env: E, min: f64, max: f64) -> Result<Self> {
        if min.is_nan() || max.is_nan() || min > max {
            return Err(EnvError::Invalid(format!(
                "ClipReward: need min ≤ max, got [{min}, {max}]"
            )));
        }
        Ok(Self { env, min, max })
    }
}

impl<E: Env> Env for ClipReward<E> {
    fn reset(&mut self, seed: Option<u64>) -> Result<(Obs, Info)> {
        self.env.reset(seed)
    }
    fn step(&mut self, action: &Action) -> Result<Step> {
        let mut s = self.env.step(action)?;
        s.info.insert("raw_reward", s.reward);
        s.reward = s.reward.clamp(self.min, self.max);
        Ok(s)
    }
    forward_env!(spaces);
}
