//! Typed errors of the evolution layer.
use serl_envs::EnvError;

#[derive(Debug, thiserror::Error)]
pub enum EvoError {
    #[error("{op}: input has {got} values, its layout has {expected}")]
    InputDim {
        op: &'static str,
        expected: usize,
        got: usize,
    },

    #[error("{op} works on {expected} observations, got {got}")]
    ObsKind {
        op: &'static str,
        expected: &'static str,
        got: &'static str,
    },

    #[error("{op}: unknown sensor `{name}`{}; {what}: {}", suggest(.suggestion), .known.join(", "))]
    UnknownSensor {
        op: &'static str,
        name: String,
        suggestion: Option<String>,
        what: &'static str,
        known: Vec<String>,
    },

    #[error("{op}: {message}")]
    Invalid { op: &'static str, message: String },

    #[error("unknown schedule `{name}`{}; known schedules: {}, or a path to a TOML file", suggest(.suggestion), .known.join(", "))]
    UnknownSchedule {
        name: String,
        suggestion: Option<String>,
        known: Vec<String>,
    },

    #[error("schedule file {path}: {message}")]
    ScheduleFile { path: String, message: String },

    #[error("stage {stage} does not exist: this schedule has stages 0..={last}")]
    NoSuchStage { stage: usize, last: usize },

    #[error("dataset {path}: {message}")]
    Dataset { path: String, message: String },

    #[error(transparent)]
    Env(#[from] EnvError),
}

fn suggest(s: &Option<String>) -> String {
    s.as_ref()
        .map(|s| format!(" (did you mean `{s}`?)"))
        .unwrap_or_default()
}

pub type Result<T, E = EvoError> = std::result::Result<T, E>;
