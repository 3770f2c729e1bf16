//! Typed errors of the environment layer. Every message says what is wrong and what to do.
use std::path::PathBuf;

/// Everything that can go wrong when making, resetting or stepping an environment.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    #[error("unknown environment id `{id}`{}; known ids: {}", did_you_mean(.suggestion), .known.join(", "))]
    UnknownId {
        id: String,
        suggestion: Option<String>,
        known: Vec<String>,
    },

    #[error("`{env}` has no keyword `{key}`{}; its keywords are: {}", did_you_mean(.suggestion), .known.join(", "))]
    UnknownKeyword {
        env: String,
        key: String,
        suggestion: Option<String>,
        known: Vec<String>,
    },

    #[error("keyword `{key}` of `{env}`: {reason}")]
    InvalidKeyword {
        env: String,
        key: String,
        reason: String,
    },

    #[error("action has {got} components but the action space has {expected}")]
    ActionDim { expected: usize, got: usize },

    #[error("action component {index} is {value}: actions must be finite numbers")]
    NonFiniteAction { index: usize, value: f64 },

    #[error("this environment takes {expected} actions, got a {got} action")]
    ActionKind {
        expected: &'static str,
        got: &'static str,
    },

    #[error("discrete action {action} is out of range for Discrete({n})")]
    DiscreteOutOfRange { action: usize, n: usize },

    #[error("step() called after the episode ended (terminated or truncated): call reset() first")]
    StepAfterDone,

    #[error("step() called before the first reset(): call reset() first")]
    StepBeforeReset,

    #[error(
        "MuJoCo model file {} is missing ({hint}). It is provisioned from the gymnasium==1.4.0 wheel on the first \
         `cargo build`; run `python3 tools/provision_mujoco.py`, or set SERL_MUJOCO_ASSETS to a folder holding it",
        .path.display()
    )]
    ModelMissing { path: PathBuf, hint: String },

    #[error("MuJoCo could not load model file {}: {message}. Re-provision with `python3 tools/provision_mujoco.py` (delete target/mujoco-3.17.0 first) or fix the file", .path.display())]
    ModelLoad { path: PathBuf, message: String },

    #[error("physics state has {got} {what} values, this model needs {expected}")]
    StateDim {
        what: &'static str,
        expected: usize,
        got: usize,
    },

    #[error("physics state {what}[{index}] is {value}: state values must be finite")]
    NonFiniteState {
        what: &'static str,
        index: usize,
        value: f64,
    },

    #[error("{}: {message}", .path.display())]
    BadFile { path: PathBuf, message: String },

    #[error("{0} is not supported by this environment")]
    Unsupported(&'static str),

    #[error("unknown sensor group `{name}`{}; this task's panel has: {}", did_you_mean(.suggestion), .known.join(", "))]
    UnknownSensor {
        name: String,
        suggestion: Option<String>,
        known: Vec<String>,
    },

    #[error("{0}")]
    Invalid(String),
}

fn did_you_mean(s: &Option<String>) -> String {
    match s {
        Some(s) => format!(" (did you mean `{s}`?)"),
        None => String::new(),
    }
}

/// The closest candidate to `word`: the nearest by edit distance when close enough to be a typo,
/// else the shortest candidate that contains `word` (a prefix such as `reset_noise`).
pub fn closest<'a>(word: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<String> {
    let w = word.to_lowercase();
    let cands: Vec<&str> = candidates.into_iter().collect();
    let typo = cands
        .iter()
        .map(|c| (strsim::damerau_levenshtein(&w, &c.to_lowercase()), *c))
        .filter(|(d, c)| *d <= (c.len().max(w.len()) / 3).max(2))
        .min_by_key(|(d, _)| *d)
        .map(|(_, c)| c.to_string());
    typo.or_else(|| {
        cands
            .iter()
            .filter(|c| w.len() >= 3 && c.to_lowercase().contains(&w))
            .min_by_key(|c| c.len())
            .map(|c| c.to_string())
    })
}

pub type Result<T, E = EnvError> = std::result::Result<T, E>;
