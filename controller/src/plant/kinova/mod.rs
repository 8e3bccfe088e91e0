//! `KinovaPlant` (feature `kinova`): the real arm through the official kinova-ros driver over
//! ROS1, and the camera on a `sensor_msgs/Image` topic.
//!
//! A ROS node (roslibrust) runs on a small tokio runtime the plant owns, with three tasks:
//! - the **command stream**: every 10 ms (the driver's 100 Hz; it stops the arm without it)
//!   the current command passes the [`SafetyGate`] with the latest readings and is published
//!   as `kinova_msgs/PoseVelocity` on `/<robot>_driver/in/cartesian_velocity` (or, dry run,
//!   logged). Zero is sent while the arm is stopped, so a silent camera or pose stops the arm
//!   within one period even while the controller's thread is busy;
//! - the **tool pose**: `geometry_msgs/PoseStamped` on `/<robot>_driver/out/tool_pose`;
//! - the **camera**: the latest frame, stamped with its arrival on the plant's clock.
//!
//! The controller's calls read that state and set the command; the clock is the wall clock
//! from the plant's start. A safety stop latches: every later motion is refused with the
//! reason until [`Arm::go_home`] (the operator's recovery) clears it.

pub mod msgs;

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use roslibrust::ros1::NodeHandle;

use super::arm_config::ArmConfig;
use super::safety::{Readings, SafetyGate, SafetyStop};
use super::{Arm, Camera, CameraFrame, Clock, Plant, PlantError, VelocityCommand};
use msgs::{geometry_msgs, kinova_msgs, sensor_msgs};

/// The control period, s (the driver's 100 Hz).
pub const CONTROL_PERIOD_S: f64 = 0.01;

/// Most commands a dry run keeps (100 s at 100 Hz); older ones are dropped.
pub const MAX_DRY_RUN_LOG: usize = 10_000;

/// How long [`KinovaPlant::connect`] waits for the first frame and the first tool pose.
pub const FIRST_READINGS_TIMEOUT: Duration = Duration::from_secs(10);

/// How long the plant waits for the ROS master, the driver's home service and its answer.
const ROS_TIMEOUT: Duration = Duration::from_secs(30);

/// One command the stream sent (or, dry run, would have sent).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamedCommand {
    /// When, on the plant's clock, s.
    pub time_s: f64,
    /// What.
    pub command: VelocityCommand,
}

/// The last tool pose.
#[derive(Debug, Clone, Copy, PartialEq)]
struct PoseReading {
    time_s: f64,
    position_m: [f64; 3],
    yaw_rad: f64,
}

/// What the tasks and the controller's calls share.
#[derive(Debug, Default)]
struct Shared {
    frame: Option<CameraFrame>,
    frames: u64,
    camera_error: Option<String>,
    pose: Option<PoseReading>,
    command: VelocityCommand,
    latched: Option<SafetyStop>,
    streamed: u64,
    stream_error: Option<String>,
    dry_log: VecDeque<StreamedCommand>,
}

impl Shared {
    fn readings(&self) -> Readings {
        Readings {
            last_frame_s: self.frame.as_ref().map(|f| f.time_s),
            last_pose_s: self.pose.map(|p| p.time_s),
            position_m: self.pose.map_or([0.0; 3], |p| p.position_m),
        }
    }
}

/// The Kinova arm and its camera over ROS1.
pub struct KinovaPlant {
    runtime: tokio::runtime::Runtime,
    node: NodeHandle,
    shared: Arc<Mutex<Shared>>,
    gate: Arc<SafetyGate>,
    config: ArmConfig,
    start: Instant,
    next_tick: Instant,
    shutdown: Arc<AtomicBool>,
}

impl std::fmt::Debug for KinovaPlant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("KinovaPlant")
            .field("robot", &self.config.robot_name)
            .field("master", &self.config.ros.master_uri)
            .field("dry_run", &self.config.dry_run)
            .finish_non_exhaustive()
    }
}

fn hw(what: &str) -> impl Fn(String) -> PlantError + '_ {
    move |e| PlantError::Hardware(format!("{what}: {e}"))
}

fn lock(shared: &Mutex<Shared>) -> MutexGuard<'_, Shared> {
    // A task that panicked while holding the lock left plain data behind: keep using it.
    shared
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

impl KinovaPlant {
    /// Connects to the ROS master of `config`, subscribes to the camera and the tool pose, and
    /// starts the command stream (zero until the first command).
    pub fn connect(config: ArmConfig) -> Result<Self, PlantError> {
        config.require_build()?;
        let gate = Arc::new(SafetyGate::new(config.safety.clone()).map_err(PlantError::Hardware)?);
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .thread_name("sandservo-ros")
            .enable_all()
            .build()
            .map_err(|e| hw("tokio runtime")(e.to_string()))?;
        let start = Instant::now();
        let shared = Arc::new(Mutex::new(Shared::default()));
        let shutdown = Arc::new(AtomicBool::new(false));
        let node = runtime.block_on(async {
            tokio::time::timeout(
                ROS_TIMEOUT,
                NodeHandle::new(&config.ros.master_uri, "sandservo_controller"),
            )
            .await
            .map_err(|_| {
                format!(
                    "no answer from {} in {ROS_TIMEOUT:?}",
                    config.ros.master_uri
                )
            })?
            .map_err(|e| e.to_string())
        });
        let node = node.map_err(hw("ROS master"))?;
        let plant = Self {
            runtime,
            node,
            shared,
            gate,
            config,
            start,
            next_tick: start,
            shutdown,
        };
        plant.spawn_tasks()?;
        plant.wait_for_readings()?;
        Ok(plant)
    }

    /// Waits for the first camera frame and the first tool pose (the controller's first call
    /// needs both), at most [`FIRST_READINGS_TIMEOUT`].
    fn wait_for_readings(&self) -> Result<(), PlantError> {
        let t = Instant::now();
        loop {
            let (frame, pose) = {
                let s = lock(&self.shared);
                (s.frame.is_some(), s.pose.is_some())
            };
            if frame && pose {
                return Ok(());
            }
            if t.elapsed() > FIRST_READINGS_TIMEOUT {
                let missing: Vec<String> = [
                    (!frame)
                        .then(|| format!("no camera frame on {}", self.config.ros.camera_topic)),
                    (!pose).then(|| format!("no tool pose on {}", self.config.tool_pose_topic())),
                ]
                .into_iter()
                .flatten()
                .collect();
                return Err(PlantError::Hardware(format!(
                    "{} within {FIRST_READINGS_TIMEOUT:?} of connecting",
                    missing.join(" and ")
                )));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    fn spawn_tasks(&self) -> Result<(), PlantError> {
        let c = &self.config;
        let (node, start) = (self.node.clone(), self.start);
        let camera = self
            .runtime
            .block_on(node.subscribe::<sensor_msgs::Image>(&c.ros.camera_topic, 2))
            .map_err(|e| hw("camera topic")(e.to_string()))?;
        let pose = self
            .runtime
            .block_on(node.subscribe::<geometry_msgs::PoseStamped>(&c.tool_pose_topic(), 10))
            .map_err(|e| hw("tool pose topic")(e.to_string()))?;
        let publisher = if c.dry_run {
            None
        } else {
            Some(
                self.runtime
                    .block_on(node.advertise::<kinova_msgs::PoseVelocity>(
                        &c.cartesian_velocity_topic(),
                        10,
                        false,
                    ))
                    .map_err(|e| hw("velocity topic")(e.to_string()))?,
            )
        };
        let shared = Arc::clone(&self.shared);
        self.runtime.spawn(async move {
            let mut camera = camera;
            while let Some(msg) = camera.next().await {
                let now_s = start.elapsed().as_secs_f64();
                let mut s = lock(&shared);
                match msg
                    .map_err(|e| e.to_string())
                    .and_then(|m| msgs::rgb_image(&m))
                {
                    Ok(image) => {
                        s.frames += 1;
                        s.frame = Some(CameraFrame {
                            image: Arc::new(image),
                            time_s: now_s,
                            sequence: s.frames,
                        });
                        s.camera_error = None;
                    }
                    Err(e) => s.camera_error = Some(e),
                }
            }
        });
        let shared = Arc::clone(&self.shared);
        let floor_z_m = c.floor_z_m;
        self.runtime.spawn(async move {
            let mut pose = pose;
            while let Some(msg) = pose.next().await {
                let Ok(msg) = msg else { continue };
                let p = &msg.pose;
                let reading = PoseReading {
                    time_s: start.elapsed().as_secs_f64(),
                    position_m: [p.position.x, p.position.y, p.position.z - floor_z_m],
                    yaw_rad: msgs::yaw_rad(&p.orientation),
                };
                if reading.position_m.iter().all(|v| v.is_finite()) && reading.yaw_rad.is_finite() {
                    lock(&shared).pose = Some(reading);
                }
            }
        });
        let (shared, gate, shutdown) = (
            Arc::clone(&self.shared),
            Arc::clone(&self.gate),
            Arc::clone(&self.shutdown),
        );
        let period = Duration::from_secs_f64(1.0 / c.command_rate_hz);
        self.runtime.spawn(async move {
            let mut ticks = tokio::time::interval(period);
            ticks.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
            while !shutdown.load(Ordering::SeqCst) {
                ticks.tick().await;
                let now_s = start.elapsed().as_secs_f64();
                let command = {
                    let mut s = lock(&shared);
                    let wanted = if s.latched.is_some() {
                        VelocityCommand::ZERO
                    } else {
                        s.command
                    };
                    let gated = if wanted == VelocityCommand::ZERO {
                        VelocityCommand::ZERO
                    } else {
                        match gate.gate(now_s, &s.readings(), wanted) {
                            Ok(g) => g.command,
                            Err(stop) => {
                                s.latched = Some(stop);
                                s.command = VelocityCommand::ZERO;
                                VelocityCommand::ZERO
                            }
                        }
                    };
                    s.streamed += 1;
                    if publisher.is_none() {
                        if s.dry_log.len() == MAX_DRY_RUN_LOG {
                            s.dry_log.pop_front();
                        }
                        s.dry_log.push_back(StreamedCommand {
                            time_s: now_s,
                            command: gated,
                        });
                    }
                    gated
                };
                if let Some(p) = &publisher
                    && let Err(e) = p.publish(&msgs::pose_velocity(command)).await
                {
                    lock(&shared).stream_error = Some(e.to_string());
                }
            }
        });
        Ok(())
    }

    /// Commands the stream has sent so far.
    pub fn streamed(&self) -> u64 {
        lock(&self.shared).streamed
    }

    /// A dry run's commands (the last [`MAX_DRY_RUN_LOG`]).
    pub fn dry_run_log(&self) -> Vec<StreamedCommand> {
        lock(&self.shared).dry_log.iter().copied().collect()
    }

    /// The arm file.
    pub fn config(&self) -> &ArmConfig {
        &self.config
    }

    fn now(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    /// Latches a stop, zeroes the command, and returns the error.
    fn safety_stop(s: &mut Shared, stop: SafetyStop) -> PlantError {
        s.command = VelocityCommand::ZERO;
        s.latched = Some(stop.clone());
        PlantError::Safety(stop)
    }

    fn pose(&self) -> Result<PoseReading, PlantError> {
        let now_s = self.now();
        let mut s = lock(&self.shared);
        let limit_s = self.gate.limits().tool_pose_silence_s;
        match s.pose {
            Some(p) if now_s - p.time_s <= limit_s => Ok(p),
            p => Err(Self::safety_stop(
                &mut s,
                SafetyStop::ToolPoseSilent {
                    silent_s: p.map_or(f64::INFINITY, |p| now_s - p.time_s),
                    limit_s,
                },
            )),
        }
    }
}

impl Camera for KinovaPlant {
    fn latest_frame(&mut self) -> Result<CameraFrame, PlantError> {
        let now_s = self.now();
        let mut s = lock(&self.shared);
        if let Some(e) = s.camera_error.clone() {
            s.command = VelocityCommand::ZERO;
            return Err(PlantError::Hardware(format!("camera: {e}")));
        }
        let limit_s = self.gate.limits().camera_silence_s;
        match &s.frame {
            Some(f) if now_s - f.time_s <= limit_s => Ok(f.clone()),
            f => {
                let (silent_s, last_sequence) = f
                    .as_ref()
                    .map_or((f64::INFINITY, 0), |f| (now_s - f.time_s, f.sequence));
                s.command = VelocityCommand::ZERO;
                s.latched = Some(SafetyStop::CameraSilent { silent_s, limit_s });
                Err(PlantError::CameraStopped {
                    silent_s,
                    last_sequence,
                })
            }
        }
    }
}

impl Arm for KinovaPlant {
    fn tool_height_m(&mut self) -> Result<f64, PlantError> {
        Ok(self.pose()?.position_m[2])
    }

    fn tool_yaw_rad(&mut self) -> Result<f64, PlantError> {
        Ok(self.pose()?.yaw_rad)
    }

    fn send_velocity(&mut self, command: VelocityCommand) -> Result<(), PlantError> {
        let now_s = self.now();
        let mut s = lock(&self.shared);
        if let Some(e) = s.stream_error.clone() {
            s.command = VelocityCommand::ZERO;
            return Err(PlantError::Hardware(format!("velocity stream: {e}")));
        }
        if let Some(stop) = s.latched.clone() {
            s.command = VelocityCommand::ZERO;
            return Err(PlantError::Safety(stop));
        }
        if command == VelocityCommand::ZERO {
            s.command = command;
            return Ok(());
        }
        match self.gate.gate(now_s, &s.readings(), command) {
            Ok(_) => {
                s.command = command;
                Ok(())
            }
            Err(SafetyStop::NonFinite { command }) => {
                s.command = VelocityCommand::ZERO;
                Err(PlantError::CommandRefused {
                    command,
                    reason: "non-finite component".into(),
                })
            }
            Err(stop) => Err(Self::safety_stop(&mut s, stop)),
        }
    }

    fn stop(&mut self) -> Result<(), PlantError> {
        lock(&self.shared).command = VelocityCommand::ZERO;
        Ok(())
    }

    fn go_home(&mut self) -> Result<(), PlantError> {
        lock(&self.shared).command = VelocityCommand::ZERO;
        let service = self.config.home_arm_service();
        let node = self.node.clone();
        let answer = self.runtime.block_on(async move {
            let client = node
                .service_client::<kinova_msgs::HomeArm>(&service)
                .await
                .map_err(|e| e.to_string())?;
            tokio::time::timeout(ROS_TIMEOUT, client.call(&kinova_msgs::HomeArmRequest {}))
                .await
                .map_err(|_| format!("no answer in {ROS_TIMEOUT:?}"))?
                .map_err(|e| e.to_string())
        });
        answer.map_err(hw("home_arm service"))?;
        lock(&self.shared).latched = None;
        Ok(())
    }
}

impl Clock for KinovaPlant {
    fn now_s(&self) -> f64 {
        self.now()
    }

    fn wait_control_period(&mut self) -> Result<(), PlantError> {
        let period = Duration::from_secs_f64(CONTROL_PERIOD_S);
        let now = Instant::now();
        // Keep the 10 ms grid; after a stall (longer than a period) start a new one.
        self.next_tick = if self.next_tick + period < now {
            now + period
        } else {
            self.next_tick + period
        };
        std::thread::sleep(self.next_tick.saturating_duration_since(now));
        Ok(())
    }
}

/// A hardware plant: no simulation behind it.
impl Plant for KinovaPlant {}

impl Drop for KinovaPlant {
    fn drop(&mut self) {
        // Zero first, then let the stream send it for a few periods before it ends.
        lock(&self.shared).command = VelocityCommand::ZERO;
        std::thread::sleep(Duration::from_millis(50));
        self.shutdown.store(true, Ordering::SeqCst);
    }
}
