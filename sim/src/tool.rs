//! The robot's tool: a poker with a square-ish tip on a thin handle, driven by Cartesian
//! velocity commands exactly as the Kinova driver takes them.
//!
//! Commands `(vx, vy, vz, wz)` are expressed in the robot base frame, whose yaw in the world
//! is the scene's `robot.base_yaw_rad` (the paper's IBVS signs hold for `pi`). They are
//! saturated, optionally passed through a first-order lag (the arm's velocity loop), and held
//! between updates (zero-order hold). The reported pose is, like the driver's `tool_pose`, the
//! tool centre point (bottom centre of the tip) in the base frame.

use crate::error::{SimError, invalid};
use crate::view::{ToolBox, ToolPart};

/// Geometry of the tool (the paper's custom 3D-printed poker).
#[derive(Debug, Clone, PartialEq)]
pub struct ToolShape {
    /// Half extents of the tip box `(x, y, z)` in the tool frame, metres. 24 x 20 mm: seen
    /// from the home height it is the real tip's ~50 x 40 px (`shared/real` annotations), at
    /// the floor ~37 x 31 px, near the paper's 30 x 40 px contact footprint.
    pub tip_half_extents_m: [f64; 3],
    /// Handle half width and half thickness, metres.
    pub handle_half_section_m: [f64; 2],
    /// Handle length, metres; it leaves the top of the tip along the tool's `+x`, rising.
    pub handle_length_m: f64,
    /// Rise of the handle above horizontal, radians.
    pub handle_pitch_rad: f64,
}

impl Default for ToolShape {
    fn default() -> Self {
        Self {
            tip_half_extents_m: [0.012, 0.010, 0.020],
            handle_half_section_m: [0.008, 0.005],
            handle_length_m: 0.12,
            handle_pitch_rad: 0.35,
        }
    }
}

impl ToolShape {
    /// The tool's boxes in the tool frame: `(center, half extents, pitch about y, part)`.
    pub(crate) fn local_boxes(&self) -> [([f64; 3], [f64; 3], f64, ToolPart); 2] {
        let t = self.tip_half_extents_m;
        let (c, s) = (self.handle_pitch_rad.cos(), self.handle_pitch_rad.sin());
        let l = self.handle_length_m / 2.0;
        let top = 2.0 * t[2];
        [
            ([0.0, 0.0, t[2]], t, 0.0, ToolPart::Tip),
            (
                [
                    t[0] * 0.5 + l * c,
                    0.0,
                    top - self.handle_half_section_m[1] + l * s,
                ],
                [
                    l,
                    self.handle_half_section_m[0],
                    self.handle_half_section_m[1],
                ],
                -self.handle_pitch_rad,
                ToolPart::Handle,
            ),
        ]
    }

    /// Validates the geometry.
    pub fn validate(&self) -> Result<(), SimError> {
        for (i, v) in self.tip_half_extents_m.iter().enumerate() {
            if !(v.is_finite() && *v > 0.0) {
                return Err(invalid(
                    &format!("tool.tip_half_extents_m[{i}]"),
                    "must be > 0",
                ));
            }
        }
        if !(self.handle_length_m.is_finite() && self.handle_length_m > 0.0) {
            return Err(invalid("tool.handle_length_m", "must be > 0"));
        }
        Ok(())
    }
}

/// A Cartesian velocity command in the robot base frame (what the Kinova driver takes).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct ToolCommand {
    /// Linear velocity along base `x`, m/s.
    pub vx_m_per_s: f64,
    /// Linear velocity along base `y`, m/s.
    pub vy_m_per_s: f64,
    /// Linear velocity along base `z` (up), m/s.
    pub vz_m_per_s: f64,
    /// Yaw rate about base `z`, rad/s.
    pub wz_rad_per_s: f64,
}

impl ToolCommand {
    /// The zero command.
    pub const STOP: ToolCommand = ToolCommand {
        vx_m_per_s: 0.0,
        vy_m_per_s: 0.0,
        vz_m_per_s: 0.0,
        wz_rad_per_s: 0.0,
    };

    /// The command that moves the tool at `(wx, wy, vz)` in the world (m/s, no yaw rate) for
    /// a robot base turned by `base_yaw_rad` about `z`.
    pub fn from_world(
        wx_m_per_s: f64,
        wy_m_per_s: f64,
        vz_m_per_s: f64,
        base_yaw_rad: f64,
    ) -> Self {
        let (c, s) = (base_yaw_rad.cos(), base_yaw_rad.sin());
        ToolCommand {
            vx_m_per_s: c * wx_m_per_s + s * wy_m_per_s,
            vy_m_per_s: -s * wx_m_per_s + c * wy_m_per_s,
            vz_m_per_s,
            wz_rad_per_s: 0.0,
        }
    }

    /// Rejects non-finite components, naming the first one.
    pub fn check_finite(&self) -> Result<(), SimError> {
        let c = [
            self.vx_m_per_s,
            self.vy_m_per_s,
            self.vz_m_per_s,
            self.wz_rad_per_s,
        ];
        let names = ["vx", "vy", "vz", "wz"];
        for (v, n) in c.iter().zip(names) {
            if !v.is_finite() {
                return Err(SimError::NonFiniteCommand {
                    command: c,
                    component: n,
                });
            }
        }
        Ok(())
    }
}

/// Limits and dynamics of the arm's Cartesian velocity loop.
#[derive(Debug, Clone, PartialEq)]
pub struct ToolLimits {
    /// Saturation of the horizontal speed, m/s (Kinova Mico: ~0.2 m/s).
    pub max_speed_xy_m_per_s: f64,
    /// Saturation of the vertical speed, m/s.
    pub max_speed_z_m_per_s: f64,
    /// Saturation of the yaw rate, rad/s.
    pub max_yaw_rate_rad_per_s: f64,
    /// Time constant of the first-order lag between command and motion, seconds (0: none).
    pub lag_time_constant_s: f64,
    /// Without a new command for this long, the arm stops (the driver's watchdog), seconds.
    pub watchdog_s: f64,
}

impl Default for ToolLimits {
    fn default() -> Self {
        Self {
            max_speed_xy_m_per_s: sandservo_scenes::RobotSpec::MAX_SPEED_M_PER_S,
            max_speed_z_m_per_s: sandservo_scenes::RobotSpec::MAX_SPEED_M_PER_S,
            max_yaw_rate_rad_per_s: sandservo_scenes::RobotSpec::MAX_YAW_RATE_RAD_PER_S,
            lag_time_constant_s: 0.0,
            watchdog_s: 0.1,
        }
    }
}

/// The tool's pose as the arm reports it (`tool_pose`): the tool centre point (bottom centre
/// of the tip) in the robot base frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct ToolPose {
    /// Position in the base frame, metres; `z` is the height of the tip's bottom above the floor.
    pub position_m: [f64; 3],
    /// Yaw about the base `z`, radians.
    pub yaw_rad: f64,
}

/// Kinematic state of the tool in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct ToolState {
    /// Tool centre point (bottom centre of the tip), world metres.
    pub position_m: [f64; 3],
    /// Yaw in the world, radians.
    pub yaw_rad: f64,
    /// Current linear velocity, world m/s.
    pub velocity_m_per_s: [f64; 3],
    /// Current yaw rate, rad/s.
    pub yaw_rate_rad_per_s: f64,
    /// Last command, robot base frame.
    pub command: ToolCommand,
    /// Seconds since the last command.
    pub since_command_s: f64,
}

impl ToolState {
    /// Advances by `dt_s`: watchdog, saturation and lag of the held command, then integration.
    /// Returns the new state; `base_yaw_rad` maps base-frame commands to the world.
    pub(crate) fn advanced(&self, limits: &ToolLimits, base_yaw_rad: f64, dt_s: f64) -> ToolState {
        let mut s = *self;
        s.since_command_s += dt_s;
        let cmd = if s.since_command_s > limits.watchdog_s {
            ToolCommand::STOP
        } else {
            s.command
        };
        let (c, sn) = (base_yaw_rad.cos(), base_yaw_rad.sin());
        let mut vx = c * cmd.vx_m_per_s - sn * cmd.vy_m_per_s;
        let mut vy = sn * cmd.vx_m_per_s + c * cmd.vy_m_per_s;
        let sxy = (vx * vx + vy * vy).sqrt();
        if sxy > limits.max_speed_xy_m_per_s {
            let k = limits.max_speed_xy_m_per_s / sxy;
            vx *= k;
            vy *= k;
        }
        let vz = cmd
            .vz_m_per_s
            .clamp(-limits.max_speed_z_m_per_s, limits.max_speed_z_m_per_s);
        let wz = cmd.wz_rad_per_s.clamp(
            -limits.max_yaw_rate_rad_per_s,
            limits.max_yaw_rate_rad_per_s,
        );
        let target = [vx, vy, vz];
        let a = if limits.lag_time_constant_s > 0.0 {
            (dt_s / limits.lag_time_constant_s).min(1.0)
        } else {
            1.0
        };
        for (v, t) in s.velocity_m_per_s.iter_mut().zip(target) {
            *v += (t - *v) * a;
        }
        s.yaw_rate_rad_per_s += (wz - s.yaw_rate_rad_per_s) * a;
        for (p, v) in s.position_m.iter_mut().zip(s.velocity_m_per_s) {
            *p += v * dt_s;
        }
        s.yaw_rad += s.yaw_rate_rad_per_s * dt_s;
        s
    }

    /// The pose in the robot base frame.
    pub fn pose_in_base(&self, base_yaw_rad: f64) -> ToolPose {
        let (c, s) = (base_yaw_rad.cos(), base_yaw_rad.sin());
        let [x, y, z] = self.position_m;
        ToolPose {
            position_m: [c * x + s * y, -s * x + c * y, z],
            yaw_rad: self.yaw_rad - base_yaw_rad,
        }
    }

    /// The tool's boxes in the world, for rendering.
    pub fn boxes(&self, shape: &ToolShape) -> Vec<ToolBox> {
        let (c, s) = (self.yaw_rad.cos(), self.yaw_rad.sin());
        let yaw = quat_z(self.yaw_rad);
        shape
            .local_boxes()
            .iter()
            .map(|(center, half, pitch, part)| {
                let [lx, ly, lz] = *center;
                let p = self.position_m;
                ToolBox {
                    center_m: [
                        (p[0] + c * lx - s * ly) as f32,
                        (p[1] + s * lx + c * ly) as f32,
                        (p[2] + lz) as f32,
                    ],
                    half_extents_m: half.map(|h| h as f32),
                    rotation_xyzw: quat_mul(yaw, quat_y(*pitch)),
                    part: *part,
                }
            })
            .collect()
    }
}

fn quat_z(a: f64) -> [f32; 4] {
    [0.0, 0.0, (a / 2.0).sin() as f32, (a / 2.0).cos() as f32]
}

fn quat_y(a: f64) -> [f32; 4] {
    [0.0, (a / 2.0).sin() as f32, 0.0, (a / 2.0).cos() as f32]
}

fn quat_mul(a: [f32; 4], b: [f32; 4]) -> [f32; 4] {
    let [ax, ay, az, aw] = a;
    let [bx, by, bz, bw] = b;
    [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base_frame_at_pi_flips_x_and_y() {
        let mut s = ToolState {
            command: ToolCommand {
                vx_m_per_s: 0.1,
                ..ToolCommand::STOP
            },
            ..ToolState::default()
        };
        s = s.advanced(&ToolLimits::default(), std::f64::consts::PI, 0.1);
        assert!((s.position_m[0] + 0.01).abs() < 1e-9, "{:?}", s.position_m);
        assert!(s.position_m[1].abs() < 1e-9);
        let pose = s.pose_in_base(std::f64::consts::PI);
        assert!((pose.position_m[0] - 0.01).abs() < 1e-9);
    }

    #[test]
    fn speed_is_saturated_and_watchdog_stops() {
        let limits = ToolLimits::default();
        let mut s = ToolState {
            command: ToolCommand {
                vx_m_per_s: 10.0,
                vy_m_per_s: 10.0,
                ..ToolCommand::STOP
            },
            ..ToolState::default()
        };
        s = s.advanced(&limits, 0.0, 0.01);
        let v = s.velocity_m_per_s;
        assert!(((v[0] * v[0] + v[1] * v[1]).sqrt() - limits.max_speed_xy_m_per_s).abs() < 1e-9);
        for _ in 0..20 {
            s = s.advanced(&limits, 0.0, 0.01);
        }
        assert!(
            s.velocity_m_per_s.iter().all(|v| v.abs() < 1e-12),
            "watchdog zeroes a stale command"
        );
    }
}
