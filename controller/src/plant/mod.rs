//! The plant boundary: everything the controller may know of the robot and its camera.
//!
//! One trait, [`Plant`], with one implementation per world: `fake::FakePlant` (always
//! compiled, for unit tests), `sim::SimPlant` (feature `sim`, default: the simulator and its
//! renderer) and, in a later issue, a Kinova Mico plant behind the `kinova` feature. The
//! controller sees images, the tool height and yaw as the arm reports them, and a clock —
//! exactly what it has on the real arm — and sends Cartesian velocity commands.
//!
//! Time: the controller calls [`Plant::wait_control_period`] between commands (10 ms, the
//! Kinova driver's 100 Hz). On the arm that is real time; in the simulator it steps physics,
//! and a new camera frame appears every ~33 ms of simulated time, so experiments run as fast as
//! the CPU allows and are deterministic.

use image::RgbImage;
use std::sync::Arc;
use std::time::Duration;

pub mod fake;
pub mod interrupt;
#[cfg(feature = "sim")]
pub mod sim;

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

/// The robot and its camera, as the controller sees them.
pub trait Plant {
    /// The latest camera frame (a new one arrives at the camera rate, 30 Hz).
    fn latest_frame(&mut self) -> Result<CameraFrame, PlantError>;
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
    /// Waits one control period (10 ms): real time on the arm, simulated time in the simulator.
    fn wait_control_period(&mut self) -> Result<(), PlantError>;
    /// Lets the material come to rest before an observation (simulator: until no grain moves;
    /// arm: a fixed pause), with the tool still.
    fn settle(&mut self) -> Result<(), PlantError>;
    /// The plant's clock, seconds.
    fn now_s(&self) -> f64;
    /// Wall time spent simulating, when the plant is a simulation (`None` on hardware). The
    /// controller only records it; it never decides anything from it.
    fn wall_times(&self) -> Option<PlantWallTimes> {
        None
    }
}
