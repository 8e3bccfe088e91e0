//! Synthetic demonstrations: a scripted demonstrator pushes the simulated sand as the paper's
//! participants did (Sect. 5.4.1: varied start, depth, direction and speed, retreating
//! between pushes), while the camera records at its frame rate with the tool in view. The
//! frames go to the same triplet extraction as the human recordings.
//!
//! The demonstrator stands in for a person looking at the sandbox: it plans from the grains
//! (ground truth) and drives the tool through the plant's velocity interface, at the plant's
//! control rate. Everything is seeded: the same scene, config and seed record the same frames.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sandservo_controller::error::ControllerError;
use sandservo_controller::plant::sim::SimPlant;
use sandservo_controller::plant::{
    Arm, Camera as _, CameraFrame, Clock, PlantError, Simulation, VelocityCommand,
};
use sandservo_sim::camera::Camera;
use sandservo_sim::tool::ToolCommand;
use serde::{Deserialize, Serialize};

/// How the demonstrator pushes. Ranges are drawn uniformly per push.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DemoConfig {
    /// Pushes to make.
    pub pushes: usize,
    /// Where the tool comes down, outside the sand's edge, metres.
    pub start_gap_m: [f64; 2],
    /// How far past the edge the push ends, metres (the human pushes' 21–100 px at
    /// ~0.6 mm/px).
    pub depth_m: [f64; 2],
    /// Deviation of the push from straight into the sand, degrees either way.
    pub angle_deg: f64,
    /// Pushing speed, m/s.
    pub push_speed_m_per_s: [f64; 2],
    /// Travel speed between pushes, m/s.
    pub travel_speed_m_per_s: f64,
    /// Vertical speed, m/s.
    pub vertical_speed_m_per_s: f64,
    /// Pause at the retreat point, seconds (the tool stands still: a breakpoint).
    pub pause_s: [f64; 2],
    /// The push rows are drawn from this central share of the sand's extent across the push.
    pub row_share: f64,
    /// Longest time one move may take, seconds (a stuck tool fails the recording).
    pub move_timeout_s: f64,
}

impl Default for DemoConfig {
    fn default() -> Self {
        Self {
            pushes: 6,
            start_gap_m: [0.008, 0.02],
            depth_m: [0.015, 0.05],
            angle_deg: 25.0,
            push_speed_m_per_s: [0.015, 0.04],
            travel_speed_m_per_s: 0.06,
            vertical_speed_m_per_s: 0.05,
            pause_s: [0.3, 0.8],
            row_share: 0.8,
            move_timeout_s: 20.0,
        }
    }
}

impl DemoConfig {
    /// Checks the ranges.
    pub fn validate(&self) -> Result<(), String> {
        let range = |name: &str, r: [f64; 2], positive: bool| {
            let ok = r.iter().all(|x| x.is_finite())
                && r[0] <= r[1]
                && (if positive { r[0] > 0.0 } else { r[0] >= 0.0 });
            if ok {
                Ok(())
            } else {
                Err(format!(
                    "{name} = {r:?}: want finite, ordered, {}",
                    if positive { "> 0" } else { ">= 0" }
                ))
            }
        };
        if self.pushes == 0 || self.pushes > 1000 {
            return Err(format!("pushes = {}, want 1 to 1000", self.pushes));
        }
        range("start_gap_m", self.start_gap_m, false)?;
        range("depth_m", self.depth_m, true)?;
        range("push_speed_m_per_s", self.push_speed_m_per_s, true)?;
        range("pause_s", self.pause_s, false)?;
        for (name, v) in [
            ("travel_speed_m_per_s", self.travel_speed_m_per_s),
            ("vertical_speed_m_per_s", self.vertical_speed_m_per_s),
            ("move_timeout_s", self.move_timeout_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} = {v}: want > 0"));
            }
        }
        if !(self.angle_deg.is_finite() && (0.0..=80.0).contains(&self.angle_deg)) {
            return Err(format!("angle_deg = {}: want 0 to 80", self.angle_deg));
        }
        if !(self.row_share.is_finite() && self.row_share > 0.0 && self.row_share <= 1.0) {
            return Err(format!("row_share = {}: want in (0, 1]", self.row_share));
        }
        Ok(())
    }
}

/// One recorded push, as the demonstrator meant it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DemoPush {
    /// Where the tool came down and where the push ended (tool centre, world metres).
    pub start_m: [f64; 3],
    /// The push's end.
    pub end_m: [f64; 3],
    /// The tool centre's pixels at the start and end of the push.
    pub start_px: [f64; 2],
    /// The end's pixels.
    pub end_px: [f64; 2],
    /// Pushing speed, m/s.
    pub speed_m_per_s: f64,
    /// The frames of the pushing stroke (tool down, moving along the push), first and last.
    pub push_frames: [u64; 2],
    /// The frames of the retreat that followed (lift, travel, pause), first and last.
    pub retreat_frames: [u64; 2],
    /// The frames a person labelling the recording would mark "pushing" (the paper keeps
    /// only those, Sect. 5.4.1): from the tool coming down to it leaving the sand.
    pub labelled_frames: [u64; 2],
}

/// What a recording made.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DemoRecord {
    /// The scene.
    pub scene: String,
    /// The seed of the demonstrator's draws.
    pub seed: u64,
    /// The config.
    pub config: DemoConfig,
    /// Frames recorded.
    pub frames: u64,
    /// The pushes.
    pub pushes: Vec<DemoPush>,
}

/// Where the recording goes: called once per new camera frame, in order.
pub type FrameSink<'a> = dyn FnMut(u64, &CameraFrame) -> Result<(), ControllerError> + 'a;

struct Recorder<'a, 'b> {
    plant: &'a mut SimPlant,
    sink: &'a mut FrameSink<'b>,
    frames: u64,
    last_sequence: Option<u64>,
}

impl Recorder<'_, '_> {
    /// One control period: the command, physics, and the camera's frame when a new one is due.
    fn tick(&mut self, command: VelocityCommand) -> Result<(), ControllerError> {
        self.plant.send_velocity(command)?;
        self.plant.wait_control_period()?;
        let frame = self.plant.latest_frame()?;
        if self.last_sequence != Some(frame.sequence) {
            self.last_sequence = Some(frame.sequence);
            (self.sink)(self.frames, &frame)?;
            self.frames += 1;
        }
        Ok(())
    }

    /// Straight to `target` (world metres) at `speed_xy` and `speed_z`, slowing over the last
    /// 5 mm as a hand does.
    fn move_to(
        &mut self,
        target: [f64; 3],
        speed_xy: f64,
        speed_z: f64,
        timeout_s: f64,
    ) -> Result<(), ControllerError> {
        // Inside the arm's reach (1 mm in), where the world would stop the tool short.
        let [hx, hy] = self.plant.world().tool_reach_m();
        let target = [
            target[0].clamp(-hx + 1e-3, hx - 1e-3),
            target[1].clamp(-hy + 1e-3, hy - 1e-3),
            target[2],
        ];
        let start = self.plant.now_s();
        let yaw = self.plant.world().base_yaw_rad();
        loop {
            let p = self.plant.world().tool_state().position_m;
            let e = [target[0] - p[0], target[1] - p[1], target[2] - p[2]];
            let exy = e[0].hypot(e[1]);
            if exy < 3e-4 && e[2].abs() < 3e-4 {
                return Ok(());
            }
            if self.plant.now_s() - start > timeout_s {
                self.plant.stop()?;
                return Err(PlantError::Sim(format!(
                    "demonstrator: the tool did not reach {target:?} within {timeout_s} s (at {p:?})"
                ))
                .into());
            }
            let slow = |d: f64| (d / 0.005).clamp(0.15, 1.0);
            let vxy = speed_xy * slow(exy);
            let (wx, wy) = if exy > 0.0 {
                (e[0] / exy * vxy, e[1] / exy * vxy)
            } else {
                (0.0, 0.0)
            };
            let vz = speed_z * slow(e[2].abs()) * e[2].signum();
            let base = ToolCommand::from_world(wx, wy, vz, yaw);
            self.tick(VelocityCommand {
                vx_m_per_s: base.vx_m_per_s,
                vy_m_per_s: base.vy_m_per_s,
                vz_m_per_s: base.vz_m_per_s,
                wz_rad_per_s: 0.0,
            })?;
        }
    }

    fn pause(&mut self, secs: f64) -> Result<(), ControllerError> {
        let until = self.plant.now_s() + secs;
        while self.plant.now_s() < until {
            self.tick(VelocityCommand::default())?;
        }
        Ok(())
    }
}

/// The `q`-quantile of `xs` (sorted in place).
fn quantile(xs: &mut [f64], q: f64) -> Option<f64> {
    if xs.is_empty() {
        return None;
    }
    xs.sort_by(f64::total_cmp);
    let i = ((xs.len() - 1) as f64 * q).round() as usize;
    Some(xs[i])
}

/// Records `config.pushes` demonstrations on a prepared plant (its tool at home), sending
/// every camera frame to `sink`. `travel_height_m` and `push_height_m` are the scene's.
pub fn record(
    plant: &mut SimPlant,
    camera: &Camera,
    travel_height_m: f64,
    push_height_m: f64,
    config: &DemoConfig,
    seed: u64,
    sink: &mut FrameSink<'_>,
) -> Result<Vec<DemoPush>, ControllerError> {
    config
        .validate()
        .map_err(|reason| ControllerError::InvalidParam {
            name: "demos",
            reason,
        })?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let home = plant.world().tool_state().position_m;
    let mut rec = Recorder {
        plant,
        sink,
        frames: 0,
        last_sequence: None,
    };
    let timeout = config.move_timeout_s;
    let (vt, vz) = (config.travel_speed_m_per_s, config.vertical_speed_m_per_s);
    let draw = |rng: &mut ChaCha8Rng, r: [f64; 2]| {
        if r[1] > r[0] {
            rng.random_range(r[0]..r[1])
        } else {
            r[0]
        }
    };
    let px = |p: [f64; 3]| -> [f64; 2] {
        camera
            .project(p)
            .map_or([f64::NAN, f64::NAN], |d| [d.u_px, d.v_px])
    };
    let mut pushes = Vec::with_capacity(config.pushes);
    for _ in 0..config.pushes {
        // The sand as the demonstrator sees it: its extent across the push and its edge on
        // the tool's side along the chosen row.
        let grains: Vec<[f64; 3]> = rec
            .plant
            .world()
            .grain_centers_m()
            .iter()
            .map(|g| [f64::from(g[0]), f64::from(g[1]), f64::from(g[2])])
            .collect();
        if grains.is_empty() {
            return Err(ControllerError::NoSand {
                what: "demonstrator",
            });
        }
        let cx = grains.iter().map(|g| g[0]).sum::<f64>() / grains.len() as f64;
        let side = if home[0] >= cx { 1.0 } else { -1.0 };
        let mut ys: Vec<f64> = grains.iter().map(|g| g[1]).collect();
        let lo = quantile(&mut ys, 0.5 - config.row_share / 2.0).unwrap_or(0.0);
        let hi = quantile(&mut ys, 0.5 + config.row_share / 2.0).unwrap_or(0.0);
        let y0 = if hi > lo {
            rng.random_range(lo..hi)
        } else {
            lo
        };
        let mut row: Vec<f64> = grains
            .iter()
            .filter(|g| (g[1] - y0).abs() < 0.004)
            .map(|g| side * g[0])
            .collect();
        // The edge: the 98th percentile outward, so a stray grain does not count as the edge.
        let Some(edge) = quantile(&mut row, 0.98).map(|x| side * x) else {
            continue;
        };
        let angle = draw(&mut rng, [-config.angle_deg, config.angle_deg]).to_radians();
        // Into the sand: -side along x, turned by `angle`.
        let dir = [-side * angle.cos(), angle.sin()];
        let gap = draw(&mut rng, config.start_gap_m);
        let depth = draw(&mut rng, config.depth_m);
        let start = [edge - dir[0] * gap, y0 - dir[1] * gap, push_height_m];
        let end = [edge + dir[0] * depth, y0 + dir[1] * depth, push_height_m];
        let speed = draw(&mut rng, config.push_speed_m_per_s);

        rec.move_to([start[0], start[1], travel_height_m], vt, vz, timeout)?;
        let label_first = rec.frames;
        rec.move_to(start, vt, vz, timeout)?;
        let first = rec.frames;
        rec.move_to(end, speed, vz, timeout)?;
        let last = rec.frames.saturating_sub(1);
        // Retreat: up, back toward the home side, a pause.
        let retreat_first = rec.frames;
        rec.move_to([end[0], end[1], travel_height_m], vt, vz, timeout)?;
        let label_last = rec.frames.saturating_sub(1);
        let back = [
            home[0] + draw(&mut rng, [-0.02, 0.02]),
            home[1] + draw(&mut rng, [-0.03, 0.03]),
            travel_height_m,
        ];
        rec.move_to(back, vt, vz, timeout)?;
        rec.pause(draw(&mut rng, config.pause_s))?;
        rec.plant.settle()?;
        pushes.push(DemoPush {
            start_m: start,
            end_m: end,
            start_px: px(start),
            end_px: px(end),
            speed_m_per_s: speed,
            push_frames: [first, last],
            retreat_frames: [retreat_first, rec.frames.saturating_sub(1)],
            labelled_frames: [label_first, label_last],
        });
    }
    rec.plant.stop()?;
    Ok(pushes)
}

/// Builds `scene`'s settled initial sand (its seed: packing and camera noise) and records
/// `config.pushes` demonstrations on it, drawn from `scene.seed`; every frame goes to `sink`.
pub fn record_scene(
    scene: &sandservo_scenes::Scene,
    config: &DemoConfig,
    sink: &mut FrameSink<'_>,
) -> Result<DemoRecord, ControllerError> {
    use sandservo_controller::plant::sim::SimPlantConfig;
    use sandservo_sim::render::{CameraEffects, RenderConfig};
    let sim_err =
        |e: sandservo_sim::SimError| ControllerError::from(PlantError::Sim(e.to_string()));
    let render = RenderConfig {
        effects: CameraEffects::realsense(scene.seed),
        ..RenderConfig::default()
    };
    let prepared =
        sandservo_sim::scenario::prepare(scene, sandservo_sim::SimConfig::default(), render)
            .map_err(sim_err)?;
    let (mut plant, _desired) =
        SimPlant::from_scenario(prepared, scene, SimPlantConfig::default())?;
    let camera = Camera::from_spec(&scene.camera).map_err(|e| ControllerError::InvalidParam {
        name: "camera",
        reason: e.to_string(),
    })?;
    let mut frames = 0u64;
    let mut counting = |i: u64, f: &CameraFrame| {
        frames = i + 1;
        sink(i, f)
    };
    let pushes = record(
        &mut plant,
        &camera,
        scene.robot.travel_height_m,
        scene.robot.push_height_m,
        config,
        scene.seed,
        &mut counting,
    )?;
    Ok(DemoRecord {
        scene: scene.name.clone(),
        seed: scene.seed,
        config: config.clone(),
        frames,
        pushes,
    })
}
