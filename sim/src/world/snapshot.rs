//! Snapshots: the whole mutable world state as bytes, bit-exact, so that an experiment can
//! restore the initial state for each strategy and a run can be resumed.

use super::{SandWorld, WorldStats};
use crate::error::SimError;
use crate::tool::ToolState;
use rapier3d::prelude::*;
use std::path::Path;

/// Everything mutable in a world, serialised bit-exactly by [`SandWorld::save_snapshot`].
#[derive(serde::Serialize, serde::Deserialize)]
struct SnapshotData {
    version: u32,
    physics: PhysicsWorld,
    grains: Vec<RigidBodyHandle>,
    colliders: Vec<ColliderHandle>,
    tool_body: RigidBodyHandle,
    dynamic: Vec<bool>,
    loose: Vec<bool>,
    tool: ToolState,
    time_s: f64,
    stats: WorldStats,
}

const SNAPSHOT_VERSION: u32 = 4;

#[derive(serde::Serialize)]
struct SnapshotDataRef<'a> {
    version: u32,
    physics: &'a PhysicsWorld,
    grains: &'a [RigidBodyHandle],
    colliders: &'a [ColliderHandle],
    tool_body: RigidBodyHandle,
    dynamic: &'a [bool],
    loose: &'a [bool],
    tool: ToolState,
    time_s: f64,
    stats: WorldStats,
}

impl SandWorld {
    /// Writes the whole world state to `path` (binary, bit-exact). See
    /// [`SandWorld::snapshot_bytes`].
    pub fn save_snapshot(&mut self, path: &Path) -> Result<(), SimError> {
        let bytes = self.snapshot_bytes()?;
        std::fs::write(path, bytes).map_err(|e| SimError::Snapshot {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
    }

    /// Restores the state written by [`SandWorld::save_snapshot`] into a world built from the
    /// same scene.
    pub fn load_snapshot(&mut self, path: &Path) -> Result<(), SimError> {
        let bytes = std::fs::read(path).map_err(|e| SimError::Snapshot {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        self.restore_bytes(&bytes).map_err(|e| match e {
            SimError::Snapshot { message, .. } => SimError::Snapshot {
                path: path.to_path_buf(),
                message,
            },
            other => other,
        })
    }

    /// The whole world state as bytes.
    ///
    /// Rapier keeps a little solver state that it does not serialise (warm-start caches of
    /// contact clusters, pipeline work lists). So that this world and every world restored
    /// from the snapshot continue bit for bit alike, taking a snapshot also restores this
    /// world from it: the continuation after a snapshot may differ (by a lost warm start)
    /// from the one without, never between the original and its copies.
    pub fn snapshot_bytes(&mut self) -> Result<Vec<u8>, SimError> {
        let data = SnapshotDataRef {
            version: SNAPSHOT_VERSION,
            physics: &self.physics,
            grains: self.grains.bodies(),
            colliders: self.grains.colliders(),
            tool_body: self.tool_body,
            dynamic: self.grains.dynamic_flags(),
            loose: self.grains.loose_flags(),
            tool: self.tool,
            time_s: self.time_s,
            stats: self.stats,
        };
        let bytes = postcard::to_stdvec(&data).map_err(|e| SimError::Snapshot {
            path: "<memory>".into(),
            message: e.to_string(),
        })?;
        self.restore_bytes(&bytes)?;
        Ok(bytes)
    }

    /// Restores from [`SandWorld::snapshot_bytes`].
    pub fn restore_bytes(&mut self, bytes: &[u8]) -> Result<(), SimError> {
        let data: SnapshotData = postcard::from_bytes(bytes).map_err(|e| SimError::Snapshot {
            path: "<memory>".into(),
            message: format!("not a sandservo snapshot: {e}"),
        })?;
        if data.version != SNAPSHOT_VERSION {
            return Err(SimError::SnapshotMismatch {
                reason: format!("version {} (expected {SNAPSHOT_VERSION})", data.version),
            });
        }
        if data.grains.len() != self.grains.len()
            || data.dynamic.len() != self.grains.len()
            || data.loose.len() != self.grains.len()
        {
            return Err(SimError::SnapshotMismatch {
                reason: format!(
                    "{} grains in the snapshot, {} in this world",
                    data.grains.len(),
                    self.grains.len()
                ),
            });
        }
        let mut physics = data.physics;
        physics.physics_pipeline = PhysicsPipeline::new();
        // Workspace-only parts (pipeline buffers, CCD) are not serialised: fresh ones behave
        // identically, which the snapshot test checks.
        physics.integration_parameters = self.physics.integration_parameters;
        self.physics = physics;
        if data.colliders.len() != data.grains.len() {
            return Err(SimError::SnapshotMismatch {
                reason: "grain bodies and colliders differ in number".into(),
            });
        }
        self.grains
            .replace_handles(data.grains, data.colliders, data.dynamic);
        self.grains.replace_loose(data.loose);
        self.tool_body = data.tool_body;
        self.tool = data.tool;
        self.time_s = data.time_s;
        self.stats = data.stats;
        self.grid_stale = true;
        // A snapshot is of a world that already lives: its bed is not consolidated again.
        self.consolidated = true;
        for i in 0..self.grains.len() {
            if let Some(b) = self.physics.bodies.get(self.grains.body(i)) {
                let t = b.translation();
                let speed = if self.grains.is_dynamic(i) {
                    b.linvel().length()
                } else {
                    0.0
                };
                self.grains.set_state(i, [t.x, t.y, t.z], speed);
            }
            let enabled = self
                .physics
                .colliders
                .get(self.grains.colliders()[i])
                .is_some_and(|c| c.is_enabled());
            self.grains.set_enabled_flag(i, enabled);
        }
        Ok(())
    }
}
