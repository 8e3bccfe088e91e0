//! The executor: runs a [`Plan`] on a [`Plant`], one velocity command per control period.
//!
//! Each period it reads the latest camera frame (the tool is detected once per new frame,
//! 30 Hz), the tool height (and yaw when the leg controls it), and sends
//! eq. 17 / eq. 18 / the yaw law on the leg's axes, zero on the others. An axis within its
//! threshold gets zero; the leg ends when every controlled axis is within its threshold.
//!
//! Safety: while the tool is not detected the arm is held still, and after
//! `tool_lost_timeout_s` the action fails; a camera silent for `camera_timeout_s` fails it; a
//! leg past `leg_timeout_s` fails it; a command that is not finite is never sent. Every
//! failure sends [`Arm::stop`](crate::plant::Arm::stop) before returning the [`ServoError`].

use serde::{Deserialize, Serialize};

use crate::params::ServoParams;
use crate::plant::{CameraFrame, Plant, PlantError, VelocityCommand, wall_times};
use crate::policy::distance_px;
use crate::servo::law;
use crate::servo::plan::{Leg, LegName, Plan, YawTarget};
use crate::vision::{ToolDetection, ToolNotVisible, Vision};

/// Why an action could not be executed. The arm has been stopped.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ServoError {
    /// The tool was not detected for longer than `servo.tool_lost_timeout_s`.
    #[error("{leg}: tool not detected for {lost_s:.2} s ({reason}); arm stopped")]
    ToolLost {
        /// The leg.
        leg: LegName,
        /// Seconds since the tool was last seen (plant clock).
        lost_s: f64,
        /// What the detector said.
        reason: String,
    },
    /// No new camera frame for longer than `servo.camera_timeout_s`.
    #[error(
        "{leg}: camera stopped: no new frame for {silent_s:.2} s (last frame {last_sequence}); \
         arm stopped"
    )]
    CameraStopped {
        /// The leg.
        leg: LegName,
        /// Age of the latest frame, s.
        silent_s: f64,
        /// Its sequence number.
        last_sequence: u64,
    },
    /// A leg did not reach its waypoint within `servo.leg_timeout_s`.
    #[error("{leg}: waypoint not reached after {elapsed_s:.2} s ({remaining}); arm stopped")]
    LegTimeout {
        /// The leg.
        leg: LegName,
        /// Time spent on the leg, s.
        elapsed_s: f64,
        /// What was still missing.
        remaining: String,
    },
    /// A command came out non-finite (a NaN height, a NaN centroid); it was not sent.
    #[error("{leg}: computed a non-finite command {command:?}, not sent; arm stopped")]
    InvalidCommand {
        /// The leg.
        leg: LegName,
        /// The command that was refused.
        command: VelocityCommand,
    },
    /// The plant's clock did not advance (or is not finite) over many control periods.
    #[error("{leg}: the plant clock is stuck at {now_s} s after {ticks} control periods")]
    ClockStuck {
        /// The leg.
        leg: LegName,
        /// The clock's value, s.
        now_s: f64,
        /// Control periods waited.
        ticks: u64,
    },
    /// The plant reported a failure.
    #[error("{leg}: {source}; arm stopped")]
    Plant {
        /// The leg.
        leg: LegName,
        /// The plant's error.
        source: PlantError,
    },
    /// Tool detection failed on a frame (an unusable image).
    #[error("{leg}: tool detection failed: {message}; arm stopped")]
    Detection {
        /// The leg.
        leg: LegName,
        /// The vision error.
        message: String,
    },
    /// The plan itself is unusable (a non-finite waypoint).
    #[error("invalid plan: {reason}")]
    InvalidPlan {
        /// Why.
        reason: String,
    },
}

/// What one leg did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LegReport {
    /// Which leg.
    pub name: LegName,
    /// Its target pixel, px.
    pub to_px: Option<[f64; 2]>,
    /// Its target height, m.
    pub to_height_m: Option<f64>,
    /// Plant time at the start, s.
    pub start_s: f64,
    /// Plant time at the end, s.
    pub end_s: f64,
    /// Control periods used.
    pub ticks: u64,
    /// Last detected tool centroid, px.
    pub final_px: Option<[f64; 2]>,
    /// Distance from `final_px` to `to_px`, px.
    pub final_error_px: Option<f64>,
    /// Tool height at the end, m.
    pub final_height_m: f64,
    /// Wall time of the leg, s.
    #[serde(default)]
    pub wall_s: f64,
    /// Of it, the plant stepping physics (a simulated plant), s.
    #[serde(default)]
    pub physics_s: Option<f64>,
    /// Of it, the plant rendering camera frames (a simulated plant), s.
    #[serde(default)]
    pub render_s: Option<f64>,
}

/// What a plan did.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ExecutionReport {
    /// The legs, in order.
    pub legs: Vec<LegReport>,
    /// Plant time at the start, s.
    pub start_s: f64,
    /// Plant time at the end, s.
    pub end_s: f64,
    /// Wall time spent detecting the tool in camera frames, s.
    #[serde(default)]
    pub detect_wall_s: f64,
}

impl ExecutionReport {
    /// Plant time spent, s.
    pub fn duration_s(&self) -> f64 {
        self.end_s - self.start_s
    }
}

/// Nominal control period (the Kinova driver's 100 Hz), s: bounds the number of periods a leg
/// may take, so a plant whose clock does not advance cannot hang the executor.
const NOMINAL_PERIOD_S: f64 = 0.01;
/// A leg may take this many times `leg_timeout_s / NOMINAL_PERIOD_S` periods before the clock
/// is declared stuck.
const STUCK_CLOCK_FACTOR: f64 = 4.0;

/// Runs plans on a plant by IBVS (module doc).
#[derive(Debug, Clone)]
pub struct Executor {
    params: ServoParams,
    vision: Vision,
}

/// The tool as last seen.
#[derive(Debug, Clone)]
struct Tracker {
    last_sequence: Option<u64>,
    detection: Option<ToolDetection>,
    last_seen_s: f64,
    last_centroid_px: Option<[f64; 2]>,
    initial_yaw_rad: Option<f64>,
    /// Wall time spent in tool detection.
    detect_wall: std::time::Duration,
}

impl Executor {
    /// An executor with these servo parameters, detecting the tool with `vision`'s
    /// segmentation parameters.
    pub fn new(params: ServoParams, vision: Vision) -> Self {
        Self { params, vision }
    }

    /// The servo parameters.
    pub fn params(&self) -> &ServoParams {
        &self.params
    }

    /// Runs every leg of `plan` in order. On failure the arm is stopped and the error says
    /// which leg failed and why.
    pub fn execute<P: Plant + ?Sized>(
        &self,
        plant: &mut P,
        plan: &Plan,
    ) -> Result<ExecutionReport, ServoError> {
        let result = self.execute_inner(plant, plan);
        if result.is_err() {
            // Best effort: the error being reported matters more than a failing stop.
            let _ = plant.stop();
        }
        result
    }

    fn execute_inner<P: Plant + ?Sized>(
        &self,
        plant: &mut P,
        plan: &Plan,
    ) -> Result<ExecutionReport, ServoError> {
        for leg in &plan.legs {
            let finite = leg.to_px.is_none_or(|p| p.iter().all(|c| c.is_finite()))
                && leg.to_height_m.is_none_or(f64::is_finite)
                && match leg.yaw {
                    YawTarget::Base { yaw_rad } => yaw_rad.is_finite(),
                    _ => true,
                };
            if !finite {
                return Err(ServoError::InvalidPlan {
                    reason: format!("{}: non-finite target {leg:?}", leg.name),
                });
            }
        }
        let start_s = plant.now_s();
        let mut tracker = Tracker {
            last_sequence: None,
            detection: None,
            last_seen_s: start_s,
            last_centroid_px: None,
            initial_yaw_rad: None,
            detect_wall: std::time::Duration::ZERO,
        };
        let mut report = ExecutionReport {
            legs: Vec::with_capacity(plan.legs.len()),
            start_s,
            end_s: start_s,
            detect_wall_s: 0.0,
        };
        for leg in &plan.legs {
            let wall0 = std::time::Instant::now();
            let plant0 = wall_times(plant);
            let mut leg_report = self.run_leg(plant, leg, &mut tracker)?;
            leg_report.wall_s = wall0.elapsed().as_secs_f64();
            if let (Some(a), Some(b)) = (plant0, wall_times(plant)) {
                leg_report.physics_s = Some((b.physics.saturating_sub(a.physics)).as_secs_f64());
                leg_report.render_s = Some((b.render.saturating_sub(a.render)).as_secs_f64());
            }
            report.legs.push(leg_report);
        }
        report.end_s = plant.now_s();
        report.detect_wall_s = tracker.detect_wall.as_secs_f64();
        Ok(report)
    }

    fn run_leg<P: Plant + ?Sized>(
        &self,
        plant: &mut P,
        leg: &Leg,
        tracker: &mut Tracker,
    ) -> Result<LegReport, ServoError> {
        let p = &self.params;
        let name = leg.name;
        let plant_err = |source| ServoError::Plant { leg: name, source };
        let start_s = plant.now_s();
        let max_ticks = (p.leg_timeout_s / NOMINAL_PERIOD_S * STUCK_CLOCK_FACTOR).ceil() as u64;
        let yaw_goal = match leg.yaw {
            YawTarget::Free => None,
            YawTarget::Base { yaw_rad } => Some(yaw_rad),
            YawTarget::Initial => tracker.initial_yaw_rad,
        };
        let mut ticks = 0u64;
        loop {
            let now_s = plant.now_s();
            if !now_s.is_finite() || ticks > max_ticks {
                return Err(ServoError::ClockStuck {
                    leg: name,
                    now_s,
                    ticks,
                });
            }
            let frame = plant.latest_frame().map_err(plant_err)?;
            self.track(name, &frame, now_s, tracker)?;
            let silent_s = now_s - frame.time_s;
            if silent_s > p.camera_timeout_s {
                return Err(ServoError::CameraStopped {
                    leg: name,
                    silent_s,
                    last_sequence: frame.sequence,
                });
            }
            let visible_px = tracker.detection.and_then(|d| d.centroid_px());
            if visible_px.is_none() && now_s - tracker.last_seen_s > p.tool_lost_timeout_s {
                let reason = match tracker.detection {
                    Some(ToolDetection::NotVisible(r)) => r.to_string(),
                    _ => ToolNotVisible::NoBluePixels.to_string(),
                };
                return Err(ServoError::ToolLost {
                    leg: name,
                    lost_s: now_s - tracker.last_seen_s,
                    reason,
                });
            }
            let height_m = plant.tool_height_m().map_err(plant_err)?;
            let yaw_rad = if yaw_goal.is_some() || tracker.initial_yaw_rad.is_none() {
                let y = plant.tool_yaw_rad().map_err(plant_err)?;
                tracker.initial_yaw_rad.get_or_insert(y);
                Some(y)
            } else {
                None
            };

            let xy_error_px = leg
                .to_px
                .map(|t| visible_px.map_or(f64::INFINITY, |c| distance_px(c, t)));
            let xy_done = xy_error_px.is_none_or(|e| e <= p.reach_threshold_px);
            let z_done = leg
                .to_height_m
                .is_none_or(|z| (z - height_m).abs() <= p.height_threshold_m);
            let yaw_done = match (yaw_goal, yaw_rad) {
                (Some(goal), Some(y)) => {
                    law::yaw_error_rad(y, goal, p.half_turn_symmetric_tool).abs()
                        <= p.yaw_threshold_rad
                }
                _ => true,
            };
            if xy_done && z_done && yaw_done {
                plant
                    .send_velocity(VelocityCommand::ZERO)
                    .map_err(plant_err)?;
                return Ok(LegReport {
                    name,
                    to_px: leg.to_px,
                    to_height_m: leg.to_height_m,
                    start_s,
                    end_s: now_s,
                    ticks,
                    final_px: tracker.last_centroid_px,
                    final_error_px: xy_error_px,
                    final_height_m: height_m,
                    wall_s: 0.0,
                    physics_s: None,
                    render_s: None,
                });
            }
            if now_s - start_s > p.leg_timeout_s {
                let mut missing = Vec::new();
                if let Some(e) = xy_error_px.filter(|_| !xy_done) {
                    let target = leg.to_px.map_or_else(
                        || "its target".to_string(),
                        |[u, v]| format!("[{u:.0}, {v:.0}] px"),
                    );
                    missing.push(format!("tool {e:.1} px from {target}"));
                }
                if let Some(z) = leg.to_height_m.filter(|_| !z_done) {
                    missing.push(format!("height {height_m:.4} m, want {z:.4} m"));
                }
                if !yaw_done {
                    missing.push(format!("yaw {yaw_rad:?} rad, want {yaw_goal:?} rad"));
                }
                return Err(ServoError::LegTimeout {
                    leg: name,
                    elapsed_s: now_s - start_s,
                    remaining: missing.join(", "),
                });
            }

            let mut command = VelocityCommand::ZERO;
            // Tool not seen (yet): hold still until it is, or until the lost timeout fires.
            if let Some(tool_px) = visible_px {
                if let (Some(target), false) = (leg.to_px, xy_done) {
                    let v = law::xy_velocity(tool_px, target, p.speed_xy_m_per_s, &p.mounting)
                        .unwrap_or([f64::NAN; 2]);
                    command.vx_m_per_s = v[0];
                    command.vy_m_per_s = v[1];
                }
                if let (Some(z), false) = (leg.to_height_m, z_done) {
                    command.vz_m_per_s =
                        law::z_velocity(height_m, z, p.speed_z_m_per_s).unwrap_or(f64::NAN);
                }
                if let (Some(goal), Some(y), false) = (yaw_goal, yaw_rad, yaw_done) {
                    command.wz_rad_per_s =
                        law::yaw_rate(y, goal, p.yaw_rate_rad_per_s, p.half_turn_symmetric_tool)
                            .unwrap_or(f64::NAN);
                }
            }
            if !command.is_finite() {
                return Err(ServoError::InvalidCommand { leg: name, command });
            }
            plant.send_velocity(command).map_err(plant_err)?;
            plant.wait_control_period().map_err(plant_err)?;
            ticks += 1;
        }
    }

    /// Detects the tool on a new frame (once per frame sequence number).
    fn track(
        &self,
        leg: LegName,
        frame: &CameraFrame,
        now_s: f64,
        tracker: &mut Tracker,
    ) -> Result<(), ServoError> {
        if tracker.last_sequence == Some(frame.sequence) {
            return Ok(());
        }
        tracker.last_sequence = Some(frame.sequence);
        let t = std::time::Instant::now();
        let detection = self.vision.detect_tool(&frame.image);
        tracker.detect_wall += t.elapsed();
        let detection = detection.map_err(|e| ServoError::Detection {
            leg,
            message: e.to_string(),
        })?;
        if let Some(c) = detection.centroid_px() {
            // Seen at the frame's capture time (never later than now).
            tracker.last_seen_s = tracker.last_seen_s.max(frame.time_s.min(now_s));
            tracker.last_centroid_px = Some(c);
        }
        tracker.detection = Some(detection);
        Ok(())
    }
}
