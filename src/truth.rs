//! Ground truth measured beside a closed-loop run: a [`Plant`] wrapper around the simulator
//! that, at every observation (after the sand has settled), records the sand-mask IoU and the
//! heightmap RMS error of the world against the desired state; and [`TruthRecord`], the
//! run's `truth.json`. The controller sees the wrapped plant unchanged; the numbers are for
//! reports and tests only.

use sandservo_controller::plant::sim::SimPlant;
use sandservo_controller::plant::{
    CameraFrame, Plant, PlantError, PlantWallTimes, VelocityCommand,
};
use sandservo_sim::Heightmap;
use sandservo_sim::scenario::{TRUTH_CELL_M, TRUTH_MIN_HEIGHT_M};
use serde::{Deserialize, Serialize};

/// A run's ground truth (`truth.json`), kept beside the controller's own record (metrics
/// only: the controller never sees it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TruthRecord {
    /// Sand-mask IoU with the desired state before the first action.
    pub iou_initial: Option<f64>,
    /// The same after the last action.
    pub iou_final: Option<f64>,
    /// IoU at each observation: entry `k - 1` is the state photographed as `I_k`.
    pub iou_per_iteration: Vec<f64>,
    /// Heightmap RMS error to the desired state at each observation, mm (entry `k - 1`
    /// belongs to `I_k`; 2 mm cells over the whole sandbox).
    #[serde(default)]
    pub height_rms_mm_per_iteration: Vec<f64>,
    /// Grains in the world.
    pub grains: usize,
    /// Grains that left the sandbox.
    pub grains_lost: usize,
    /// Wall time stepping physics, s.
    pub physics_wall_secs: f64,
    /// Wall time rendering camera frames, s.
    pub render_wall_secs: f64,
    /// Camera frames rendered.
    pub frames_rendered: u64,
    /// Of those, frames that redrew moved sand.
    pub frames_with_sand_rendered: u64,
    /// Wall time building the scene (settling, the desired state), s.
    pub setup_wall_secs: f64,
}

/// The simulated plant, measuring the ground truth at each observation.
#[derive(Debug)]
pub struct TruthProbe {
    plant: SimPlant,
    desired: Option<Heightmap>,
    iou: Vec<f64>,
    height_rms_mm: Vec<f64>,
}

impl TruthProbe {
    /// Wraps `plant`; `desired` is the desired state's ground-truth heightmap (`None` for an
    /// image target: nothing is measured).
    pub fn new(plant: SimPlant, desired: Option<Heightmap>) -> Self {
        TruthProbe {
            plant,
            desired,
            iou: Vec::new(),
            height_rms_mm: Vec::new(),
        }
    }

    /// The IoU of the world now with the desired state (`None` without a desired heightmap,
    /// or when both masks are empty).
    pub fn iou_now(&self) -> Option<f64> {
        self.truth_now()?.0
    }

    /// IoU and heightmap RMS error (mm) of the world now against the desired state, from one
    /// heightmap (`None` without a desired heightmap).
    fn truth_now(&self) -> Option<(Option<f64>, Option<f64>)> {
        let desired = self.desired.as_ref()?;
        let now = self.plant.world().heightmap(TRUTH_CELL_M);
        Some((
            now.occupancy_iou(desired, TRUTH_MIN_HEIGHT_M),
            now.rms_difference_m(desired).map(|m| m * 1e3),
        ))
    }

    /// The heightmap RMS error to the desired state now, mm (`None` without a desired
    /// heightmap).
    pub fn height_rms_mm_now(&self) -> Option<f64> {
        self.truth_now()?.1
    }

    /// The heightmap RMS error at each observation so far, mm, in the order of
    /// [`TruthProbe::iou_per_observation`].
    pub fn height_rms_mm_per_observation(&self) -> &[f64] {
        &self.height_rms_mm
    }

    /// The IoU at each observation so far, in order: entry `k - 1` belongs to the image `I_k`
    /// (the loop observes once per iteration). Empty without a desired heightmap.
    pub fn iou_per_observation(&self) -> &[f64] {
        &self.iou
    }

    /// The wrapped plant.
    pub fn plant(&self) -> &SimPlant {
        &self.plant
    }
}

impl Plant for TruthProbe {
    fn latest_frame(&mut self) -> Result<CameraFrame, PlantError> {
        self.plant.latest_frame()
    }
    fn tool_height_m(&mut self) -> Result<f64, PlantError> {
        self.plant.tool_height_m()
    }
    fn tool_yaw_rad(&mut self) -> Result<f64, PlantError> {
        self.plant.tool_yaw_rad()
    }
    fn send_velocity(&mut self, command: VelocityCommand) -> Result<(), PlantError> {
        self.plant.send_velocity(command)
    }
    fn stop(&mut self) -> Result<(), PlantError> {
        self.plant.stop()
    }
    fn go_home(&mut self) -> Result<(), PlantError> {
        self.plant.go_home()
    }
    fn wait_control_period(&mut self) -> Result<(), PlantError> {
        self.plant.wait_control_period()
    }
    fn settle(&mut self) -> Result<(), PlantError> {
        self.plant.settle()?;
        if let Some((iou, rms)) = self.truth_now() {
            // Both masks empty never happens on a scene with sand; count it as no overlap.
            self.iou.push(iou.unwrap_or(0.0));
            if let Some(rms) = rms {
                self.height_rms_mm.push(rms);
            }
        }
        Ok(())
    }
    fn now_s(&self) -> f64 {
        self.plant.now_s()
    }
    fn wall_times(&self) -> Option<PlantWallTimes> {
        self.plant.wall_times()
    }
}
