//! The plant boundary: everything the controller may know of the robot and its camera.
//!
//! Three capabilities, as the hardware has them: the [`Camera`] (latest frame), the [`Arm`]
//! (velocity command, stop, home, tool height and yaw) and the [`Clock`]. What only a
//! simulator can do (let the sand settle, report its wall time) is the separate
//! [`Simulation`], which a hardware plant does not implement. [`Plant`] is what the shaping
//! loop takes: the three capabilities and, when there is one, the simulation behind them.
//! Implementations: `fake::FakePlant` (always compiled, for unit tests), `sim::SimPlant`
//! (feature `sim`, default: the simulator and its renderer) and, in a later issue, a Kinova
//! Mico plant behind the `kinova` feature. The controller sees images, the tool height and
//! yaw as the arm reports them, and a clock — exactly what it has on the real arm — and sends
//! Cartesian velocity commands.
//!
//! A wrapper that adds behaviour to a plant (stop on request, collect frames, record ground
//! truth) implements [`wrap::PlantHooks`] and is a [`wrap::Wrapped`]: the forwarding is
//! written once, there.
//!
//! Time: the controller calls [`Clock::wait_control_period`] between commands (10 ms, the
//! Kinova driver's 100 Hz). On the arm that is real time; in the simulator it steps physics,
//! and a new camera frame appears every ~33 ms of simulated time, so experiments run as fast as
//! the CPU allows and are deterministic.

use image::RgbImage;
use std::sync::Arc;
use std::time::Duration;

pub mod arm_config;
pub mod fake;
pub mod interrupt;
#[cfg(feature = "kinova")]
pub mod kinova;
pub mod safety;
#[cfg(feature = "sim")]
pub mod sim;
pub mod wrap;

/// One camera image with its capture time.
#[derive(Debug, Clone)]
pub struct CameraFrame {
    /// The RGB image (640 x 480 on the paper's RealSense). Shared: the controller polls the
    /// latest frame every control period, and a clone must not copy the pixels.
    pub image: Arc<RgbImage>,
    /// Capture time on the plant's clock, seconds.
    pub time_s: f64,
    /// Frame counter, increasing by one per new frame.
    pub sequence: u64,
}

/// A Cartesian velocity command in the robot base frame, as the Kinova driver takes it.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct VelocityCommand {
    /// Linear velocity along base `x`, m/s.
    pub vx_m_per_s: f64,
    /// Linear velocity along base `y`, m/s.
    pub vy_m_per_s: f64,
    /// Linear velocity along base `z` (up), m/s.
    pub vz_m_per_s: f64,
    /// Yaw rate about base `z`, rad/s.
    pub wz_rad_per_s: f64,
}

impl VelocityCommand {
    /// The zero command.
    pub const ZERO: VelocityCommand = VelocityCommand {
        vx_m_per_s: 0.0,
        vy_m_per_s: 0.0,
        vz_m_per_s: 0.0,
        wz_rad_per_s: 0.0,
    };

    /// The components `[vx, vy, vz, wz]`.
    pub fn components(&self) -> [f64; 4] {
        [
            self.vx_m_per_s,
            self.vy_m_per_s,
            self.vz_m_per_s,
            self.wz_rad_per_s,
        ]
    }

    /// Whether every component is finite.
    pub fn is_finite(&self) -> bool {
        self.components().iter().all(|v| v.is_finite())
    }
}

/// What a plant can fail at. Every failure leaves the arm stopped.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlantError {
    /// The camera delivered no new frame for too long.
    #[error("camera stopped: no new frame for {silent_s:.2} s (last frame {last_sequence})")]
    CameraStopped {
        /// Seconds without a frame.
        silent_s: f64,
        /// Sequence number of the last frame received.
        last_sequence: u64,
    },
    /// A command was refused (non-finite component, out of limits); the arm was stopped.
    #[error("command {command:?} refused: {reason}; arm stopped")]
    CommandRefused {
        /// The command.
        command: VelocityCommand,
        /// Why.
        reason: String,
    },
    /// The simulator failed.
    #[error("simulator: {0}")]
    Sim(String),
    /// The hardware (driver, connection) failed.
    #[error("hardware: {0}")]
    Hardware(String),
    /// A stop was requested ([`interrupt::StopRequest`]); the arm was stopped first.
    #[error("interrupted (stop request {reason}); arm stopped")]
    Interrupted {
        /// The request's reason (the CLI stores the signal number).
        reason: usize,
    },
    /// The safety gate stopped the arm ([`safety::SafetyGate`]).
    #[error("safety stop: {0}; arm stopped")]
    Safety(#[from] safety::SafetyStop),
    /// A simulator-only call on a plant that is not simulated.
    #[error("`{what}` needs a simulated plant; this one is hardware")]
    NotSimulated {
        /// The call.
        what: &'static str,
    },
    /// The plant was asked for a feature this build does not have.
    #[error("built without `{feature}`: rebuild with --features {feature}")]
    NotBuilt {
        /// The cargo feature.
        feature: &'static str,
    },
}

/// Where a plant's wall-clock time went, cumulative since it was built (benchmarks and
/// reports; a simulated plant knows this, a real arm does not).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PlantWallTimes {
    /// Stepping the physics, wall.
    pub physics: Duration,
    /// Rendering camera frames, wall.
    pub render: Duration,
    /// Camera frames rendered.
    pub frames: u64,
    /// Of those, frames that had to redraw moved sand (the rest reused the cached sand layer).
    pub sand_frames: u64,
}

/// The camera above the sandbox: the latest frame, as on the RealSense topic.
pub trait Camera {
    /// The latest camera frame (a new one arrives at the camera rate, 30 Hz).
    fn latest_frame(&mut self) -> Result<CameraFrame, PlantError>;
}

/// The arm: what the Kinova driver takes (Cartesian velocity, stop, home) and what it reports
/// (the tool's height and yaw).
pub trait Arm {
    /// Height of the tool centre point above the sandbox floor, metres, as the arm reports it.
    fn tool_height_m(&mut self) -> Result<f64, PlantError>;
    /// Yaw of the tool about the base `z`, radians, as the arm reports it.
    fn tool_yaw_rad(&mut self) -> Result<f64, PlantError>;
    /// Sends a velocity command, held until the next one (or the watchdog). A non-finite
    /// command is refused and stops the arm.
    fn send_velocity(&mut self, command: VelocityCommand) -> Result<(), PlantError>;
    /// Stops the arm. Safe to call at any time, also after an error.
    fn stop(&mut self) -> Result<(), PlantError>;
    /// Moves the arm to its stored home pose (start-up and recovery; the shaping loop reaches
    /// the home pixel `H` by visual servoing instead).
    fn go_home(&mut self) -> Result<(), PlantError>;
}

/// The plant's clock.
pub trait Clock {
    /// The plant's clock, seconds.
    fn now_s(&self) -> f64;
    /// Waits one control period (10 ms): real time on the arm, simulated time in the simulator.
    fn wait_control_period(&mut self) -> Result<(), PlantError>;
}

/// What only a simulated world can do: it is not part of the hardware interface, and a real
/// arm has no implementation of it.
pub trait Simulation {
    /// Lets the material come to rest before an observation (until no grain moves), with the
    /// tool still. On the arm the loop waits [`crate::params::ServoParams::hardware_settle_s`]
    /// of its clock instead.
    fn settle(&mut self) -> Result<(), PlantError>;
    /// Wall time spent simulating (`None` when the simulation does not keep it). The
    /// controller only records it; it never decides anything from it.
    fn wall_times(&self) -> Option<PlantWallTimes>;
}

/// The robot and its camera, as the shaping loop takes them: a [`Camera`], an [`Arm`] and a
/// [`Clock`], and the [`Simulation`] behind them when there is one. A hardware plant
/// implements the three capabilities and keeps both defaults (`impl Plant for MyArm {}`).
pub trait Plant: Camera + Arm + Clock {
    /// The simulation behind the plant, if it is simulated.
    fn simulation(&self) -> Option<&dyn Simulation> {
        None
    }
    /// The simulation behind the plant, mutably, if it is simulated.
    fn simulation_mut(&mut self) -> Option<&mut dyn Simulation> {
        None
    }
}

/// Most control periods [`settle_or_pause`] waits for its pause to pass on the plant's clock
/// before it calls the clock stuck (10,000 periods: 100 s at the Kinova's 10 ms).
const MAX_PAUSE_PERIODS: u32 = 10_000;

/// Lets the world come to rest before an observation, with the arm stopped: a simulated
/// plant settles ([`Simulation::settle`]); any other waits `pause_s` of its clock.
pub fn settle_or_pause<P: Plant + ?Sized>(plant: &mut P, pause_s: f64) -> Result<(), PlantError> {
    plant.stop()?;
    if let Some(sim) = plant.simulation_mut() {
        return sim.settle();
    }
    let start_s = plant.now_s();
    for _ in 0..MAX_PAUSE_PERIODS {
        if plant.now_s() - start_s >= pause_s {
            return Ok(());
        }
        plant.wait_control_period()?;
    }
    Err(PlantError::Hardware(format!(
        "the clock did not pass a {pause_s} s pause in {MAX_PAUSE_PERIODS} control periods \
         (from {start_s} s to {} s)",
        plant.now_s()
    )))
}

/// The plant's wall times when it is a simulation that keeps them.
pub fn wall_times<P: Plant + ?Sized>(plant: &P) -> Option<PlantWallTimes> {
    plant.simulation().and_then(|s| s.wall_times())
}
