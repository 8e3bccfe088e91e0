//! What the world did: step counters and wall times, for benchmarks and reports.

/// Counters of what the world did, for benchmarks and reports.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WorldStats {
    /// Steps that ran the physics pipeline.
    pub physics_steps: u64,
    /// Steps where no grain was dynamic and only the tool moved.
    pub kinematic_steps: u64,
    /// Sum over physics steps of the dynamic grain count (divide by `physics_steps`).
    pub dynamic_grain_steps: u64,
    /// Wall time in the activity window's bookkeeping, seconds.
    pub activity_wall_s: f64,
    /// Wall time computing cohesion forces, seconds.
    pub cohesion_wall_s: f64,
    /// Wall time in Rapier's pipeline step, seconds.
    pub rapier_wall_s: f64,
    /// Wall time pressing the loose sand under the tool's face, seconds (0 without loose
    /// sand).
    pub press_wall_s: f64,
    /// Rapier's own split of its step, summed over the physics steps (from its profiler
    /// counters, which are on unless disabled through [`SandWorld::rapier_counters`](super::SandWorld::rapier_counters)).
    pub rapier_stages: RapierStages,
}

/// Rapier's stages of a step, wall seconds summed over steps (from its profiler counters).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RapierStages {
    /// Steps counted.
    pub steps: u64,
    /// Broad and narrow phase.
    pub collision_detection_s: f64,
    /// The constraint solver and position update.
    pub solver_s: f64,
    /// Maintaining the solver's contact graph (the pairs that changed).
    pub constraints_maintenance_s: f64,
    /// Body kinematics and mass properties.
    pub update_s: f64,
    /// Islands and sleeping.
    pub islands_s: f64,
    /// Propagating user changes (body types, enabled colliders).
    pub user_changes_s: f64,
}

impl RapierStages {
    /// The stages summed since `earlier` (a copy taken before).
    pub fn since(&self, earlier: &RapierStages) -> RapierStages {
        RapierStages {
            steps: self.steps.saturating_sub(earlier.steps),
            collision_detection_s: self.collision_detection_s - earlier.collision_detection_s,
            solver_s: self.solver_s - earlier.solver_s,
            constraints_maintenance_s: self.constraints_maintenance_s
                - earlier.constraints_maintenance_s,
            update_s: self.update_s - earlier.update_s,
            islands_s: self.islands_s - earlier.islands_s,
            user_changes_s: self.user_changes_s - earlier.user_changes_s,
        }
    }

    /// The sum of the stages, seconds.
    pub fn total_s(&self) -> f64 {
        self.collision_detection_s
            + self.solver_s
            + self.constraints_maintenance_s
            + self.update_s
            + self.islands_s
            + self.user_changes_s
    }

    /// Each stage's share of [`RapierStages::total_s`], as "solver 77 %, ...".
    pub fn shares(&self) -> String {
        let total = self.total_s().max(1e-12);
        [
            ("solver", self.solver_s),
            ("collision detection", self.collision_detection_s),
            ("contact graph", self.constraints_maintenance_s),
            ("update", self.update_s),
            ("user changes", self.user_changes_s),
            ("islands", self.islands_s),
        ]
        .iter()
        .map(|(name, s)| format!("{name} {:.0} %", 100.0 * s / total))
        .collect::<Vec<_>>()
        .join(", ")
    }

    pub(super) fn add(&mut self, c: &rapier3d::counters::Counters) {
        let st = &c.stages;
        self.steps += 1;
        self.collision_detection_s += st.collision_detection_time.time_ms() * 1e-3;
        self.solver_s += st.solver_time.time_ms() * 1e-3;
        self.constraints_maintenance_s += st.island_constraints_collection_time.time_ms() * 1e-3;
        self.update_s += st.update_time.time_ms() * 1e-3;
        self.islands_s += st.island_construction_time.time_ms() * 1e-3;
        self.user_changes_s += st.user_changes.time_ms() * 1e-3;
    }
}
