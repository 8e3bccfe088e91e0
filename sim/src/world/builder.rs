//! Building a world: the Rapier sets for the sandbox, the grains and the kinematic tool.

use super::grains::{Grains, NewGrain};
use super::{SandWorld, TOOL_FRICTION, WorldStats, tool_pose_world};
use crate::cohesion::NeighbourGrid;
use crate::error::{SimError, invalid};
use crate::material::{GRAVITY_M_PER_S2, SandMaterial, SimConfig};
use crate::tool::{ToolLimits, ToolShape, ToolState};
use crate::view::SandboxView;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;
use sandservo_scenes::SandSurface;

/// Longest side of a sandbox, metres: a lab sandbox (the paper's is 0.46 x 0.36 m). It bounds
/// the ground-truth heightmaps (2 mm cells: at most 2,500 x 2,500) and the neighbour grid.
pub const MAX_BOX_SIDE_M: f64 = 5.0;

/// Builds a [`SandWorld`] from explicit grain centres, without settling them; see
/// [`SandWorld::builder`]. Every setting but the material, the box and the grains has a
/// default: [`SimConfig::default`], base yaw 0, seed 0, the default tool and limits, and the
/// tool centre point above the box centre at the walls' top.
#[derive(Debug, Clone)]
#[must_use = "a builder does nothing until `build` is called"]
pub struct WorldBuilder {
    material: SandMaterial,
    sandbox: SandboxView,
    centers_m: Vec<[f64; 3]>,
    config: SimConfig,
    base_yaw_rad: f64,
    seed: u64,
    tool_shape: ToolShape,
    tool_limits: ToolLimits,
    tool_start_m: [f64; 3],
    surface: SandSurface,
}

impl SandWorld {
    /// Starts building a world of `material` grains at `centers_m` (world metres) in `sandbox`.
    pub fn builder(
        material: SandMaterial,
        sandbox: SandboxView,
        centers_m: &[[f64; 3]],
    ) -> WorldBuilder {
        WorldBuilder {
            material,
            sandbox,
            centers_m: centers_m.to_vec(),
            config: SimConfig::default(),
            base_yaw_rad: 0.0,
            seed: 0,
            tool_shape: ToolShape::default(),
            tool_limits: ToolLimits::default(),
            tool_start_m: [0.0, 0.0, f64::from(sandbox.wall_height_m)],
            surface: SandSurface::Settled,
        }
    }
}

impl WorldBuilder {
    /// Solver and speed settings.
    pub fn config(mut self, config: SimConfig) -> Self {
        self.config = config;
        self
    }

    /// Yaw of the robot base in the world, radians (commands are in the base frame).
    pub fn base_yaw_rad(mut self, yaw_rad: f64) -> Self {
        self.base_yaw_rad = yaw_rad;
        self
    }

    /// Seed of the per-grain albedo.
    pub fn seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }

    /// The tool's geometry.
    pub fn tool_shape(mut self, shape: ToolShape) -> Self {
        self.tool_shape = shape;
        self
    }

    /// The tool's speed and acceleration limits.
    pub fn tool_limits(mut self, limits: ToolLimits) -> Self {
        self.tool_limits = limits;
        self
    }

    /// Where the tool starts: tool centre point, world metres, yaw 0.
    pub fn tool_start_m(mut self, position_m: [f64; 3]) -> Self {
        self.tool_start_m = position_m;
        self
    }

    /// How the sand's surface starts: settled (the default) or loose (uncompacted, crumbly:
    /// every grain loose until the tool's face presses it).
    pub fn surface(mut self, surface: SandSurface) -> Self {
        self.surface = surface;
        self
    }

    /// Checks every setting and every grain's place in the box, and builds the world.
    pub fn build(self) -> Result<SandWorld, SimError> {
        let WorldBuilder {
            material,
            sandbox,
            centers_m,
            config,
            base_yaw_rad,
            seed,
            tool_shape,
            tool_limits,
            tool_start_m,
            surface,
        } = self;
        let centers_m = centers_m.as_slice();
        material.validate()?;
        config.validate()?;
        tool_shape.validate()?;
        if !base_yaw_rad.is_finite() {
            return Err(invalid("robot.base_yaw_rad", "must be finite"));
        }
        let [lx, ly] = sandbox.inner_size_m.map(f64::from);
        if !(lx.is_finite() && ly.is_finite() && lx > 0.0 && ly > 0.0)
            || lx > MAX_BOX_SIDE_M
            || ly > MAX_BOX_SIDE_M
        {
            return Err(invalid(
                "sandbox.inner_size_m",
                format!("[{lx}, {ly}] m: each side must be in (0, {MAX_BOX_SIDE_M}] m"),
            ));
        }
        if centers_m.len() > crate::init::MAX_GRAINS {
            return Err(invalid(
                "initial",
                format!(
                    "{} grains or more; the limit is {}",
                    centers_m.len(),
                    crate::init::MAX_GRAINS
                ),
            ));
        }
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

        // The grains: dynamic balls with locked rotations (rolling resistance), each with a
        // seeded albedo for the renderer.
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x616c_6265_646f);
        let mut grains = Grains::with_capacity(centers_m.len());
        for c in centers_m {
            let body = RigidBodyBuilder::dynamic()
                .translation(Vector::new(c[0] as f32, c[1] as f32, c[2] as f32))
                .lock_rotations()
                .can_sleep(false);
            let collider = ColliderBuilder::ball(r as Real)
                .density(material.grain_density_kg_per_m3 as Real)
                .friction(material.friction as Real)
                .restitution(0.0);
            let (body, collider) = physics.insert(body, collider);
            grains.push(NewGrain {
                body,
                collider,
                center_m: [c[0] as f32, c[1] as f32, c[2] as f32],
                albedo: rng.random_range(0.80f32..1.12),
                loose: surface == SandSurface::Loose,
            });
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

        let mut world = SandWorld {
            physics,
            material,
            config: config.clone(),
            sandbox,
            base_yaw_rad,
            grains,
            tool_shape,
            tool_limits,
            tool,
            tool_body,
            time_s: 0.0,
            grid: NeighbourGrid::default(),
            grid_stale: true,
            consolidated: false,
            stats: WorldStats::default(),
        };
        world.set_config(config)?;
        Ok(world)
    }
}
