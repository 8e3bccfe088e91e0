//! The simulator behind the Kinova driver's ROS interface (feature `kinova`), so that the
//! controller built for the arm runs unchanged over real ROS: `sandservo-sim-driver`.
//!
//! It speaks what kinova-ros speaks: it takes `kinova_msgs/PoseVelocity` on
//! `/<robot>_driver/in/cartesian_velocity` with the driver's semantics (a command holds for
//! [`WATCHDOG_S`] and the tool stops without a new one), publishes `geometry_msgs/PoseStamped`
//! on `/<robot>_driver/out/tool_pose` and the camera's `sensor_msgs/Image` (rgb8) at 30 Hz of
//! simulated time, and serves `/<robot>_driver/in/home_arm`. The world advances in 10 ms
//! steps paced to the wall clock; where the physics and the rendering are slower than real
//! time it runs as fast as it can (the controller's loop is closed through the images, so it
//! only gets slower). Every velocity message received is logged with its arrival time (the
//! "bag"), the measure of the command stream's rate.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use roslibrust::ros1::NodeHandle;
use sandservo_controller::plant::arm_config::ArmConfig;
use sandservo_controller::plant::interrupt::StopRequest;
use sandservo_controller::plant::kinova::msgs::{
    self, geometry_msgs, kinova_msgs, sensor_msgs, std_msgs,
};
use sandservo_controller::plant::sim::{SimPlant, SimPlantConfig};
use sandservo_controller::plant::{Arm, Camera, Clock, VelocityCommand};
use sandservo_scenes::Scene;
use sandservo_sim::SimConfig;
use sandservo_sim::render::{CameraEffects, RenderConfig};
use sandservo_sim::scenario;
use serde::{Deserialize, Serialize};

/// A velocity command holds this long after it arrives, s; then the tool stops (the driver's
/// watchdog: it needs the 100 Hz stream).
pub const WATCHDOG_S: f64 = 0.05;

/// Most messages the bag keeps (an hour at 100 Hz); later ones are counted, not kept.
pub const MAX_BAG_MESSAGES: usize = 360_000;

/// What the driver is asked to do.
#[derive(Debug, Clone)]
pub struct DriverOptions {
    /// The scene whose world is simulated (its initial state; its desired state is made too).
    pub scene: Scene,
    /// The arm file: the robot name (the topics), the ROS master and the camera topic.
    pub arm: ArmConfig,
    /// Where to write the desired image `I*` before serving (the controller's `--desired`).
    pub desired_out: Option<PathBuf>,
    /// Where to write the bag when the driver stops.
    pub bag_out: Option<PathBuf>,
    /// Stop publishing camera images once the tool first goes below this height, m: a camera
    /// that dies in the middle of an action (the safety test).
    pub camera_dies_below_m: Option<f64>,
}

/// One velocity message as it arrived.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BagEntry {
    /// Arrival, s since the driver started serving.
    pub t_s: f64,
    /// `[vx, vy, vz, wz]`, m/s and rad/s.
    pub command: [f64; 4],
}

/// The bag: every velocity message received, and when the camera died (if it did).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Bag {
    /// The messages, in arrival order.
    pub messages: Vec<BagEntry>,
    /// Messages received beyond [`MAX_BAG_MESSAGES`].
    pub dropped: u64,
    /// Messages refused (roll/pitch rates, non-finite).
    pub refused: u64,
    /// When the camera stopped publishing, s since serving started.
    pub camera_died_s: Option<f64>,
    /// When serving started, s since the Unix epoch (to line the bag up with other clocks).
    pub serving_since_unix_s: f64,
    /// Simulated seconds served.
    pub sim_s: f64,
    /// Wall seconds served.
    pub wall_s: f64,
}

impl Bag {
    /// Messages per second in each whole second from the first message to the last.
    pub fn rate_per_second(&self) -> Vec<usize> {
        let (Some(first), Some(last)) = (self.messages.first(), self.messages.last()) else {
            return Vec::new();
        };
        let seconds = (last.t_s - first.t_s).floor() as usize;
        let mut counts = vec![0; seconds];
        for m in &self.messages {
            let i = (m.t_s - first.t_s).floor() as usize;
            if let Some(c) = counts.get_mut(i) {
                *c += 1;
            }
        }
        counts
    }
}

#[derive(Debug, Default)]
struct Received {
    latest: Option<(Instant, VelocityCommand)>,
    bag: Bag,
}

fn lock(m: &Mutex<Received>) -> MutexGuard<'_, Received> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Builds the world, connects, prints `ready` on stdout, and serves until `stop` is
/// requested; returns the bag (also written to `bag_out`).
pub fn serve(options: &DriverOptions, stop: &StopRequest) -> Result<Bag> {
    let scene = &options.scene;
    let render = RenderConfig {
        effects: CameraEffects::realsense(scene.seed),
        ..RenderConfig::default()
    };
    let prepared = scenario::prepare(scene, SimConfig::default(), render)
        .with_context(|| format!("preparing scene `{}`", scene.name))?;
    let (mut plant, desired) = SimPlant::from_scenario(prepared, scene, SimPlantConfig::default())
        .context("simulated plant")?;
    if let Some(path) = &options.desired_out {
        desired
            .save(path)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    let arm = &options.arm;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("tokio runtime")?;
    let node = runtime
        .block_on(NodeHandle::new(&arm.ros.master_uri, "sandservo_sim_driver"))
        .with_context(|| format!("ROS master {}", arm.ros.master_uri))?;
    let pose_pub = runtime
        .block_on(node.advertise::<geometry_msgs::PoseStamped>(&arm.tool_pose_topic(), 10, false))
        .context("tool pose topic")?;
    let image_pub = runtime
        .block_on(node.advertise::<sensor_msgs::Image>(&arm.ros.camera_topic, 2, false))
        .context("camera topic")?;
    let mut commands = runtime
        .block_on(node.subscribe::<kinova_msgs::PoseVelocity>(&arm.cartesian_velocity_topic(), 100))
        .context("velocity topic")?;
    let home_requested = Arc::new(AtomicBool::new(false));
    let homed = Arc::new(AtomicBool::new(false));
    let (req, done) = (Arc::clone(&home_requested), Arc::clone(&homed));
    let _home_service = runtime
        .block_on(node.advertise_service::<kinova_msgs::HomeArm, _>(
            &arm.home_arm_service(),
            move |_request| {
                done.store(false, Ordering::SeqCst);
                req.store(true, Ordering::SeqCst);
                // The real driver answers once the arm is home.
                let t = Instant::now();
                while !done.load(Ordering::SeqCst) && t.elapsed() < Duration::from_secs(30) {
                    std::thread::sleep(Duration::from_millis(5));
                }
                Ok(kinova_msgs::HomeArmResponse {
                    homearm_result: "KINOVA ARM HAS BEEN RETURNED HOME".into(),
                })
            },
        ))
        .context("home_arm service")?;

    let received = Arc::new(Mutex::new(Received::default()));
    let start = Instant::now();
    lock(&received).bag.serving_since_unix_s = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64());
    let rx = Arc::clone(&received);
    runtime.spawn(async move {
        while let Some(msg) = commands.next().await {
            let now = Instant::now();
            let mut r = lock(&rx);
            match msg
                .map_err(|e| e.to_string())
                .and_then(|m| msgs::velocity_command(&m))
            {
                Ok(c) => {
                    r.latest = Some((now, c));
                    if r.bag.messages.len() < MAX_BAG_MESSAGES {
                        r.bag.messages.push(BagEntry {
                            t_s: now.duration_since(start).as_secs_f64(),
                            command: c.components(),
                        });
                    } else {
                        r.bag.dropped += 1;
                    }
                }
                Err(_) => r.bag.refused += 1,
            }
        }
    });
    println!("ready");
    let period = Duration::from_secs_f64(sandservo_controller::plant::kinova::CONTROL_PERIOD_S);
    let mut next = Instant::now();
    let mut last_sequence = None;
    let mut camera_dead = false;
    let mut seq: u32 = 0;
    while stop.requested().is_none() {
        let command = match lock(&received).latest {
            Some((t, c)) if t.elapsed().as_secs_f64() <= WATCHDOG_S => c,
            _ => VelocityCommand::ZERO,
        };
        if plant.send_velocity(command).is_err() {
            plant.stop().ok();
        }
        plant.wait_control_period().context("simulating")?;
        if home_requested.swap(false, Ordering::SeqCst) {
            plant.go_home().context("homing")?;
            homed.store(true, Ordering::SeqCst);
        }
        let pose = plant.world().tool_pose();
        seq = seq.wrapping_add(1);
        let header = std_msgs::Header {
            seq,
            frame_id: format!("{}_link_base", arm.robot_name),
            ..Default::default()
        };
        let p = pose.position_m;
        let msg = geometry_msgs::PoseStamped {
            header: header.clone(),
            pose: geometry_msgs::Pose {
                position: geometry_msgs::Point {
                    x: p[0],
                    y: p[1],
                    z: p[2] + arm.floor_z_m,
                },
                orientation: msgs::quaternion_from_yaw(pose.yaw_rad),
            },
        };
        runtime
            .block_on(pose_pub.publish(&msg))
            .context("publishing the tool pose")?;
        if let Some(below) = options.camera_dies_below_m
            && !camera_dead
            && p[2] < below
        {
            camera_dead = true;
            lock(&received).bag.camera_died_s = Some(start.elapsed().as_secs_f64());
        }
        if !camera_dead {
            let frame = plant.latest_frame().context("rendering")?;
            if last_sequence != Some(frame.sequence) {
                last_sequence = Some(frame.sequence);
                runtime
                    .block_on(image_pub.publish(&msgs::image_msg(&frame.image, header)))
                    .context("publishing the camera image")?;
            }
        }
        next += period;
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        } else {
            // Slower than real time: do not try to catch up.
            next = now;
        }
    }
    plant.stop().ok();
    let mut bag = std::mem::take(&mut lock(&received).bag);
    bag.sim_s = plant.now_s();
    bag.wall_s = start.elapsed().as_secs_f64();
    if let Some(path) = &options.bag_out {
        std::fs::write(path, serde_json::to_string(&bag)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(bag)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rate_is_counted_per_whole_second() {
        let messages = (0..250)
            .map(|i| BagEntry {
                t_s: 1.0 + f64::from(i) * 0.01,
                command: [0.0; 4],
            })
            .collect();
        let bag = Bag {
            messages,
            ..Bag::default()
        };
        assert_eq!(bag.rate_per_second(), vec![100, 100]);
        assert!(Bag::default().rate_per_second().is_empty());
    }
}
