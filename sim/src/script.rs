//! Open-loop scripted tool motions with ground truth: how a scene's desired shape is made
//! (the same initial state, a scripted sequence of pushes and taps), and how the physics tests
//! drive the tool. The controller never uses this: it servos on images.

use crate::error::{SimError, invalid};
use crate::tool::ToolCommand;
use crate::world::SandWorld;
use sandservo_scenes::{RobotSpec, ScriptedAction};

/// Speeds and heights of scripted motions.
#[derive(Debug, Clone, PartialEq)]
pub struct ScriptParams {
    /// Height of the tool centre point while travelling, metres.
    pub travel_height_m: f64,
    /// Height of the tool centre point while pushing, metres.
    pub push_height_m: f64,
    /// Height of the tool centre point at the bottom of a tap that names none, metres (the
    /// controller's `z*`).
    pub tap_height_m: f64,
    /// Horizontal speed, m/s.
    pub speed_xy_m_per_s: f64,
    /// Vertical speed, m/s.
    pub speed_z_m_per_s: f64,
    /// Yaw rate while turning the tool to a push's yaw, rad/s.
    pub yaw_rate_rad_per_s: f64,
    /// Longest wait for the sand to settle after an action, seconds.
    pub settle_max_s: f64,
}

impl ScriptParams {
    /// From a scene's robot section.
    pub fn from_robot(robot: &RobotSpec) -> Self {
        ScriptParams {
            travel_height_m: robot.travel_height_m,
            push_height_m: robot.push_height_m,
            tap_height_m: robot.tap_height_m,
            speed_xy_m_per_s: robot.speed_xy_m_per_s,
            speed_z_m_per_s: robot.speed_z_m_per_s,
            yaw_rate_rad_per_s: robot.yaw_rate_rad_per_s,
            settle_max_s: 2.0,
        }
    }
}

/// What a scripted motion does at each step: the command to hold for the next physics step,
/// or `None` once it has arrived (having made any last step itself).
type Control<'a> = dyn FnMut(&mut SandWorld) -> Result<Option<ToolCommand>, SimError> + 'a;

/// Steps `world` under `control` until it arrives; after `timeout_s` of simulated time stops
/// the tool and fails with `late`'s account of where the tool got to.
fn drive(
    world: &mut SandWorld,
    timeout_s: f64,
    late: &dyn Fn(&SandWorld) -> String,
    control: &mut Control<'_>,
) -> Result<(), SimError> {
    let start = world.time_s();
    let mut watch = crate::watch::Watch::new("a scripted tool move", timeout_s);
    loop {
        let Some(command) = control(world)? else {
            return Ok(());
        };
        watch.check(world.grain_count(), world.time_s() - start)?;
        if world.time_s() - start > timeout_s {
            world.stop_tool();
            return Err(invalid("script", late(world)));
        }
        world.set_command(command)?;
        world.step();
    }
}

/// Moves the tool centre point in a straight line to `target_m` (world), yaw kept, at the given
/// speeds, by velocity commands; returns when within 0.1 mm. Fails after `timeout_s`.
pub fn move_to(
    world: &mut SandWorld,
    target_m: [f64; 3],
    speed_xy_m_per_s: f64,
    speed_z_m_per_s: f64,
    timeout_s: f64,
) -> Result<(), SimError> {
    if target_m.iter().any(|v| !v.is_finite()) {
        return Err(invalid("script target", "must be finite"));
    }
    let dt = world.config().dt_s;
    let yaw = world.base_yaw_rad();
    let late = |w: &SandWorld| {
        let p = w.tool_state().position_m;
        format!("tool did not reach {target_m:?} within {timeout_s} s (at {p:?})")
    };
    drive(world, timeout_s, &late, &mut |world| {
        let p = world.tool_state().position_m;
        let e = [target_m[0] - p[0], target_m[1] - p[1], target_m[2] - p[2]];
        let exy = e[0].hypot(e[1]);
        if exy < 1e-4 && e[2].abs() < 1e-4 {
            world.set_command(ToolCommand::STOP)?;
            world.step();
            return Ok(None);
        }
        // Constant speed, slowing only within the last step so as not to overshoot.
        let vxy = (exy / dt).min(speed_xy_m_per_s);
        let (wx, wy) = if exy > 0.0 {
            (e[0] / exy * vxy, e[1] / exy * vxy)
        } else {
            (0.0, 0.0)
        };
        let vz = (e[2] / dt).clamp(-speed_z_m_per_s, speed_z_m_per_s);
        Ok(Some(ToolCommand::from_world(wx, wy, vz, yaw)))
    })
}

/// How close a scripted turn brings the tool to its yaw, radians (0.06 deg: 0.01 mm at the
/// tip's corners).
const YAW_TOLERANCE_RAD: f64 = 1e-3;

/// Turns the tool in place to the world yaw `yaw_rad` at up to `rate_rad_per_s`, by yaw-rate
/// commands, the shorter way round; returns when within 1e-3 rad and still (at once, without
/// a step, when it is there already). Fails after `timeout_s`.
pub fn turn_to(
    world: &mut SandWorld,
    yaw_rad: f64,
    rate_rad_per_s: f64,
    timeout_s: f64,
) -> Result<(), SimError> {
    if !yaw_rad.is_finite() {
        return Err(invalid("script yaw", "must be finite"));
    }
    if !(rate_rad_per_s.is_finite() && rate_rad_per_s > 0.0) {
        return Err(invalid(
            "script yaw rate",
            format!("must be positive, got {rate_rad_per_s}"),
        ));
    }
    let dt = world.config().dt_s;
    let late =
        |_: &SandWorld| format!("tool did not turn to yaw {yaw_rad} rad within {timeout_s} s");
    drive(world, timeout_s, &late, &mut |world| {
        let e = (yaw_rad - world.tool_state().yaw_rad).rem_euclid(std::f64::consts::TAU);
        let e = if e > std::f64::consts::PI {
            e - std::f64::consts::TAU
        } else {
            e
        };
        let still = world.tool_state().yaw_rate_rad_per_s.abs() * dt < YAW_TOLERANCE_RAD;
        if e.abs() < YAW_TOLERANCE_RAD && still {
            if world.tool_state().command != ToolCommand::STOP {
                world.set_command(ToolCommand::STOP)?;
                world.step();
            }
            return Ok(None);
        }
        // Constant rate, slowing only within the last step so as not to overshoot.
        let wz = (e / dt).clamp(-rate_rad_per_s, rate_rad_per_s);
        Ok(Some(ToolCommand {
            wz_rad_per_s: wz,
            ..ToolCommand::STOP
        }))
    })
}

/// Runs one scripted action: lift to travel height, travel, act, lift; then lets the sand
/// settle (at most `settle_max_s`). A push first turns the tool, at travel height above its
/// start, to its yaw; a tap keeps the yaw the tool has.
pub fn run_action(
    world: &mut SandWorld,
    action: &ScriptedAction,
    params: &ScriptParams,
) -> Result<(), SimError> {
    let (vxy, vz) = (params.speed_xy_m_per_s, params.speed_z_m_per_s);
    let travel = params.travel_height_m;
    let timeout = 30.0;
    let p = world.tool_state().position_m;
    move_to(world, [p[0], p[1], travel], vxy, vz, timeout)?;
    match *action {
        ScriptedAction::Push {
            from_m,
            to_m,
            yaw_rad,
        } => {
            move_to(world, [from_m[0], from_m[1], travel], vxy, vz, timeout)?;
            turn_to(world, yaw_rad, params.yaw_rate_rad_per_s, timeout)?;
            move_to(
                world,
                [from_m[0], from_m[1], params.push_height_m],
                vxy,
                vz,
                timeout,
            )?;
            move_to(
                world,
                [to_m[0], to_m[1], params.push_height_m],
                vxy,
                vz,
                timeout,
            )?;
            move_to(world, [to_m[0], to_m[1], travel], vxy, vz, timeout)?;
        }
        ScriptedAction::Tap { at_m, bottom_z_m } => {
            let bottom_z_m = bottom_z_m.unwrap_or(params.tap_height_m);
            move_to(world, [at_m[0], at_m[1], travel], vxy, vz, timeout)?;
            move_to(world, [at_m[0], at_m[1], bottom_z_m], vxy, vz, timeout)?;
            move_to(world, [at_m[0], at_m[1], travel], vxy, vz, timeout)?;
        }
    }
    world.stop_tool();
    world.settle_local(params.settle_max_s)?;
    Ok(())
}
