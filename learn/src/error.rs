//! The crate's one error type.

/// Everything that can go wrong in learning and in model files. Bad input (datasets, model
/// files, configs) is reported here, never by a panic.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LearnError {
    /// A training configuration that cannot train.
    #[error("training config: {0}")]
    Config(String),
    /// The samples cannot be used (too few, wrong widths, non-finite values).
    #[error("training data: {0}")]
    Data(String),
    /// A model file (weights or metadata) is missing, malformed, or does not match itself or
    /// what it is used for.
    #[error("model {file}: {message}")]
    ModelFile {
        /// The file.
        file: String,
        /// What is wrong.
        message: String,
    },
    /// The network got an input it was not built for.
    #[error("model input: {0}")]
    Input(String),
    /// A tensor operation failed (candle).
    #[error("tensor: {0}")]
    Tensor(#[from] candle_core::Error),
    /// Training stopped because it was asked to.
    #[error("training interrupted after {epochs} epochs")]
    Interrupted {
        /// Epochs done.
        epochs: usize,
    },
}

/// The crate's result type.
pub type Result<T, E = LearnError> = std::result::Result<T, E>;
