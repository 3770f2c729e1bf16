//! Typed errors of the algorithms layer.
#[derive(Debug, thiserror::Error)]
pub enum AlgoError {
    #[error("checkpoint {path}: {message}")]
    Checkpoint { path: String, message: String },
    #[error("{0}")]
    Invalid(String),
    #[error(transparent)]
    Env(#[from] serl_envs::EnvError),
}

pub type Result<T, E = AlgoError> = std::result::Result<T, E>;
