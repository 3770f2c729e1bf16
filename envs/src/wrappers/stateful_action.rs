//! Action wrappers with state (`gymnasium/wrappers/stateful_action.py`).
use super::forward_env;
use crate::core::{Action, Env, Info, Obs, Step};
use crate::error::{EnvError, Result};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// With probability `p` the previous action is taken again instead of the given one
/// (`gymnasium.wrappers.StickyAction`; Machado et al. 2018's sticky actions, p = 0.25). The draws
/// come from a generator seeded at `reset(Some(seed))`; the first step of an episode never repeats.
pub struct StickyAction<E> {
    env: E,
    p: f64,
    rng: StdRng,
    last: Option<Action>,
}

impl<E: Env> StickyAction<E> {
    pub fn new(env: E, p: f64) -> Result<Self> {
        if !(0.0..1.0).contains(&p) {
            return Err(EnvError::Invalid(format!(
                "StickyAction: the repeat probability must be in [0, 1), got {p}"
            )));
        }
        Ok(Self {
            env,
            p,
            rng: StdRng::seed_from_u64(0),
            last: None,
        })
    }
}

impl<E: Env> Env for StickyAction<E> {
    fn reset(&mut self, seed: Option<u64>) -> Result<(Obs, Info)> {
        if let Some(s) = seed {
            self.rng = StdRng::seed_from_u64(s ^ 0x571C_4A11);
        }
        self.last = None;
        self.env.reset(seed)
    }
    fn step(&mut self, action: &Action) -> Result<Step> {
        let repeat = self.last.is_some() && self.rng.random_bool(self.p);
        let taken = match (&self.last, repeat) {
            (Some(last), true) => last.clone(),
            _ => action.clone(),
        };
        let s = self.env.step(&taken)?;
        self.last = Some(taken);
        Ok(s)
    }
    forward_env!(spaces);
}
