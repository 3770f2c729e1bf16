//! Evaluating a policy in a stage's MDP M_n: undiscounted returns of deterministic episodes, with
//! the time the policy takes per action (paper Table 4). The staged env executes actions under
//! `ClipAction` ([`super::staged`]), so the policy's raw output is passed on unchanged.
use crate::error::Result;
use serl_envs::{Action, Env, Obs};
use serl_evolutions::StagedEnv;
use std::time::{Duration, Instant};

/// A policy under evaluation: the action for an observation.
pub type Policy<'a> = &'a dyn Fn(&Obs) -> Result<Action>;

/// Returns of `episodes` episodes (reset seeds `seed`, `seed + 1`, …) and the mean time per
/// 1,000 calls of `act`, in ms.
pub fn returns_timed(
    env: &mut StagedEnv,
    episodes: usize,
    seed: u64,
    act: Policy,
) -> Result<(Vec<f64>, f64)> {
    let (mut acting, mut calls) = (Duration::ZERO, 0u64);
    let mut out = Vec::with_capacity(episodes);
    for ep in 0..episodes {
        let (mut obs, _) = env.reset(Some(seed + ep as u64))?;
        let mut total = 0.0;
        loop {
            let t = Instant::now();
            let a = act(&obs)?;
            acting += t.elapsed();
            calls += 1;
            let s = env.step(&a)?;
            total += s.reward;
            if s.done() {
                break;
            }
            obs = s.obs;
        }
        out.push(total);
    }
    Ok((out, acting.as_secs_f64() * 1e6 / calls.max(1) as f64))
}

/// [`returns_timed`] without the timing.
pub fn returns(env: &mut StagedEnv, episodes: usize, seed: u64, act: Policy) -> Result<Vec<f64>> {
    Ok(returns_timed(env, episodes, seed, act)?.0)
}

/// Mean and sample standard deviation (n − 1 in the denominator; 0 for fewer than two values) —
/// the spread over seeds that `serl-bench report` quotes.
pub fn mean_sample_std(v: &[f64]) -> (f64, f64) {
    let m = v.iter().sum::<f64>() / v.len().max(1) as f64;
    let ss = v.iter().map(|x| (x - m).powi(2)).sum::<f64>();
    (m, (ss / (v.len().max(2) - 1) as f64).sqrt())
}

/// Population mean and standard deviation (0, 0 for no values).
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    let m = v.iter().sum::<f64>() / v.len().max(1) as f64;
    let s = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len().max(1) as f64).sqrt();
    (m, s)
}
