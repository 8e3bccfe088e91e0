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
    /// A long loop (settling, an action, coming to rest) outgrew the memory bound before it
    /// ended ([`crate::watch`]).
    #[error(
        "{phase} ({grains} grains) did not settle within bounds: {done_s:.2} of {of_s:.2} s \
         simulated, resident memory {resident_gib:.1} GiB over the {limit_gib:.1} GiB bound \
         (SANDSERVO_SIM_MEMORY_GIB; default half this machine's memory): use coarser grains \
         (material.grain_radius_m), less sand, or a less extreme material"
    )]
    Unbounded {
        /// What did not settle.
        phase: &'static str,
        /// Grains in the world.
        grains: usize,
        /// Simulated time spent, s.
        done_s: f64,
        /// The loop's bound in simulated time, s.
        of_s: f64,
        /// Resident memory, GiB.
        resident_gib: f64,
        /// The bound, GiB.
        limit_gib: f64,
    },
    /// The set-up cache's folder or an entry could not be written or read.
    #[error("set-up cache {}: {message}", path.display())]
    Cache {
        /// The file or folder.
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
