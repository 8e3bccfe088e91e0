//! A fake plant for tests: a kinematic tool moving in pixel space under velocity commands, seen
//! by a 30 Hz camera that draws it as a saturated-blue blob on a background image.
//!
//! - Motion: `[du, dv] = px_per_m · (v_x base_x_in_image + v_y base_y_in_image) · dt` through a
//!   [`Mounting`] (the paper's by default: base `x` along image `-u`, base `y` along `+v`), the
//!   height `z` integrated from `v_z` (never below the floor), the yaw from `ω_z`. An optional
//!   saturation caps the translational speed.
//! - Camera: a new frame every `camera_period_s` of the simulated clock, showing the tool where
//!   it was at that instant (`tool_size_px`, colour H ~100/180, S 255, V ~190, like the real
//!   tip); switches hide the tool, or stop the camera, from a given time on.
//! - World: optionally the tool "bulldozes" sand: below `erase_below_m`, the pixels under its
//!   footprint become floor. Backgrounds can also be scripted, one per [`Simulation::settle`].
//! - Every command received is logged ([`FakePlant::commands`]), including refused ones and
//!   the zero of [`Arm::stop`]. Non-finite commands are refused and stop the tool.

use image::{Rgb, RgbImage};

use crate::plant::{
    Arm, Camera, CameraFrame, Clock, Plant, PlantError, PlantWallTimes, Simulation, VelocityCommand,
};
use crate::servo::Mounting;

/// The tool tip's colour, RGB: H ~100 (OpenCV units), S 255, V 190, as the real tip.
pub const TOOL_RGB: [u8; 3] = [0, 127, 190];

/// How a [`FakePlant`] behaves.
#[derive(Debug, Clone)]
pub struct FakePlantConfig {
    /// What the camera sees besides the tool.
    pub background: RgbImage,
    /// Scale between base metres and image pixels, px/m (~1,540 for the paper's camera 0.4 m
    /// above the floor).
    pub px_per_m: f64,
    /// Base axes in the image.
    pub mounting: Mounting,
    /// Tool centroid at start, px.
    pub start_px: [f64; 2],
    /// Tool height at start, m.
    pub start_height_m: f64,
    /// Tool yaw at start, rad.
    pub start_yaw_rad: f64,
    /// Where [`Arm::go_home`] puts the tool, px.
    pub home_px: [f64; 2],
    /// Height [`Arm::go_home`] puts the tool at, m.
    pub home_height_m: f64,
    /// Cap on the translational speed `|[v_x, v_y]|`, m/s (`None`: none).
    pub max_speed_m_per_s: Option<f64>,
    /// Control period, s (the Kinova driver's 10 ms).
    pub control_period_s: f64,
    /// Camera period, s (30 Hz).
    pub camera_period_s: f64,
    /// Size `[w, h]` of the tool's blob, px.
    pub tool_size_px: [u32; 2],
    /// Colour of the tool's blob.
    pub tool_rgb: [u8; 3],
    /// From this time on (s), frames do not show the tool.
    pub hide_tool_after_s: Option<f64>,
    /// From this time on (s), the camera delivers no new frame.
    pub camera_stops_after_s: Option<f64>,
    /// Below this height (m) the tool clears the sand under its footprint (paints it
    /// `floor_rgb`); `None`: the world never changes.
    pub erase_below_m: Option<f64>,
    /// The footprint cleared, `[w, h]` px (the paper's 30 x 40 px tool).
    pub erase_size_px: [u32; 2],
    /// The floor colour painted by the erasing tool.
    pub floor_rgb: [u8; 3],
    /// Time [`Simulation::settle`] waits, s.
    pub settle_s: f64,
    /// If not empty: background `i` is shown after the `i`-th call of [`Simulation::settle`]
    /// (0-based; the last one stays), replacing `background` (a scripted world).
    pub settle_backgrounds: Vec<RgbImage>,
    /// [`Arm::tool_height_m`] returns NaN from this time on (s): a faulty height sensor.
    pub nan_height_after_s: Option<f64>,
    /// Whether the plant offers its [`Simulation`] (`true`, the default). `false` makes it
    /// look like hardware: the loop then pauses on the clock before each observation instead
    /// of settling, and `settle_backgrounds` are never shown.
    pub simulated: bool,
}

impl FakePlantConfig {
    /// The defaults on a background: paper mounting, 1,540 px/m, tool at `home_px` 7 cm up.
    pub fn new(background: RgbImage, home_px: [f64; 2]) -> Self {
        Self {
            background,
            px_per_m: 1540.0,
            mounting: Mounting::paper(),
            start_px: home_px,
            start_height_m: 0.07,
            start_yaw_rad: 0.0,
            home_px,
            home_height_m: 0.07,
            max_speed_m_per_s: None,
            control_period_s: 0.01,
            camera_period_s: 1.0 / 30.0,
            tool_size_px: [40, 40],
            tool_rgb: TOOL_RGB,
            hide_tool_after_s: None,
            camera_stops_after_s: None,
            erase_below_m: None,
            erase_size_px: [30, 40],
            floor_rgb: [22, 43, 52],
            settle_s: 0.2,
            settle_backgrounds: Vec::new(),
            nan_height_after_s: None,
            simulated: true,
        }
    }
}

/// Where a logged command came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandSource {
    /// [`Arm::send_velocity`], accepted.
    Sent,
    /// [`Arm::send_velocity`], refused (non-finite); the tool was stopped.
    Refused,
    /// [`Arm::stop`] (logged as the zero command).
    Stop,
    /// [`Arm::go_home`] (logged as the zero command).
    Home,
}

/// One logged command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoggedCommand {
    /// Plant time, s.
    pub time_s: f64,
    /// The command.
    pub command: VelocityCommand,
    /// Where it came from.
    pub source: CommandSource,
}

/// The fake plant (module doc).
#[derive(Debug, Clone)]
pub struct FakePlant {
    config: FakePlantConfig,
    world: RgbImage,
    now_s: f64,
    tool_px: [f64; 2],
    height_m: f64,
    yaw_rad: f64,
    command: VelocityCommand,
    commands: Vec<LoggedCommand>,
    settles: usize,
    /// Tool state at the last capture: (time, sequence, tool pixel, visible).
    capture: Option<(f64, u64, [f64; 2], bool)>,
    next_capture_s: f64,
    frame_cache: Option<CameraFrame>,
}

impl FakePlant {
    /// A fake plant; the first frame is captured at time 0.
    pub fn new(config: FakePlantConfig) -> Self {
        let mut plant = Self {
            world: config.background.clone(),
            now_s: 0.0,
            tool_px: config.start_px,
            height_m: config.start_height_m,
            yaw_rad: config.start_yaw_rad,
            command: VelocityCommand::ZERO,
            commands: Vec::new(),
            settles: 0,
            capture: None,
            next_capture_s: 0.0,
            frame_cache: None,
            config,
        };
        plant.maybe_capture();
        plant
    }

    /// Every command received, in order.
    pub fn commands(&self) -> &[LoggedCommand] {
        &self.commands
    }

    /// The tool's true centroid, px.
    pub fn tool_px(&self) -> [f64; 2] {
        self.tool_px
    }

    /// The tool's true height, m.
    pub fn height_m(&self) -> f64 {
        self.height_m
    }

    /// The tool's true yaw, rad.
    pub fn yaw_rad(&self) -> f64 {
        self.yaw_rad
    }

    /// The world as it is now (background with erased sand), without the tool.
    pub fn world(&self) -> &RgbImage {
        &self.world
    }

    /// The command being held.
    pub fn current_command(&self) -> VelocityCommand {
        self.command
    }

    fn log(&mut self, command: VelocityCommand, source: CommandSource) {
        self.commands.push(LoggedCommand {
            time_s: self.now_s,
            command,
            source,
        });
    }

    fn camera_running(&self, t: f64) -> bool {
        self.config.camera_stops_after_s.is_none_or(|s| t < s)
    }

    fn maybe_capture(&mut self) {
        let eps = 1e-9;
        while self.next_capture_s <= self.now_s + eps {
            let t = self.next_capture_s;
            self.next_capture_s += self.config.camera_period_s;
            if !self.camera_running(t) {
                continue;
            }
            let visible = self.config.hide_tool_after_s.is_none_or(|h| t < h);
            let seq = self.capture.map_or(0, |c| c.1 + 1);
            self.capture = Some((t, seq, self.tool_px, visible));
            self.frame_cache = None;
        }
    }

    fn step(&mut self, dt: f64) {
        let c = self.command;
        let (mut vx, mut vy) = (c.vx_m_per_s, c.vy_m_per_s);
        if let Some(max) = self.config.max_speed_m_per_s {
            let n = (vx * vx + vy * vy).sqrt();
            if n > max && n > 0.0 {
                vx *= max / n;
                vy *= max / n;
            }
        }
        let d = self.config.mounting.base_to_image([vx, vy]);
        let s = self.config.px_per_m * dt;
        self.tool_px = [self.tool_px[0] + d[0] * s, self.tool_px[1] + d[1] * s];
        self.height_m = (self.height_m + c.vz_m_per_s * dt).max(0.0);
        self.yaw_rad += c.wz_rad_per_s * dt;
        self.now_s += dt;
        if self.config.erase_below_m.is_some_and(|z| self.height_m < z) {
            let [w, h] = self.config.erase_size_px;
            let floor = self.config.floor_rgb;
            fill_centred(&mut self.world, self.tool_px, [w, h], floor);
        }
        self.maybe_capture();
    }

    fn render(&self, tool_px: [f64; 2], visible: bool) -> RgbImage {
        let mut img = self.world.clone();
        if visible {
            fill_centred(
                &mut img,
                tool_px,
                self.config.tool_size_px,
                self.config.tool_rgb,
            );
        }
        img
    }
}

/// Fills the pixels whose centres lie within the `size_px` box centred on `centre_px`.
fn fill_centred(img: &mut RgbImage, centre_px: [f64; 2], size_px: [u32; 2], rgb: [u8; 3]) {
    if !centre_px.iter().all(|c| c.is_finite()) {
        return;
    }
    let range = |c: f64, half: f64, n: u32| {
        let lo = (c - half).ceil().max(0.0);
        let hi = (c + half - 1e-9).floor().min(f64::from(n) - 1.0);
        (lo as i64, hi as i64)
    };
    let (u0, u1) = range(centre_px[0], f64::from(size_px[0]) / 2.0, img.width());
    let (v0, v1) = range(centre_px[1], f64::from(size_px[1]) / 2.0, img.height());
    for v in v0..=v1 {
        for u in u0..=u1 {
            img.put_pixel(u as u32, v as u32, Rgb(rgb));
        }
    }
}

impl Camera for FakePlant {
    fn latest_frame(&mut self) -> Result<CameraFrame, PlantError> {
        if let Some(f) = &self.frame_cache {
            return Ok(f.clone());
        }
        let Some((time_s, sequence, px, visible)) = self.capture else {
            return Err(PlantError::CameraStopped {
                silent_s: self.now_s,
                last_sequence: 0,
            });
        };
        let frame = CameraFrame {
            image: std::sync::Arc::new(self.render(px, visible)),
            time_s,
            sequence,
        };
        self.frame_cache = Some(frame.clone());
        Ok(frame)
    }
}

impl Arm for FakePlant {
    fn tool_height_m(&mut self) -> Result<f64, PlantError> {
        if self
            .config
            .nan_height_after_s
            .is_some_and(|t| self.now_s >= t)
        {
            return Ok(f64::NAN);
        }
        Ok(self.height_m)
    }

    fn tool_yaw_rad(&mut self) -> Result<f64, PlantError> {
        Ok(self.yaw_rad)
    }

    fn send_velocity(&mut self, command: VelocityCommand) -> Result<(), PlantError> {
        if !command.is_finite() {
            self.log(command, CommandSource::Refused);
            self.command = VelocityCommand::ZERO;
            return Err(PlantError::CommandRefused {
                command,
                reason: "non-finite component".into(),
            });
        }
        self.log(command, CommandSource::Sent);
        self.command = command;
        Ok(())
    }

    fn stop(&mut self) -> Result<(), PlantError> {
        self.log(VelocityCommand::ZERO, CommandSource::Stop);
        self.command = VelocityCommand::ZERO;
        Ok(())
    }

    fn go_home(&mut self) -> Result<(), PlantError> {
        self.log(VelocityCommand::ZERO, CommandSource::Home);
        self.command = VelocityCommand::ZERO;
        self.tool_px = self.config.home_px;
        self.height_m = self.config.home_height_m;
        Ok(())
    }
}

impl Clock for FakePlant {
    fn now_s(&self) -> f64 {
        self.now_s
    }

    fn wait_control_period(&mut self) -> Result<(), PlantError> {
        self.step(self.config.control_period_s);
        Ok(())
    }
}

impl Simulation for FakePlant {
    fn settle(&mut self) -> Result<(), PlantError> {
        self.command = VelocityCommand::ZERO;
        if !self.config.settle_backgrounds.is_empty() {
            let i = self.settles.min(self.config.settle_backgrounds.len() - 1);
            self.world = self.config.settle_backgrounds[i].clone();
            self.frame_cache = None;
        }
        self.settles += 1;
        let steps = (self.config.settle_s / self.config.control_period_s).ceil() as u64;
        for _ in 0..steps {
            self.step(self.config.control_period_s);
        }
        Ok(())
    }

    fn wall_times(&self) -> Option<PlantWallTimes> {
        None
    }
}

impl Plant for FakePlant {
    fn simulation(&self) -> Option<&dyn Simulation> {
        self.config.simulated.then_some(self as &dyn Simulation)
    }
    fn simulation_mut(&mut self) -> Option<&mut dyn Simulation> {
        if self.config.simulated {
            Some(self)
        } else {
            None
        }
    }
}
