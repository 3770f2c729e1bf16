//! Episode bookkeeping: `TimeLimit` and `RecordEpisodeStatistics` (`gymnasium/wrappers/common.py`).
use super::forward_env;
use crate::core::{Action, Env, Info, Obs, PhysicsState, Step};
use crate::error::{EnvError, Result};
use std::time::Instant;

/// Truncates an episode after `max_episode_steps` steps (`gymnasium.wrappers.TimeLimit`);
/// `gym.make` adds it with the spec's limit (1000 for the MuJoCo tasks).
pub struct TimeLimit<E> {
    env: E,
    max_episode_steps: usize,
    elapsed: usize,
    done: bool,
}

impl<E: Env> TimeLimit<E> {
    pub fn new(env: E, max_episode_steps: usize) -> Self {
        Self {
            env,
            max_episode_steps,
            elapsed: 0,
            done: false,
        }
    }
    pub fn inner(&self) -> &E {
        &self.env
    }
    pub fn max_episode_steps(&self) -> usize {
        self.max_episode_steps
    }
}

impl<E: Env> Env for TimeLimit<E> {
    fn reset(&mut self, seed: Option<u64>) -> Result<(Obs, Info)> {
        self.elapsed = 0;
        self.done = false;
        self.env.reset(seed)
    }
    fn step(&mut self, action: &Action) -> Result<Step> {
        if self.done {
            return Err(EnvError::StepAfterDone);
        }
        let mut step = self.env.step(action)?;
        self.elapsed += 1;
        if self.elapsed >= self.max_episode_steps {
            step.truncated = true;
        }
        self.done = step.done();
        Ok(step)
    }
    fn set_physics_state(&mut self, state: &PhysicsState) -> Result<Obs> {
        self.env.set_physics_state(state)
    }
    forward_env!(spaces);
}

/// Statistics of one finished episode.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpisodeStats {
    /// Undiscounted return.
    pub r: f64,
    /// Length in steps.
    pub l: usize,
    /// Wall-clock seconds since the episode's reset.
    pub t: f64,
}

/// Adds `episode_r`, `episode_l`, `episode_t` to the info of an episode's last step
/// (`gymnasium.wrappers.RecordEpisodeStatistics`, whose `info["episode"]` holds r, l, t).
pub struct RecordEpisodeStatistics<E> {
    env: E,
    ret: f64,
    len: usize,
    start: Instant,
    last: Option<EpisodeStats>,
}

impl<E: Env> RecordEpisodeStatistics<E> {
    pub fn new(env: E) -> Self {
        Self {
            env,
            ret: 0.0,
            len: 0,
            start: Instant::now(),
            last: None,
        }
    }
    /// The most recently finished episode.
    pub fn last_episode(&self) -> Option<EpisodeStats> {
        self.last
    }
}

impl<E: Env> Env for RecordEpisodeStatistics<E> {
    fn reset(&mut self, seed: Option<u64>) -> Result<(Obs, Info)> {
        self.ret = 0.0;
        self.len = 0;
        self.start = Instant::now();
        self.env.reset(seed)
    }
    fn step(&mut self, action: &Action) -> Result<Step> {
        let mut step = self.env.step(action)?;
        self.ret += step.reward;
        self.len += 1;
        if step.done() {
            let stats = EpisodeStats {
                r: self.ret,
                l: self.len,
                t: self.start.elapsed().as_secs_f64(),
            };
            step.info.insert("episode_r", stats.r);
            step.info.insert("episode_l", stats.l as f64);
            step.info.insert("episode_t", stats.t);
            self.last = Some(stats);
        }
        Ok(step)
    }
    fn set_physics_state(&mut self, state: &PhysicsState) -> Result<Obs> {
        self.env.set_physics_state(state)
    }
    forward_env!(spaces);
}
