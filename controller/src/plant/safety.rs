//! The arm's safety gate: what every velocity command passes through before it reaches a real
//! arm, independent of how it is sent (ROS, a dry-run log).
//!
//! In order, for each command at time `now_s`:
//! 1. a non-finite component refuses it;
//! 2. a camera silent for more than [`SafetyLimits::camera_silence_s`], or a tool pose silent
//!    for more than [`SafetyLimits::tool_pose_silence_s`] (or never received), stops the arm;
//! 3. the translational speed is saturated at [`SafetyLimits::max_speed_m_per_s`] (the
//!    direction kept) and the yaw rate at [`SafetyLimits::max_yaw_rate_rad_per_s`];
//! 4. along each base axis, the velocity is cut so that the tool, at its last reported position
//!    and moving for [`SafetyLimits::lookahead_s`], stays inside the workspace box; outside the
//!    box, only motion back towards it passes.
//!
//! A stop is the zero command plus the reason; the caller publishes the zero and reports the
//! reason. (The tool not being detected in the image is the servo executor's stop,
//! [`crate::params::ServoParams::tool_lost_timeout_s`].)

use serde::{Deserialize, Serialize};

use super::VelocityCommand;

/// The limits of the gate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SafetyLimits {
    /// Cap on the translational speed `|[v_x, v_y, v_z]|`, m/s (0.05: the original code's).
    #[serde(default = "default_max_speed")]
    pub max_speed_m_per_s: f64,
    /// Cap on `|ω_z|`, rad/s (ours: 1.0, a quarter turn in 1.6 s).
    #[serde(default = "default_max_yaw_rate")]
    pub max_yaw_rate_rad_per_s: f64,
    /// Lower corner of the workspace box the tool centre point must stay in, robot base frame,
    /// m. No default: it is the bench's own.
    pub box_min_m: [f64; 3],
    /// Upper corner of the workspace box, robot base frame, m.
    pub box_max_m: [f64; 3],
    /// How far ahead the box is enforced, s: two tool-pose periods of the driver's ~10 Hz, so
    /// that the tool stops at the wall even though its position is that old.
    #[serde(default = "default_lookahead")]
    pub lookahead_s: f64,
    /// No camera frame for longer than this stops the arm, s (the 0.5 s).
    #[serde(default = "default_silence")]
    pub camera_silence_s: f64,
    /// No tool pose for longer than this stops the arm, s (0.5 s: five missed messages at the
    /// driver's ~10 Hz).
    #[serde(default = "default_silence")]
    pub tool_pose_silence_s: f64,
}

fn default_max_speed() -> f64 {
    0.05
}
fn default_max_yaw_rate() -> f64 {
    1.0
}
fn default_lookahead() -> f64 {
    0.2
}
fn default_silence() -> f64 {
    0.5
}

/// Why the gate stopped the arm or refused a command.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SafetyStop {
    /// A component was NaN or infinite.
    #[error("command {command:?} has a non-finite component")]
    NonFinite {
        /// The command.
        command: VelocityCommand,
    },
    /// The camera has been silent too long.
    #[error("camera silent for {silent_s:.2} s (limit {limit_s} s)")]
    CameraSilent {
        /// Seconds since the last frame (infinite: none yet).
        silent_s: f64,
        /// The limit.
        limit_s: f64,
    },
    /// The arm's tool pose has been silent too long.
    #[error("tool pose silent for {silent_s:.2} s (limit {limit_s} s)")]
    ToolPoseSilent {
        /// Seconds since the last pose (infinite: none yet).
        silent_s: f64,
        /// The limit.
        limit_s: f64,
    },
}

/// What the gate knows of the world when a command comes: when the last frame and the last
/// tool pose arrived, and where that pose put the tool.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Readings {
    /// Arrival time of the last camera frame, s (`None`: none yet).
    pub last_frame_s: Option<f64>,
    /// Arrival time of the last tool pose, s (`None`: none yet).
    pub last_pose_s: Option<f64>,
    /// The tool centre point of the last pose, robot base frame, m.
    pub position_m: [f64; 3],
}

/// A command that passed the gate, with what the gate changed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gated {
    /// The command to send.
    pub command: VelocityCommand,
    /// The speed or the yaw rate was saturated.
    pub saturated: bool,
    /// Axes (`x, y, z`) whose velocity the workspace box cut.
    pub box_cut: [bool; 3],
}

/// The safety gate.
#[derive(Debug, Clone, PartialEq)]
pub struct SafetyGate {
    limits: SafetyLimits,
}

impl SafetyLimits {
    /// Checks every limit: positive, finite, and a box with `min < max` on each axis.
    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in [
            ("max_speed_m_per_s", self.max_speed_m_per_s),
            ("max_yaw_rate_rad_per_s", self.max_yaw_rate_rad_per_s),
            ("lookahead_s", self.lookahead_s),
            ("camera_silence_s", self.camera_silence_s),
            ("tool_pose_silence_s", self.tool_pose_silence_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!(
                    "safety.{name} must be positive and finite, got {v}"
                ));
            }
        }
        for axis in 0..3 {
            let (lo, hi) = (self.box_min_m[axis], self.box_max_m[axis]);
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(format!(
                    "safety.box_min_m / box_max_m: axis {} is [{lo}, {hi}]; each axis needs \
                     finite bounds with min < max",
                    ["x", "y", "z"][axis]
                ));
            }
        }
        Ok(())
    }
}

impl SafetyGate {
    /// A gate with validated `limits`.
    pub fn new(limits: SafetyLimits) -> Result<Self, String> {
        limits.validate()?;
        Ok(Self { limits })
    }

    /// The limits.
    pub fn limits(&self) -> &SafetyLimits {
        &self.limits
    }

    /// Passes `command` at `now_s` given `readings`, or says why the arm must stop.
    pub fn gate(
        &self,
        now_s: f64,
        readings: &Readings,
        command: VelocityCommand,
    ) -> Result<Gated, SafetyStop> {
        if !command.is_finite() {
            return Err(SafetyStop::NonFinite { command });
        }
        let l = &self.limits;
        let silent = |last: Option<f64>| last.map_or(f64::INFINITY, |t| now_s - t);
        let camera_s = silent(readings.last_frame_s);
        if camera_s > l.camera_silence_s {
            return Err(SafetyStop::CameraSilent {
                silent_s: camera_s,
                limit_s: l.camera_silence_s,
            });
        }
        let pose_s = silent(readings.last_pose_s);
        if pose_s > l.tool_pose_silence_s {
            return Err(SafetyStop::ToolPoseSilent {
                silent_s: pose_s,
                limit_s: l.tool_pose_silence_s,
            });
        }
        let mut v = [command.vx_m_per_s, command.vy_m_per_s, command.vz_m_per_s];
        let speed = v.iter().map(|c| c * c).sum::<f64>().sqrt();
        let mut saturated = false;
        if speed > l.max_speed_m_per_s {
            let scale = l.max_speed_m_per_s / speed;
            v.iter_mut().for_each(|c| *c *= scale);
            saturated = true;
        }
        saturated |= command.wz_rad_per_s.abs() > l.max_yaw_rate_rad_per_s;
        let wz = command
            .wz_rad_per_s
            .clamp(-l.max_yaw_rate_rad_per_s, l.max_yaw_rate_rad_per_s);
        let mut box_cut = [false; 3];
        for axis in 0..3 {
            let p = readings.position_m[axis];
            let (lo, hi) = (l.box_min_m[axis], l.box_max_m[axis]);
            // The fastest motion along this axis that keeps `p + v t` in the box for the
            // lookahead; from outside, only motion back in.
            let max_up = ((hi - p) / l.lookahead_s).max(0.0);
            let max_down = ((p - lo) / l.lookahead_s).max(0.0);
            if v[axis] > max_up || v[axis] < -max_down {
                box_cut[axis] = true;
                v[axis] = v[axis].clamp(-max_down, max_up);
            }
        }
        Ok(Gated {
            command: VelocityCommand {
                vx_m_per_s: v[0],
                vy_m_per_s: v[1],
                vz_m_per_s: v[2],
                wz_rad_per_s: wz,
            },
            saturated,
            box_cut,
        })
    }
}

#[cfg(test)]
// The gate passes or cuts values exactly (a clamp, a product): compared exactly on purpose.
#[allow(clippy::float_cmp)]
mod tests {
    use super::*;

    fn limits() -> SafetyLimits {
        SafetyLimits {
            max_speed_m_per_s: 0.05,
            max_yaw_rate_rad_per_s: 1.0,
            box_min_m: [-0.3, -0.6, 0.0],
            box_max_m: [0.3, -0.2, 0.3],
            lookahead_s: 0.2,
            camera_silence_s: 0.5,
            tool_pose_silence_s: 0.5,
        }
    }

    fn fresh(position_m: [f64; 3]) -> Readings {
        Readings {
            last_frame_s: Some(9.9),
            last_pose_s: Some(9.95),
            position_m,
        }
    }

    fn cmd(v: [f64; 4]) -> VelocityCommand {
        VelocityCommand {
            vx_m_per_s: v[0],
            vy_m_per_s: v[1],
            vz_m_per_s: v[2],
            wz_rad_per_s: v[3],
        }
    }

    #[test]
    fn speed_is_saturated_in_its_direction() {
        let g = SafetyGate::new(limits()).expect("limits");
        let out = g
            .gate(10.0, &fresh([0.0, -0.4, 0.1]), cmd([0.3, 0.4, 0.0, 3.0]))
            .expect("passes");
        assert!(out.saturated);
        let c = out.command;
        assert!((c.vx_m_per_s - 0.03).abs() < 1e-12 && (c.vy_m_per_s - 0.04).abs() < 1e-12);
        assert_eq!(c.wz_rad_per_s, 1.0);
        let slow = g
            .gate(10.0, &fresh([0.0, -0.4, 0.1]), cmd([0.01, 0.0, -0.01, 0.2]))
            .expect("passes");
        assert!(!slow.saturated && slow.box_cut == [false; 3]);
        assert_eq!(slow.command, cmd([0.01, 0.0, -0.01, 0.2]));
    }

    #[test]
    fn the_box_stops_motion_out_of_it_and_lets_motion_back_in() {
        let g = SafetyGate::new(limits()).expect("limits");
        // 5 mm below the box's top: upward speed cut to reach it in the lookahead.
        let out = g
            .gate(10.0, &fresh([0.0, -0.4, 0.295]), cmd([0.0, 0.0, 0.05, 0.0]))
            .expect("passes");
        assert_eq!(out.box_cut, [false, false, true]);
        assert!((out.command.vz_m_per_s - 0.025).abs() < 1e-12);
        // Outside in x: outward motion is zeroed, inward passes.
        let outside = fresh([0.35, -0.4, 0.1]);
        let out = g
            .gate(10.0, &outside, cmd([0.02, 0.01, 0.0, 0.0]))
            .expect("passes");
        assert_eq!(out.command.vx_m_per_s, 0.0);
        assert_eq!(out.command.vy_m_per_s, 0.01);
        let back = g
            .gate(10.0, &outside, cmd([-0.02, 0.0, 0.0, 0.0]))
            .expect("passes");
        assert_eq!(back.command.vx_m_per_s, -0.02);
        assert!(!back.box_cut[0]);
    }

    #[test]
    fn silence_and_bad_commands_stop_the_arm() {
        let g = SafetyGate::new(limits()).expect("limits");
        let v = cmd([0.01, 0.0, 0.0, 0.0]);
        let mut r = fresh([0.0, -0.4, 0.1]);
        r.last_frame_s = Some(9.4);
        assert!(matches!(
            g.gate(10.0, &r, v),
            Err(SafetyStop::CameraSilent { .. })
        ));
        r.last_frame_s = Some(9.9);
        r.last_pose_s = None;
        assert!(matches!(
            g.gate(10.0, &r, v),
            Err(SafetyStop::ToolPoseSilent { silent_s, .. }) if silent_s.is_infinite()
        ));
        assert!(matches!(
            g.gate(
                10.0,
                &fresh([0.0, -0.4, 0.1]),
                cmd([f64::NAN, 0.0, 0.0, 0.0])
            ),
            Err(SafetyStop::NonFinite { .. })
        ));
    }

    #[test]
    fn limits_are_checked() {
        let mut l = limits();
        l.box_min_m[2] = 0.4;
        let err = SafetyGate::new(l).expect_err("an empty box");
        assert!(err.contains("axis z"), "{err}");
        let mut l = limits();
        l.max_speed_m_per_s = 0.0;
        let err = SafetyGate::new(l).expect_err("no speed");
        assert!(err.contains("safety.max_speed_m_per_s"), "{err}");
    }
}
