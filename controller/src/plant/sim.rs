//! `SimPlant`: the simulator and its camera behind the [`Plant`] trait (feature `sim`).
//!
//! Time is simulated: [`Clock::wait_control_period`] advances the clock by 10 ms and steps
//! physics up to it with the last command held (zero-order hold); a new camera frame is
//! rendered when the controller asks for one and at least a camera period (1/30 s) has passed
//! since the last, so the renderer runs only as often as a real RealSense would deliver frames
//! and only while someone looks. Everything is deterministic for a given scene and seed.

use super::{
    Arm, Camera, CameraFrame, Clock, Plant, PlantError, PlantWallTimes, Simulation, VelocityCommand,
};
use sandservo_sim::scenario::Scenario;
use sandservo_sim::world::home_position_m;
use sandservo_sim::{SandWorld, SimError, ToolCommand, render::Renderer};
use std::time::Instant;

/// Timing of the simulated plant.
#[derive(Debug, Clone, PartialEq)]
pub struct SimPlantConfig {
    /// Control period, seconds (the Kinova driver's 100 Hz).
    pub control_period_s: f64,
    /// Camera period, seconds (RealSense colour stream at 30 Hz).
    pub camera_period_s: f64,
    /// Longest wait for the sand to settle before an observation, seconds.
    pub settle_max_s: f64,
    /// A grain is redrawn at its new place once it has moved more than this since it was
    /// last drawn, metres. 0.15 mm is a quarter pixel at 0.4 m (615 px focal length): below
    /// that a RealSense image cannot show the motion, and the renderer reuses its cached sand
    /// layer instead of re-rendering creeping grains every frame.
    pub redraw_motion_m: f64,
}

impl Default for SimPlantConfig {
    fn default() -> Self {
        Self {
            control_period_s: 0.01,
            camera_period_s: 1.0 / 30.0,
            settle_max_s: 2.0,
            redraw_motion_m: 0.000_15,
        }
    }
}

/// Where the simulated plant's wall time went (the trait's [`PlantWallTimes`]).
pub type SimPlantTimes = PlantWallTimes;

/// The simulator as a plant.
pub struct SimPlant {
    world: SandWorld,
    renderer: Renderer,
    config: SimPlantConfig,
    clock_s: f64,
    home_m: [f64; 3],
    frame: Option<CameraFrame>,
    times: SimPlantTimes,
    /// Grain centres as last drawn (see [`SimPlantConfig::redraw_motion_m`]).
    drawn_centers_m: Vec<[f32; 3]>,
}

impl std::fmt::Debug for SimPlant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimPlant")
            .field("clock_s", &self.clock_s)
            .field("world", &self.world)
            .finish_non_exhaustive()
    }
}

impl From<SimError> for PlantError {
    fn from(e: SimError) -> Self {
        PlantError::Sim(e.to_string())
    }
}

impl SimPlant {
    /// Wraps a prepared scenario's world and renderer; `home_m` is the arm's stored home pose
    /// (tool centre point, world metres).
    pub fn new(
        world: SandWorld,
        renderer: Renderer,
        home_m: [f64; 3],
        config: SimPlantConfig,
    ) -> Self {
        let clock_s = world.time_s();
        SimPlant {
            world,
            renderer,
            config,
            clock_s,
            home_m,
            frame: None,
            times: SimPlantTimes::default(),
            drawn_centers_m: Vec::new(),
        }
    }

    /// From a prepared scenario of `scene` (the desired image stays with the caller).
    pub fn from_scenario(
        scenario: Scenario,
        scene: &sandservo_scenes::Scene,
        config: SimPlantConfig,
    ) -> Result<(SimPlant, image::RgbImage), PlantError> {
        let home = home_position_m(scene)?;
        let Scenario {
            world,
            renderer,
            desired,
            ..
        } = scenario;
        Ok((SimPlant::new(world, renderer, home, config), desired))
    }

    /// The simulated world: ground truth for metrics and reports only, never for decisions.
    pub fn world(&self) -> &SandWorld {
        &self.world
    }

    /// Wall time spent in physics and rendering so far.
    pub fn times(&self) -> SimPlantTimes {
        self.times
    }

    fn render(&mut self) -> Result<CameraFrame, PlantError> {
        let t = Instant::now();
        let centers = self.world.grain_centers_m();
        let limit2 = (self.config.redraw_motion_m as f32).powi(2);
        if centers.len() == self.drawn_centers_m.len() {
            // Each grain is redrawn where it is once it has moved visibly; the renderer then
            // re-renders only the part of the picture those grains cover.
            for (drawn, now) in self.drawn_centers_m.iter_mut().zip(centers) {
                let d2 = (drawn[0] - now[0]).powi(2)
                    + (drawn[1] - now[1]).powi(2)
                    + (drawn[2] - now[2]).powi(2);
                if d2 > limit2 {
                    *drawn = *now;
                }
            }
        } else {
            self.drawn_centers_m.clear();
            self.drawn_centers_m.extend_from_slice(centers);
        }
        let mut view = self.world.view();
        view.grains.centers_m = &self.drawn_centers_m;
        let rgb = self
            .renderer
            .render_colour(&view)
            .map_err(|e| PlantError::Sim(e.to_string()))?;
        self.times.render += t.elapsed();
        self.times.frames += 1;
        self.times.sand_frames += u64::from(self.renderer.last_stats().sand_rendered);
        let sequence = self.frame.as_ref().map_or(0, |f| f.sequence + 1);
        Ok(CameraFrame {
            image: std::sync::Arc::new(rgb),
            time_s: self.clock_s,
            sequence,
        })
    }

    fn advance_to(&mut self, time_s: f64) {
        let t = Instant::now();
        let dt = self.world.config().dt_s;
        // Zero-order hold: step while the next step ends no later than the clock (half a step
        // of tolerance keeps 10 ms control and 8.3 ms physics steps aligned on average).
        while self.world.time_s() + 0.5 * dt < time_s {
            self.world.step();
        }
        self.times.physics += t.elapsed();
    }
}

impl Camera for SimPlant {
    fn latest_frame(&mut self) -> Result<CameraFrame, PlantError> {
        let due = match &self.frame {
            None => true,
            Some(f) => self.clock_s - f.time_s >= self.config.camera_period_s - 1e-9,
        };
        if due {
            let f = self.render()?;
            self.frame = Some(f);
        }
        self.frame
            .clone()
            .ok_or_else(|| PlantError::Sim("no frame rendered".into()))
    }
}

impl Arm for SimPlant {
    fn tool_height_m(&mut self) -> Result<f64, PlantError> {
        Ok(self.world.tool_pose().position_m[2])
    }

    fn tool_yaw_rad(&mut self) -> Result<f64, PlantError> {
        Ok(self.world.tool_pose().yaw_rad)
    }

    fn send_velocity(&mut self, command: VelocityCommand) -> Result<(), PlantError> {
        let cmd = ToolCommand {
            vx_m_per_s: command.vx_m_per_s,
            vy_m_per_s: command.vy_m_per_s,
            vz_m_per_s: command.vz_m_per_s,
            wz_rad_per_s: command.wz_rad_per_s,
        };
        self.world
            .set_command(cmd)
            .map_err(|e| PlantError::CommandRefused {
                command,
                reason: e.to_string(),
            })
    }

    fn stop(&mut self) -> Result<(), PlantError> {
        self.world.stop_tool();
        Ok(())
    }

    fn go_home(&mut self) -> Result<(), PlantError> {
        self.world.place_tool(self.home_m, 0.0)?;
        self.frame = None;
        Ok(())
    }
}

impl Clock for SimPlant {
    fn now_s(&self) -> f64 {
        self.clock_s
    }

    fn wait_control_period(&mut self) -> Result<(), PlantError> {
        self.clock_s += self.config.control_period_s;
        let t = self.clock_s;
        self.advance_to(t);
        Ok(())
    }
}

impl Simulation for SimPlant {
    fn settle(&mut self) -> Result<(), PlantError> {
        self.world.stop_tool();
        let t = Instant::now();
        let spent = self
            .world
            .settle_local(self.config.settle_max_s)
            .map_err(|e| PlantError::Sim(e.to_string()))?;
        self.times.physics += t.elapsed();
        self.clock_s = self.clock_s.max(self.world.time_s());
        // The image after settling is a new observation.
        if spent > 0.0 {
            self.frame = None;
        }
        Ok(())
    }

    fn wall_times(&self) -> Option<PlantWallTimes> {
        Some(self.times)
    }
}

impl Plant for SimPlant {
    fn simulation(&self) -> Option<&dyn Simulation> {
        Some(self)
    }
    fn simulation_mut(&mut self) -> Option<&mut dyn Simulation> {
        Some(self)
    }
}
