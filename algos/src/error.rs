//! Typed errors of the algorithms layer.
#[derive(Debug, thiserror::Error)]
pub enum AlgoError {
    #[error("checkpoint {path}: {message}")]
    Checkpoint { path: String, message: String },
    #[error("{0}")]
    Invalid(String),
    #[error(transparent)]
    Env(#[from] serl_envs::EnvError),
    /// The I/O error is part of the message, not a `source()`: a caller printing the chain
    /// (anyhow's `{:#}`) would print it twice.
    #[error("{context}: {cause}")]
    Io {
        context: String,
        cause: std::io::Error,
    },
}

/// Wraps an I/O error with what was being done.
pub fn io(context: impl Into<String>) -> impl FnOnce(std::io::Error) -> AlgoError {
    let context = context.into();
    move |cause| AlgoError::Io { context, cause }
}

pub type Result<T, E = AlgoError> = std::result::Result<T, E>;
