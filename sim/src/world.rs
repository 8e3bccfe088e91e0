//! The sand world: Rapier sets holding a rigid sandbox, cohesive grains and a kinematic tool,
//! one `step`, and the activity window that makes whole experiments affordable.
//!
//! Activity window: the whole pile is one Rapier island, so sleeping never helps during a
//! push. Instead, a grain is dynamic only while it lies within a margin of the tool (current
//! and next pose), or while it still moves; a slow grain outside the window is switched to
//! fixed, and a fast grain wakes its frozen neighbours so that slides propagate. The margin is
//! wide ahead of and beside a travelling (or turning, or descending) tool, where a push's
//! compression front runs, and shallow below it, behind it and around a still or rising tool,
//! where it can reach nothing soon. When no grain is dynamic (the tool in free air, the sand
//! at rest) no physics runs at all: the tool is moved kinematically.

use crate::cohesion::{NeighbourGrid, bridge_force_n};
use crate::error::{SimError, invalid};
use crate::init;
use crate::material::{GRAVITY_M_PER_S2, SandMaterial, SimConfig};
use crate::tool::{ToolCommand, ToolLimits, ToolPose, ToolShape, ToolState};
use crate::truth::{GrainCount, Heightmap};
use crate::view::{GrainsView, SandboxView, SceneView};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;
use sandservo_scenes::Scene;
use std::path::Path;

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
}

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

/// Everything mutable in a world, serialised bit-exactly by [`SandWorld::save_snapshot`].
#[derive(serde::Serialize, serde::Deserialize)]
struct SnapshotData {
    version: u32,
    physics: PhysicsWorld,
    grains: Vec<RigidBodyHandle>,
    colliders: Vec<ColliderHandle>,
    tool_body: RigidBodyHandle,
    dynamic: Vec<bool>,
    tool: ToolState,
    time_s: f64,
    stats: WorldStats,
}

const SNAPSHOT_VERSION: u32 = 2;

/// Friction of the tool (3D-printed plastic; kinetic sand does not stick to it). Overridable
/// for calibration with `SANDSERVO_TOOL_FRICTION`.
const TOOL_FRICTION: Real = 0.1;

/// A kinetic-sand world.
pub struct SandWorld {
    physics: PhysicsWorld,
    material: SandMaterial,
    config: SimConfig,
    sandbox: SandboxView,
    base_yaw_rad: f64,
    grains: Vec<RigidBodyHandle>,
    colliders: Vec<ColliderHandle>,
    dynamic: Vec<bool>,
    /// Whether a grain's collider takes part in collision detection: dynamic grains and the
    /// frozen grains within reach of one (the shell); deeper frozen grains are switched off so
    /// that Rapier's narrow phase does not walk their ~40k resting pairs every step.
    enabled: Vec<bool>,
    centers: Vec<[f32; 3]>,
    speeds: Vec<f32>,
    albedo: Vec<f32>,
    tool_shape: ToolShape,
    tool_limits: ToolLimits,
    tool: ToolState,
    tool_body: RigidBodyHandle,
    time_s: f64,
    grid: NeighbourGrid,
    /// Whether a grain moved since the grid was built (steps without physics reuse it).
    grid_stale: bool,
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
        check_workspace_reachable(scene, &ToolShape::default())?;
        let material = SandMaterial::from_spec(&scene.material)?;
        let centers = init::grain_centers(
            &scene.initial,
            material.grain_radius_m,
            scene.sandbox.inner_size_m,
            scene.seed,
        );
        let tool_start = home_position_m(scene)?;
        let mut world = SandWorld::from_parts(
            material,
            config,
            sandbox_view(scene)?,
            scene.robot.base_yaw_rad,
            &centers,
            scene.seed,
            ToolShape::default(),
            ToolLimits::default(),
            tool_start,
        )?;
        let settle = world.config.settle_time_s;
        world.settle(settle, settle)?;
        Ok(world)
    }

    /// Builds a world from explicit grain centres (no settling). The tool starts at
    /// `tool_start_m` (tool centre point, world metres) with yaw 0.
    #[allow(clippy::too_many_arguments)]
    pub fn from_parts(
        material: SandMaterial,
        config: SimConfig,
        sandbox: SandboxView,
        base_yaw_rad: f64,
        centers_m: &[[f64; 3]],
        seed: u64,
        tool_shape: ToolShape,
        tool_limits: ToolLimits,
        tool_start_m: [f64; 3],
    ) -> Result<SandWorld, SimError> {
        material.validate()?;
        config.validate()?;
        tool_shape.validate()?;
        if !base_yaw_rad.is_finite() {
            return Err(invalid("robot.base_yaw_rad", "must be finite"));
        }
        let [lx, ly] = sandbox.inner_size_m.map(f64::from);
        let r = material.grain_radius_m;
        for (i, c) in centers_m.iter().enumerate() {
            if c.iter().any(|v| !v.is_finite())
                || c[0].abs() > lx / 2.0 - r * 0.99
                || c[1].abs() > ly / 2.0 - r * 0.99
                || c[2] < r * 0.99
            {
                return Err(invalid(
                    "initial",
                    format!("grain {i} at {c:?} does not fit in the {lx} x {ly} m box"),
                ));
            }
        }
        if tool_start_m.iter().any(|v| !v.is_finite()) {
            return Err(invalid("tool start", "must be finite"));
        }

        let mut physics = PhysicsWorld::new();
        physics.gravity = Vector::new(0.0, 0.0, -GRAVITY_M_PER_S2 as f32);

        // The sandbox: one fixed body, a thick floor under z = 0 and four walls around it.
        let sb = sandbox;
        let (hx, hy) = (sb.inner_size_m[0] / 2.0, sb.inner_size_m[1] / 2.0);
        let (t, h) = (sb.wall_thickness_m, sb.wall_height_m);
        let floor_t = 0.02f32;
        let box_body = physics.insert_body(RigidBodyBuilder::fixed());
        let mut add_box = |center: [f32; 3], half: [f32; 3]| {
            let c = ColliderBuilder::cuboid(half[0], half[1], half[2])
                .translation(Vector::new(center[0], center[1], center[2]))
                .friction(material.friction as Real)
                .restitution(0.0);
            physics
                .colliders
                .insert_with_parent(c, box_body, &mut physics.bodies);
        };
        add_box([0.0, 0.0, -floor_t / 2.0], [hx + t, hy + t, floor_t / 2.0]);
        add_box([hx + t / 2.0, 0.0, h / 2.0], [t / 2.0, hy + t, h / 2.0]);
        add_box([-hx - t / 2.0, 0.0, h / 2.0], [t / 2.0, hy + t, h / 2.0]);
        add_box([0.0, hy + t / 2.0, h / 2.0], [hx + t, t / 2.0, h / 2.0]);
        add_box([0.0, -hy - t / 2.0, h / 2.0], [hx + t, t / 2.0, h / 2.0]);

        // The grains: dynamic balls with locked rotations (rolling resistance).
        let mut grains = Vec::with_capacity(centers_m.len());
        let mut colliders = Vec::with_capacity(centers_m.len());
        for c in centers_m {
            let body = RigidBodyBuilder::dynamic()
                .translation(Vector::new(c[0] as f32, c[1] as f32, c[2] as f32))
                .lock_rotations()
                .can_sleep(false);
            let collider = ColliderBuilder::ball(r as Real)
                .density(material.grain_density_kg_per_m3 as Real)
                .friction(material.friction as Real)
                .restitution(0.0);
            let (handle, collider) = physics.insert(body, collider);
            grains.push(handle);
            colliders.push(collider);
        }

        // The tool: a kinematic body carrying the tip and handle boxes.
        let tool = ToolState {
            position_m: tool_start_m,
            ..ToolState::default()
        };
        let tool_body = physics
            .insert_body(RigidBodyBuilder::kinematic_position_based().pose(tool_pose_world(&tool)));
        for (center, half, pitch, _) in tool_shape.local_boxes() {
            let c = ColliderBuilder::cuboid(half[0] as Real, half[1] as Real, half[2] as Real)
                .position(Pose::from_parts(
                    Vector::new(center[0] as f32, center[1] as f32, center[2] as f32),
                    Rotation::from_rotation_y(pitch as f32),
                ))
                .friction(TOOL_FRICTION)
                .restitution(0.0);
            physics
                .colliders
                .insert_with_parent(c, tool_body, &mut physics.bodies);
        }

        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x616c_6265_646f);
        let albedo = (0..centers_m.len())
            .map(|_| rng.random_range(0.80f32..1.12))
            .collect();
        let n = centers_m.len();
        let mut world = SandWorld {
            physics,
            material,
            config: config.clone(),
            sandbox,
            base_yaw_rad,
            grains,
            colliders,
            dynamic: vec![true; n],
            enabled: vec![true; n],
            centers: centers_m
                .iter()
                .map(|c| [c[0] as f32, c[1] as f32, c[2] as f32])
                .collect(),
            speeds: vec![0.0; n],
            albedo,
            tool_shape,
            tool_limits,
            tool,
            tool_body,
            time_s: 0.0,
            grid: NeighbourGrid::default(),
            grid_stale: true,
            stats: WorldStats::default(),
        };
        world.set_config(config)?;
        Ok(world)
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

    /// Rapier's own stage timings (profiling only).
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
        self.dynamic.iter().filter(|d| **d).count()
    }

    /// Grain centres, world metres (ground truth: metrics only).
    pub fn grain_centers_m(&self) -> &[[f32; 3]] {
        &self.centers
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
            self.grid.rebuild(&self.centers, cell);
            self.grid_stale = false;
        }
        self.update_activity(&next);
        self.update_shell();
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
        self.speeds
            .iter()
            .zip(&self.dynamic)
            .all(|(s, d)| !*d || *s < v)
    }

    /// Lets the sand come to rest with the tool stopped: every grain dynamic, at least
    /// `min_s` and at most `max_s` simulated seconds, then (activity window on) freezes all.
    /// Returns the simulated time spent.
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
        while self.time_s - start < max_s {
            self.step();
            if self.time_s - start >= min_s && self.is_settled() {
                break;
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

    /// With the tool still, steps until the dynamic grains have come to rest and been frozen by
    /// the activity window (or `max_s` passes): how an action ends early once nothing moves.
    /// Returns the simulated time spent.
    pub fn settle_local(&mut self, max_s: f64) -> f64 {
        let start = self.time_s;
        while self.time_s - start < max_s {
            let info = self.step();
            if !info.physics || (self.config.all_dynamic && self.is_settled()) {
                break;
            }
        }
        self.time_s - start
    }

    fn set_dynamic(&mut self, i: usize, on: bool) {
        if self.dynamic[i] == on {
            return;
        }
        if let Some(b) = self.physics.bodies.get_mut(self.grains[i]) {
            if on {
                b.set_body_type(RigidBodyType::Dynamic, true);
            } else {
                b.set_linvel(Vector::ZERO, false);
                b.set_body_type(RigidBodyType::Fixed, false);
            }
        }
        self.dynamic[i] = on;
        self.speeds[i] = 0.0;
    }

    /// The tool's boxes at `state` as (centre, world-to-box rotation, half extents): what the
    /// activity window measures distances to.
    fn tool_frames(&self, state: &ToolState) -> Vec<([f32; 3], Rotation, [f32; 3])> {
        state
            .boxes(&self.tool_shape)
            .iter()
            .map(|b| {
                let q = b.rotation_xyzw;
                let rot = Rotation::from_xyzw(q[0], q[1], q[2], q[3]);
                (b.center_m, rot.inverse(), b.half_extents_m)
            })
            .collect()
    }

    fn update_activity(&mut self, next: &ToolState) {
        if self.config.all_dynamic {
            for i in 0..self.grains.len() {
                self.set_dynamic(i, true);
            }
            return;
        }
        let m = self.config.activity_margin_m as f32;
        // The next pose is one step (< 2 mm) from the current one: the margin covers the sweep.
        let frames = self.tool_frames(next);
        // Hysteresis against flicker at the window's edge while the tool moves; a still tool
        // (an action's end, settling) lets grains freeze as soon as they leave the window.
        let v = next.velocity_m_per_s;
        let tool_moving = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt() > 1e-3;
        let keep = if tool_moving { 1.5 * m } else { m };
        let below_scale = m / (self.config.activity_margin_below_m as f32).max(1e-4);
        let trailing_scale = m / (self.config.activity_margin_trailing_m as f32).max(1e-4);
        // Horizontal direction of travel; `None` while the tool travels no faster than 1 mm/s
        // horizontally (everything around it is then "behind" unless it comes down: a tool
        // pressing into sand displaces it sideways). A turning tool sweeps all around.
        let vxy = (v[0] * v[0] + v[1] * v[1]).sqrt();
        let sweeping = next.yaw_rate_rad_per_s.abs() > 1e-3 || (vxy <= 1e-3 && v[2] < -1e-3);
        let travel = (vxy > 1e-3).then(|| [(v[0] / vxy) as f32, (v[1] / vxy) as f32]);
        // Per box: how far its back face lies behind its centre along the travel direction.
        let back_reach: Vec<f32> = frames
            .iter()
            .map(|(_, to_box, half)| {
                travel.map_or(0.0, |u| {
                    let b = (*to_box * Vector::new(u[0], u[1], 0.0)).abs();
                    b.x * half[0] + b.y * half[1] + b.z * half[2]
                })
            })
            .collect();
        // Distance from a grain centre to the nearest tool box (0 inside), scaled so that the
        // window's edge is at distance `m` in every direction, metres.
        let distance = |p: &[f32; 3]| {
            frames
                .iter()
                .zip(&back_reach)
                .map(|((c, to_box, half), reach)| {
                    let w = Vector::new(p[0] - c[0], p[1] - c[1], p[2] - c[2]);
                    let local = *to_box * w;
                    // Behind the box's back face (or anywhere around a box that does not
                    // travel horizontally) the tool cannot reach a grain soon: the shallow
                    // trailing margin applies.
                    let trailing =
                        !sweeping && travel.is_none_or(|u| w.x * u[0] + w.y * u[1] < -reach);
                    let side = if trailing { trailing_scale } else { 1.0 };
                    // Below a box the tool can only come down on a grain, at most v̄_z per
                    // step, so the window reaches less far: the vertical gap counts scaled up.
                    let below = local.z < -half[2];
                    let out = Vector::new(
                        (local.x.abs() - half[0]).max(0.0) * side,
                        (local.y.abs() - half[1]).max(0.0) * side,
                        (local.z.abs() - half[2]).max(0.0)
                            * if below { below_scale.max(side) } else { side },
                    );
                    out.length()
                })
                .fold(f32::MAX, f32::min)
        };
        // A frozen grain outside the boxes' bounding box grown by the margin cannot be within
        // the margin: skip the exact distance for the (many) far ones.
        let mut lo = [f32::MAX; 3];
        let mut hi = [f32::MIN; 3];
        for (c, to_box, half) in &frames {
            let m3 = Mat3::from_quat(to_box.inverse());
            for a in 0..3 {
                let row = m3.row(a);
                let ext = row.x.abs() * half[0] + row.y.abs() * half[1] + row.z.abs() * half[2];
                lo[a] = lo[a].min(c[a] - ext - m);
                hi[a] = hi[a].max(c[a] + ext + m);
            }
        }
        let freeze_v = self.config.freeze_speed_m_per_s as f32;
        let wake_v = self.config.wake_speed_m_per_s as f32;
        for i in 0..self.grains.len() {
            let p = &self.centers[i];
            if !self.dynamic[i] && (0..3).any(|a| p[a] < lo[a] || p[a] > hi[a]) {
                continue;
            }
            let d = distance(p);
            if d < m {
                self.set_dynamic(i, true);
            } else if self.dynamic[i] && self.speeds[i] < freeze_v && d > keep {
                self.set_dynamic(i, false);
            }
        }
        // Wake frozen grains next to fast grains (slides propagate) and frozen grains that a
        // dynamic grain presses into (a compression front propagates: a frozen grain is a rigid
        // obstacle only while nothing loads it).
        let r = self.material.grain_radius_m as f32;
        let reach2 = (2.0 * r + self.material.cohesion_gap_m() as f32 + 0.2 * r).powi(2);
        let pressed2 = (2.0 * r * (1.0 - self.config.wake_overlap_ratio as f32)).powi(2);
        let mut to_wake = Vec::new();
        for i in 0..self.grains.len() {
            if !self.dynamic[i] {
                continue;
            }
            let fast = self.speeds[i] > wake_v;
            let p = self.centers[i];
            self.grid.for_each_near(&p, |j| {
                if !self.dynamic[j] {
                    let d2 = dist2(&p, &self.centers[j]);
                    if (fast && d2 < reach2) || d2 < pressed2 {
                        to_wake.push(j);
                    }
                }
            });
        }
        for j in to_wake {
            self.set_dynamic(j, true);
        }
    }

    /// Cell of the neighbour grid: wider than the cohesion range, the wake reach and the shell.
    fn grid_cell_m(&self) -> f32 {
        let r = self.material.grain_radius_m as f32;
        (2.0 * r + self.material.cohesion_gap_m() as f32).max(3.0 * r)
    }

    /// Enables the colliders of dynamic grains and of frozen grains within reach of one
    /// (centre distance < 3 r: contact plus more than a step's travel), disables the rest.
    /// Uses the grid built at the start of the step.
    fn update_shell(&mut self) {
        let n = self.grains.len();
        let mut want = self.dynamic.clone();
        if self.config.all_dynamic {
            want.iter_mut().for_each(|w| *w = true);
        } else {
            let reach2 = (3.0 * self.material.grain_radius_m as f32).powi(2);
            for i in 0..n {
                if !self.dynamic[i] {
                    continue;
                }
                let p = self.centers[i];
                self.grid.for_each_near(&p, |j| {
                    if dist2(&p, &self.centers[j]) < reach2 {
                        want[j] = true;
                    }
                });
            }
        }
        for ((&w, enabled), &handle) in want.iter().zip(&mut self.enabled).zip(&self.colliders) {
            if w != *enabled {
                if let Some(c) = self.physics.colliders.get_mut(handle) {
                    c.set_enabled(w);
                }
                *enabled = w;
            }
        }
    }

    /// Grains whose colliders currently take part in collision detection.
    pub fn enabled_grains(&self) -> usize {
        self.enabled.iter().filter(|e| **e).count()
    }

    /// Resets the grains' forces and applies the liquid-bridge cohesion to dynamic grains.
    fn apply_cohesion(&mut self) {
        let f_c = self.material.cohesion_force_n() as f32;
        let r = self.material.grain_radius_m as f32;
        let gap = self.material.cohesion_gap_m() as f32;
        let need_forces = f_c > 0.0;
        let reach2 = (2.0 * r + gap).powi(2);
        for i in 0..self.grains.len() {
            if !self.dynamic[i] {
                continue;
            }
            let mut f = [0.0f32; 3];
            if need_forces {
                let p = self.centers[i];
                let centers = &self.centers;
                self.grid.for_each_near(&p, |j| {
                    if j == i {
                        return;
                    }
                    let q = centers[j];
                    let d2 = dist2(&p, &q);
                    if d2 >= reach2 || d2 <= 0.0 {
                        return;
                    }
                    let d = d2.sqrt();
                    let mag = bridge_force_n(d, r, gap, f_c);
                    for a in 0..3 {
                        f[a] += mag * (q[a] - p[a]) / d;
                    }
                });
            }
            if let Some(b) = self.physics.bodies.get_mut(self.grains[i]) {
                b.reset_forces(false);
                if need_forces {
                    b.add_force(Vector::new(f[0], f[1], f[2]), false);
                }
            }
        }
    }

    fn refresh_dynamic_state(&mut self) {
        for i in 0..self.grains.len() {
            if !self.dynamic[i] {
                continue;
            }
            if let Some(b) = self.physics.bodies.get(self.grains[i]) {
                let t = b.translation();
                self.centers[i] = [t.x, t.y, t.z];
                self.speeds[i] = b.linvel().length();
            }
        }
    }

    /// Cuts the sand like a blade: removes every grain whose centre lies in the rectangle
    /// (world metres, any height). Returns how many were removed. Grain accounting counts only
    /// the grains that remain.
    pub fn cut_region(&mut self, x_m: [f64; 2], y_m: [f64; 2]) -> usize {
        let mut keep = Vec::with_capacity(self.grains.len());
        let mut removed = 0;
        for i in 0..self.grains.len() {
            let c = self.centers[i];
            let (x, y) = (f64::from(c[0]), f64::from(c[1]));
            if x >= x_m[0] && x <= x_m[1] && y >= y_m[0] && y <= y_m[1] {
                self.physics
                    .remove_body_with_colliders(self.grains[i], true);
                removed += 1;
            } else {
                keep.push(i);
            }
        }
        self.grains = keep.iter().map(|&i| self.grains[i]).collect();
        self.colliders = keep.iter().map(|&i| self.colliders[i]).collect();
        self.enabled = keep.iter().map(|&i| self.enabled[i]).collect();
        self.dynamic = keep.iter().map(|&i| self.dynamic[i]).collect();
        self.centers = keep.iter().map(|&i| self.centers[i]).collect();
        self.grid_stale = true;
        self.speeds = keep.iter().map(|&i| self.speeds[i]).collect();
        self.albedo = keep.iter().map(|&i| self.albedo[i]).collect();
        removed
    }

    /// What the camera sees.
    pub fn view(&self) -> SceneView<'_> {
        SceneView {
            grains: GrainsView {
                centers_m: &self.centers,
                radius_m: self.material.grain_radius_m as f32,
                albedo: &self.albedo,
            },
            sandbox: self.sandbox,
            tool: self.tool.boxes(&self.tool_shape),
        }
    }

    /// Ground truth: the heightmap of the sand's top over the box floor.
    pub fn heightmap(&self, cell_m: f64) -> Heightmap {
        Heightmap::from_grains(
            &self.centers,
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
            .centers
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
            total: self.centers.len(),
            lost,
        }
    }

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
            grains: &self.grains,
            colliders: &self.colliders,
            tool_body: self.tool_body,
            dynamic: &self.dynamic,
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
        if data.grains.len() != self.grains.len() || data.dynamic.len() != self.grains.len() {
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
        self.grains = data.grains;
        self.colliders = data.colliders;
        self.tool_body = data.tool_body;
        self.dynamic = data.dynamic;
        self.tool = data.tool;
        self.time_s = data.time_s;
        self.stats = data.stats;
        self.grid_stale = true;
        for i in 0..self.grains.len() {
            if let Some(b) = self.physics.bodies.get(self.grains[i]) {
                let t = b.translation();
                self.centers[i] = [t.x, t.y, t.z];
                self.speeds[i] = if self.dynamic[i] {
                    b.linvel().length()
                } else {
                    0.0
                };
            }
            self.enabled[i] = self
                .physics
                .colliders
                .get(self.colliders[i])
                .is_some_and(|c| c.is_enabled());
        }
        Ok(())
    }
}

#[derive(serde::Serialize)]
struct SnapshotDataRef<'a> {
    version: u32,
    physics: &'a PhysicsWorld,
    grains: &'a [RigidBodyHandle],
    colliders: &'a [ColliderHandle],
    tool_body: RigidBodyHandle,
    dynamic: &'a [bool],
    tool: ToolState,
    time_s: f64,
    stats: WorldStats,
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

/// The scene's sandbox as the renderer and world see it.
pub fn sandbox_view(scene: &Scene) -> Result<SandboxView, SimError> {
    let sb = &scene.sandbox;
    let v = SandboxView {
        inner_size_m: [sb.inner_size_m[0] as f32, sb.inner_size_m[1] as f32],
        wall_height_m: sb.wall_height_m as f32,
        wall_thickness_m: sb.wall_thickness_m as f32,
    };
    if v.inner_size_m.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
        return Err(invalid("sandbox.inner_size_m", "must be > 0"));
    }
    Ok(v)
}

/// How far from the centre of a box of `inner_size_m` the tool centre point may go,
/// `[|x|, |y|]` world metres: the inner walls less the tip's reach at any yaw (its half
/// diagonal).
pub fn tool_reach_m(inner_size_m: [f64; 2], shape: &ToolShape) -> [f64; 2] {
    let t = shape.tip_half_extents_m;
    let reach = t[0].hypot(t[1]);
    [inner_size_m[0] / 2.0 - reach, inner_size_m[1] / 2.0 - reach]
}

/// Checks that the tool can reach every pixel of the scene's workspace polygon (the paper's
/// hatched area, inside which the controller clips its actions): each vertex, seen at the
/// pushing height, must lie within [`tool_reach_m`]. The polygon's edges map to straight
/// lines on that plane and the reachable area is a rectangle, so the vertices decide. Without
/// this, a waypoint the arm cannot reach stalls a leg until its timeout.
pub fn check_workspace_reachable(scene: &Scene, shape: &ToolShape) -> Result<(), SimError> {
    let camera = crate::camera::Camera::from_spec(&scene.camera)
        .map_err(|e| invalid("camera", e.to_string()))?;
    let z = scene.robot.push_height_m;
    let [hx, hy] = tool_reach_m(scene.sandbox.inner_size_m, shape);
    // An empty polygon means the whole image.
    let (w, h) = (
        f64::from(scene.camera.width_px),
        f64::from(scene.camera.height_px),
    );
    let corners = [[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]];
    let (vertices, whole): (&[[f64; 2]], bool) = if scene.workspace_px.is_empty() {
        (&corners, true)
    } else {
        (&scene.workspace_px, false)
    };
    for (i, &[u, v]) in vertices.iter().enumerate() {
        let Some(p) = camera.unproject_to_plane(u, v, z) else {
            return Err(invalid(
                "robot.push_height_m",
                "the pushing height is not below the camera",
            ));
        };
        if p[0].abs() > hx + 1e-9 || p[1].abs() > hy + 1e-9 {
            let field = if whole {
                "workspace_px (empty: the whole image)".to_string()
            } else {
                format!("workspace_px[{i}]")
            };
            return Err(invalid(
                &field,
                format!(
                    "pixel [{u}, {v}] lies at ({:.3}, {:.3}) m at the pushing height, outside \
                     what the tool can reach in the box (|x| <= {hx:.3} m, |y| <= {hy:.3} m); \
                     keep the workspace polygon inside the box",
                    p[0], p[1]
                ),
            ));
        }
    }
    Ok(())
}

/// The tool centre point above the scene's home pixel, at travel height.
pub fn home_position_m(scene: &Scene) -> Result<[f64; 3], SimError> {
    let camera = crate::camera::Camera::from_spec(&scene.camera)
        .map_err(|e| invalid("camera", e.to_string()))?;
    let [u, v] = scene.robot.home_px;
    camera
        .unproject_to_plane(u, v, scene.robot.travel_height_m)
        .ok_or_else(|| {
            invalid(
                "robot.travel_height_m",
                "home height is not below the camera",
            )
        })
}
