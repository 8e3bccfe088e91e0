//! The simulator's one error type.

use std::path::PathBuf;

/// Everything the simulator can refuse or fail at.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A configuration value is outside its domain.
    #[error("invalid simulator configuration: `{field}`: {reason}")]
    InvalidConfig {
        /// The field, e.g. `material.grain_radius_m`.
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// A tool velocity command had a non-finite component; the tool was stopped.
    #[error(
        "rejected tool command {command:?}: component `{component}` is not finite; tool stopped"
    )]
    NonFiniteCommand {
        /// The command as received `[vx, vy, vz, wz]`.
        command: [f64; 4],
        /// Which component.
        component: &'static str,
    },
    /// The renderer failed (no adapter, device lost, invalid view).
    #[error("renderer: {0}")]
    Render(#[from] crate::render::RenderError),
    /// A snapshot file could not be written or read.
    #[error("snapshot {}: {message}", path.display())]
    Snapshot {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// A snapshot does not belong to this world (different grain count or version).
    #[error("snapshot does not fit this world: {reason}")]
    SnapshotMismatch {
        /// Why.
        reason: String,
    },
}

pub(crate) fn invalid(field: &str, reason: impl Into<String>) -> SimError {
    SimError::InvalidConfig {
        field: field.to_string(),
        reason: reason.into(),
    }
}
