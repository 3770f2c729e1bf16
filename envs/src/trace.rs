//! Replaying a physics state and a list of actions — the code path behind `serl-bench env trace`
//! and the Gymnasium parity tests (`tests/parity.rs`).
//!
//! The procedure mirrors `tools/make_parity_traces.py`: `reset(seed)`, `set_state(qpos, qvel)`
//! (which runs `mj_forward`), then one `step` per action, each action rounded to float32 as
//! Gymnasium's float32 action space does; it stops after a step that terminates or truncates.
use crate::core::{Action, Env, PhysicsState};
use crate::error::{EnvError, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// One replayed step, as `env trace` prints it (one JSON object per line).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TraceStep {
    pub obs: Vec<f64>,
    pub reward: f64,
    pub terminated: bool,
    pub truncated: bool,
}

fn bad(path: &Path, message: impl Into<String>) -> EnvError {
    EnvError::BadFile {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

fn read(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| bad(path, format!("cannot read: {e}")))
}

/// Reads `{"qpos": [...], "qvel": [...]}`.
pub fn load_state(path: &Path) -> Result<PhysicsState> {
    let text = read(path)?;
    serde_json::from_str::<PhysicsState>(&text).map_err(|e| {
        bad(path, format!("not a physics state: {e}. Expected {{\"qpos\": [numbers...], \"qvel\": [numbers...]}}"))
    })
}

/// Reads a JSON array of action arrays, e.g. `[[0.1, -0.2, 0.3], ...]`.
pub fn load_actions(path: &Path) -> Result<Vec<Vec<f64>>> {
    let text = read(path)?;
    serde_json::from_str::<Vec<Vec<f64>>>(&text).map_err(|e| {
        bad(
            path,
            format!("not a list of actions: {e}. Expected a JSON array of arrays of numbers"),
        )
    })
}

/// Checks every action against the env's action space before anything runs.
pub fn check_actions(env: &dyn Env, actions: &[Vec<f64>], path: &Path) -> Result<()> {
    let n = env.action_space().flat_dim();
    for (i, a) in actions.iter().enumerate() {
        if a.len() != n {
            return Err(bad(
                path,
                format!("action {i} has {} numbers, {} takes {n}", a.len(), env.id()),
            ));
        }
    }
    Ok(())
}

/// Sets `state` after `reset(seed)`, then steps `actions` (rounded to float32). Returns the
/// observation at the set state and one [`TraceStep`] per step taken.
pub fn run(
    env: &mut dyn Env,
    state: &PhysicsState,
    actions: &[Vec<f64>],
    seed: u64,
) -> Result<(Vec<f64>, Vec<TraceStep>)> {
    env.reset(Some(seed))?;
    let obs0 = env.set_physics_state(state)?;
    let obs0 = obs0
        .into_vector()
        .ok_or(EnvError::Unsupported("tracing image observations"))?;
    let mut steps = Vec::with_capacity(actions.len());
    for a in actions {
        let action = Action::Continuous(a.iter().map(|&x| x as f32).collect());
        let s = env.step(&action)?;
        let done = s.done();
        let obs = s
            .obs
            .into_vector()
            .ok_or(EnvError::Unsupported("tracing image observations"))?;
        steps.push(TraceStep {
            obs,
            reward: s.reward,
            terminated: s.terminated,
            truncated: s.truncated,
        });
        if done {
            break;
        }
    }
    Ok((obs0, steps))
}
