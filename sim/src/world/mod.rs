//! The sand world: Rapier sets holding a rigid sandbox, cohesive grains and a kinematic tool,
//! and one `step`. Each other job has its own module: building the sets ([`builder`]), the
//! per-grain columns (`grains`), the activity window that makes whole experiments affordable
//! (`activity`), cohesion forces (`forces`), loose sand pressed by the tool's face (`press`),
//! snapshots (`snapshot`), the counters (`stats`),
//! the scene helpers shared with the controller ([`workspace`]) and small worlds for tests
//! ([`fixtures`]).

mod activity;
pub mod builder;
pub mod fixtures;
mod forces;
mod grains;
mod press;
mod snapshot;
mod stats;
pub mod workspace;

pub use builder::WorldBuilder;
pub use stats::{RapierStages, WorldStats};
pub use workspace::{check_workspace_reachable, home_position_m, sandbox_view, tool_reach_m};

use crate::cohesion::NeighbourGrid;
use crate::error::{SimError, invalid};
use crate::init;
use crate::material::{SandMaterial, SimConfig};
use crate::tool::{ToolCommand, ToolLimits, ToolPose, ToolShape, ToolState};
use crate::truth::{GrainCount, Heightmap};
use crate::view::{GrainsView, SandboxView, SceneView};
use grains::Grains;
use rapier3d::prelude::*;
use sandservo_scenes::Scene;

/// What one step did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepInfo {
    /// Simulated time after the step, seconds.
    pub time_s: f64,
    /// Dynamic grains during the step.
    pub dynamic_grains: usize,
    /// Whether the physics pipeline ran.
    pub physics: bool,
}

/// Friction of the tool (3D-printed plastic; kinetic sand does not stick to it).
const TOOL_FRICTION: Real = 0.1;

/// A kinetic-sand world.
pub struct SandWorld {
    physics: PhysicsWorld,
    material: SandMaterial,
    config: SimConfig,
    sandbox: SandboxView,
    base_yaw_rad: f64,
    grains: Grains,
    tool_shape: ToolShape,
    tool_limits: ToolLimits,
    tool: ToolState,
    tool_body: RigidBodyHandle,
    time_s: f64,
    grid: NeighbourGrid,
    /// Whether a grain moved since the grid was built (steps without physics reuse it).
    grid_stale: bool,
    /// Whether the bed has had its damped consolidation ([`SimConfig::consolidation_s`]).
    consolidated: bool,
    stats: WorldStats,
}

impl std::fmt::Debug for SandWorld {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SandWorld")
            .field("grains", &self.grains.len())
            .field("time_s", &self.time_s)
            .field("tool", &self.tool.position_m)
            .finish_non_exhaustive()
    }
}

impl SandWorld {
    /// Builds the scene's sandbox and initial sand with the default [`SimConfig`], lets the
    /// sand settle, and parks the tool above the home pixel.
    pub fn from_scene(scene: &Scene) -> Result<SandWorld, SimError> {
        SandWorld::with_config(scene, SimConfig::default())
    }

    /// As [`SandWorld::from_scene`], with explicit solver and speed settings.
    pub fn with_config(scene: &Scene, config: SimConfig) -> Result<SandWorld, SimError> {
        let mut world = SandWorld::unsettled(scene, config)?;
        let settle = world.config.settle_time_s;
        world.settle(settle, settle)?;
        Ok(world)
    }

    /// The scene's world as [`with_config`](Self::with_config) builds it, before it settles:
    /// the grains where they are rained from. Restoring a snapshot of a settled world of the
    /// same scene into it skips the settling (a set-up shared by several runs).
    pub fn unsettled(scene: &Scene, config: SimConfig) -> Result<SandWorld, SimError> {
        check_workspace_reachable(scene, &ToolShape::default())?;
        let material = SandMaterial::from_spec(&scene.material)?;
        init::check_grain_budget(
            &scene.initial,
            material.grain_radius_m,
            scene.sandbox.inner_size_m,
        )?;
        let camera = crate::camera::Camera::from_spec(&scene.camera)
            .map_err(|e| invalid("camera", e.to_string()))?;
        let centers = init::grain_centers(
            &scene.initial,
            Some(&camera),
            material.grain_radius_m,
            scene.sandbox.inner_size_m,
            scene.seed,
        )?;
        let tool_start = home_position_m(scene)?;
        SandWorld::builder(material, sandbox_view(scene)?, &centers)
            .config(config)
            .base_yaw_rad(scene.robot.base_yaw_rad)
            .seed(scene.seed)
            .tool_start_m(tool_start)
            .surface(scene.initial.surface())
            .build()
    }

    /// The material.
    pub fn material(&self) -> &SandMaterial {
        &self.material
    }

    /// The solver and speed settings.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// Replaces the solver and speed settings (e.g. to switch the activity window off).
    pub fn set_config(&mut self, config: SimConfig) -> Result<(), SimError> {
        config.validate()?;
        let ip = &mut self.physics.integration_parameters;
        ip.dt = config.dt_s as Real;
        ip.num_solver_iterations = config.solver_iterations;
        ip.length_unit =
            (2.0 * self.material.grain_radius_m * config.length_unit_diameters) as Real;
        ip.contact_softness = SpringCoefficients::new(
            config.contact_natural_frequency_hz as Real,
            config.contact_damping_ratio as Real,
        );
        ip.static_contact_softness = SpringCoefficients::new(
            2.0 * config.contact_natural_frequency_hz as Real,
            config.contact_damping_ratio as Real,
        );
        self.config = config;
        Ok(())
    }

    /// Simulated time, seconds.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Rapier's own stage timings (profiling only). While they are enabled (the default), each
    /// step's split is summed into [`WorldStats::rapier_stages`].
    #[doc(hidden)]
    pub fn rapier_counters(&mut self) -> &mut rapier3d::counters::Counters {
        &mut self.physics.physics_pipeline.counters
    }

    /// Counters.
    pub fn stats(&self) -> WorldStats {
        self.stats
    }

    /// Number of grains.
    pub fn grain_count(&self) -> usize {
        self.grains.len()
    }

    /// Number of grains currently dynamic.
    pub fn dynamic_grains(&self) -> usize {
        self.grains.dynamic_count()
    }

    /// Which grains lie in loose sand (ground truth: the renderer draws them crumbly; a tap
    /// presses those under the tool's face), in the order of [`SandWorld::grain_centers_m`].
    pub fn loose_flags(&self) -> &[bool] {
        self.grains.loose_flags()
    }

    /// Grain centres, world metres (ground truth: metrics only).
    pub fn grain_centers_m(&self) -> &[[f32; 3]] {
        self.grains.centers_m()
    }

    /// The tool geometry.
    pub fn tool_shape(&self) -> &ToolShape {
        &self.tool_shape
    }

    /// The tool's kinematic state in the world.
    pub fn tool_state(&self) -> &ToolState {
        &self.tool
    }

    /// The tool pose in the robot base frame, as the arm reports it.
    pub fn tool_pose(&self) -> ToolPose {
        self.tool.pose_in_base(self.base_yaw_rad)
    }

    /// Yaw of the robot base in the world, radians.
    pub fn base_yaw_rad(&self) -> f64 {
        self.base_yaw_rad
    }

    /// The sandbox.
    pub fn sandbox(&self) -> SandboxView {
        self.sandbox
    }

    /// Sets the velocity command (robot base frame), held until the next one. A non-finite
    /// command stops the tool and is rejected.
    pub fn set_command(&mut self, command: ToolCommand) -> Result<(), SimError> {
        if let Err(e) = command.check_finite() {
            self.stop_tool();
            return Err(e);
        }
        self.tool.command = command;
        self.tool.since_command_s = 0.0;
        Ok(())
    }

    /// Zeroes the command and the tool's velocity.
    pub fn stop_tool(&mut self) {
        self.tool.command = ToolCommand::STOP;
        self.tool.velocity_m_per_s = [0.0; 3];
        self.tool.yaw_rate_rad_per_s = 0.0;
    }

    /// Teleports the tool (tool centre point, world metres; yaw in the world) and stops it.
    /// For scene set-up and tests; the controller moves the tool with commands.
    pub fn place_tool(&mut self, position_m: [f64; 3], yaw_rad: f64) -> Result<(), SimError> {
        if position_m.iter().any(|v| !v.is_finite()) || !yaw_rad.is_finite() {
            return Err(invalid("tool pose", "must be finite"));
        }
        self.tool.position_m = self.clamp_tool(position_m);
        self.tool.yaw_rad = yaw_rad;
        self.stop_tool();
        let pose = tool_pose_world(&self.tool);
        if let Some(b) = self.physics.bodies.get_mut(self.tool_body) {
            b.set_position(pose, true);
        }
        Ok(())
    }

    /// How far from the box centre the tool centre point may go, `[|x|, |y|]` world metres
    /// ([`tool_reach_m`]).
    pub fn tool_reach_m(&self) -> [f64; 2] {
        tool_reach_m(self.sandbox.inner_size_m.map(f64::from), &self.tool_shape)
    }

    /// The tool centre point may not go under the floor or through the walls (the arm's
    /// workspace limits around the box).
    fn clamp_tool(&self, p: [f64; 3]) -> [f64; 3] {
        let [hx, hy] = self.tool_reach_m();
        [
            p[0].clamp(-hx, hx),
            p[1].clamp(-hy, hy),
            p[2].clamp(0.0, 1.0),
        ]
    }

    /// Advances the world by one step of `dt_s` with the held command.
    pub fn step(&mut self) -> StepInfo {
        let dt = self.config.dt_s;
        let mut next = self.tool.advanced(&self.tool_limits, self.base_yaw_rad, dt);
        // At a workspace limit the tool stops along that axis.
        let clamped = self.clamp_tool(next.position_m);
        for ((v, p), c) in next
            .velocity_m_per_s
            .iter_mut()
            .zip(&next.position_m)
            .zip(clamped)
        {
            if (c - p).abs() > 0.0 {
                *v = 0.0;
            }
        }
        next.position_m = clamped;
        let t0 = std::time::Instant::now();
        if self.grid_stale {
            let cell = self.grid_cell_m();
            self.grid.rebuild(self.grains.centers_m(), cell);
            self.grid_stale = false;
        }
        let shell = self.update_activity(&next);
        self.apply_shell(&shell);
        self.stats.activity_wall_s += t0.elapsed().as_secs_f64();
        let dynamic = self.dynamic_grains();
        let pose = tool_pose_world(&next);
        let physics = dynamic > 0;
        if physics {
            let t0 = std::time::Instant::now();
            self.apply_cohesion();
            self.stats.cohesion_wall_s += t0.elapsed().as_secs_f64();
            if let Some(b) = self.physics.bodies.get_mut(self.tool_body) {
                b.set_next_kinematic_position(pose);
            }
            let t0 = std::time::Instant::now();
            self.physics.step();
            self.stats.rapier_wall_s += t0.elapsed().as_secs_f64();
            let counters = &self.physics.physics_pipeline.counters;
            if counters.enabled() {
                self.stats.rapier_stages.add(counters);
            }
            self.refresh_dynamic_state();
            self.grid_stale = true;
            self.stats.physics_steps += 1;
            self.stats.dynamic_grain_steps += dynamic as u64;
        } else {
            if let Some(b) = self.physics.bodies.get_mut(self.tool_body) {
                b.set_position(pose, false);
            }
            self.stats.kinematic_steps += 1;
        }
        self.tool = next;
        if self.grains.loose_count() > 0 {
            let t0 = std::time::Instant::now();
            self.press_under_tool();
            self.stats.press_wall_s += t0.elapsed().as_secs_f64();
        }
        self.time_s += dt;
        StepInfo {
            time_s: self.time_s,
            dynamic_grains: dynamic,
            physics,
        }
    }

    /// Steps for `duration_s` of simulated time with the held command.
    pub fn step_for(&mut self, duration_s: f64) {
        let n = (duration_s / self.config.dt_s).round().max(0.0) as u64;
        for _ in 0..n {
            self.step();
        }
    }

    /// Whether no dynamic grain moves faster than the settle speed.
    pub fn is_settled(&self) -> bool {
        let v = self.config.settle_speed_m_per_s as f32;
        self.grains
            .speeds_m_per_s()
            .iter()
            .zip(self.grains.dynamic_flags())
            .all(|(s, d)| !*d || *s < v)
    }

    /// Lets the sand come to rest with the tool stopped: every grain dynamic, at least
    /// `min_s` and at most `max_s` simulated seconds, then (activity window on) freezes all.
    /// A fresh world's first settling is preceded by its damped consolidation
    /// ([`SimConfig::consolidation_s`], when enabled), which the bounds do not count.
    /// Returns the simulated time spent, consolidation included.
    pub fn settle(&mut self, min_s: f64, max_s: f64) -> Result<f64, SimError> {
        if !(min_s.is_finite() && max_s.is_finite() && min_s >= 0.0 && max_s >= min_s) {
            return Err(invalid(
                "settle",
                format!("bad time bounds [{min_s}, {max_s}]"),
            ));
        }
        self.stop_tool();
        for i in 0..self.grains.len() {
            self.set_dynamic(i, true);
        }
        let start = self.time_s;
        let saved = self.config.all_dynamic;
        self.config.all_dynamic = true;
        if !self.consolidated
            && let Err(e) = self.consolidate()
        {
            self.config.all_dynamic = saved;
            return Err(e);
        }
        let start_undamped = self.time_s;
        let mut watch = crate::watch::Watch::new("settling the bed", max_s);
        while self.time_s - start_undamped < max_s {
            self.step();
            if self.time_s - start_undamped >= min_s && self.is_settled() {
                break;
            }
            if let Err(e) = watch.check(self.grains.len(), self.time_s - start_undamped) {
                self.config.all_dynamic = saved;
                return Err(e);
            }
        }
        self.config.all_dynamic = saved;
        if !saved {
            for i in 0..self.grains.len() {
                self.set_dynamic(i, false);
            }
        }
        Ok(self.time_s - start)
    }

    /// The fresh bed's damped consolidation (every grain dynamic; see
    /// [`SimConfig::consolidation_damping_per_s`]); grains are undamped afterwards. Only
    /// cohesive sand: without bridges nothing snaps, and damped dry grains come to rest
    /// jammed (a dry 4 cm cut wall then slumps 3.3 mm instead of 15 mm).
    fn consolidate(&mut self) -> Result<(), SimError> {
        self.consolidated = true;
        let damping = self.config.consolidation_damping_per_s as Real;
        if !self.material.cohesion || damping <= 0.0 || self.config.consolidation_s <= 0.0 {
            return Ok(());
        }
        self.set_grain_damping(damping);
        let start = self.time_s;
        let mut watch =
            crate::watch::Watch::new("consolidating the bed", self.config.consolidation_s);
        while self.time_s - start < self.config.consolidation_s {
            self.step();
            if let Err(e) = watch.check(self.grains.len(), self.time_s - start) {
                self.set_grain_damping(0.0);
                return Err(e);
            }
        }
        self.set_grain_damping(0.0);
        Ok(())
    }

    fn set_grain_damping(&mut self, damping_per_s: Real) {
        for i in 0..self.grains.len() {
            if let Some(b) = self.physics.bodies.get_mut(self.grains.body(i)) {
                b.set_linear_damping(damping_per_s);
            }
        }
    }

    /// With the tool still, steps until the dynamic grains have come to rest and been frozen by
    /// the activity window (or `max_s` passes): how an action ends early once nothing moves.
    /// Returns the simulated time spent.
    /// Stops (an error naming it) when the sand outgrows the memory bound ([`crate::watch`]).
    pub fn settle_local(&mut self, max_s: f64) -> Result<f64, SimError> {
        let start = self.time_s;
        let mut watch = crate::watch::Watch::new("letting the sand come to rest", max_s);
        while self.time_s - start < max_s {
            let info = self.step();
            if !info.physics || (self.config.all_dynamic && self.is_settled()) {
                break;
            }
            watch.check(self.grains.len(), self.time_s - start)?;
        }
        Ok(self.time_s - start)
    }

    fn refresh_dynamic_state(&mut self) {
        for i in 0..self.grains.len() {
            if !self.grains.is_dynamic(i) {
                continue;
            }
            if let Some(b) = self.physics.bodies.get(self.grains.body(i)) {
                let t = b.translation();
                self.grains
                    .set_state(i, [t.x, t.y, t.z], b.linvel().length());
            }
        }
    }

    /// Cuts the sand like a blade: removes every grain whose centre lies in the rectangle
    /// (world metres, any height). Returns how many were removed. Grain accounting counts only
    /// the grains that remain.
    pub fn cut_region(&mut self, x_m: [f64; 2], y_m: [f64; 2]) -> usize {
        let centers = self.grains.centers_m().to_vec();
        let inside = |i: usize| {
            let (x, y) = (f64::from(centers[i][0]), f64::from(centers[i][1]));
            x >= x_m[0] && x <= x_m[1] && y >= y_m[0] && y <= y_m[1]
        };
        for i in (0..self.grains.len()).filter(|&i| inside(i)) {
            self.physics
                .remove_body_with_colliders(self.grains.body(i), true);
        }
        self.grid_stale = true;
        self.grains.retain(|i| !inside(i))
    }

    /// What the camera sees.
    pub fn view(&self) -> SceneView<'_> {
        SceneView {
            grains: GrainsView {
                centers_m: self.grains.centers_m(),
                radius_m: self.material.grain_radius_m as f32,
                albedo: self.grains.albedo(),
                loose: self.grains.loose_flags(),
            },
            sandbox: self.sandbox,
            tool: self.tool.boxes(&self.tool_shape),
        }
    }

    /// Ground truth: the heightmap of the sand's top over the box floor.
    pub fn heightmap(&self, cell_m: f64) -> Heightmap {
        Heightmap::from_grains(
            self.grains.centers_m(),
            self.material.grain_radius_m,
            self.sandbox.inner_size_m.map(f64::from),
            cell_m,
        )
    }

    /// Ground truth: grains in the box, and grains lost (outside it or under the floor).
    pub fn grains_accounting(&self) -> GrainCount {
        let hx = self.sandbox.inner_size_m[0] / 2.0 + 1e-4;
        let hy = self.sandbox.inner_size_m[1] / 2.0 + 1e-4;
        let r = self.material.grain_radius_m as f32;
        let lost = self
            .grains
            .centers_m()
            .iter()
            .filter(|c| {
                c.iter().any(|v| !v.is_finite())
                    || c[0].abs() > hx
                    || c[1].abs() > hy
                    || c[2] < 0.5 * r
                    || c[2] > 1.0
            })
            .count();
        GrainCount {
            total: self.grains.len(),
            lost,
        }
    }
}

#[inline]
fn dist2(a: &[f32; 3], b: &[f32; 3]) -> f32 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)
}

fn tool_pose_world(s: &ToolState) -> Pose {
    Pose::from_parts(
        Vector::new(
            s.position_m[0] as f32,
            s.position_m[1] as f32,
            s.position_m[2] as f32,
        ),
        Rotation::from_rotation_z(s.yaw_rad as f32),
    )
}
