//! Typed errors of the zoo and the protocol runner.
#[derive(Debug, thiserror::Error)]
pub enum ZooError {
    #[error("unknown algorithm `{name}`{hint}; available: {available}")]
    UnknownAlgo {
        name: String,
        hint: String,
        available: String,
    },
    #[error("config: {0}")]
    Config(String),
    #[error("run folder {path}: {message}")]
    RunFolder { path: String, message: String },
    #[error(transparent)]
    Algo(#[from] serl_algos::AlgoError),
    #[error(transparent)]
    Evo(#[from] serl_evolutions::EvoError),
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

pub type Result<T, E = ZooError> = std::result::Result<T, E>;

/// Wraps an I/O error with what was being done.
pub fn io(context: impl Into<String>) -> impl FnOnce(std::io::Error) -> ZooError {
    let context = context.into();
    move |cause| ZooError::Io { context, cause }
}
