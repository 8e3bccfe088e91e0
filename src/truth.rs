//! Ground truth measured beside a closed-loop run: a plant wrapper around the simulator
//! ([`TruthProbe`]) that, at every observation (after the sand has settled), records the sand-mask IoU and the
//! heightmap RMS error of the world against the desired state; and [`TruthRecord`], the
//! run's `truth.json`. The controller sees the wrapped plant unchanged; the numbers are for
//! reports and tests only.

use sandservo_controller::plant::PlantError;
use sandservo_controller::plant::sim::SimPlant;
use sandservo_controller::plant::wrap::{PlantHooks, Wrapped};
use sandservo_sim::Heightmap;
use sandservo_sim::scenario::{TRUTH_CELL_M, TRUTH_MIN_HEIGHT_M, TRUTH_SHAPE_WINDOW_M};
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
    /// The same at the shape scale, mm: both heightmaps box-averaged over
    /// [`TRUTH_SHAPE_WINDOW_M`] first, so that where single grains lie does not count.
    #[serde(default)]
    pub shape_rms_mm_per_iteration: Vec<f64>,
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

/// What [`TruthProbe`] records: the ground truth at each observation.
#[derive(Debug)]
pub struct TruthLog {
    desired: Option<Heightmap>,
    iou: Vec<f64>,
    height_rms_mm: Vec<f64>,
    shape_rms_mm: Vec<f64>,
}

/// The simulated plant, measuring the ground truth at each observation (after it settled).
pub type TruthProbe = Wrapped<SimPlant, TruthLog>;

/// Wraps `plant`; `desired` is the desired state's ground-truth heightmap (`None` for an
/// image target: nothing is measured).
pub fn truth_probe(plant: SimPlant, desired: Option<Heightmap>) -> TruthProbe {
    Wrapped::new(
        plant,
        TruthLog {
            desired,
            iou: Vec::new(),
            height_rms_mm: Vec::new(),
            shape_rms_mm: Vec::new(),
        },
    )
}

/// The ground truth of one observation.
#[derive(Debug, Clone, Copy, PartialEq)]
struct TruthNow {
    /// Sand-mask IoU (`None`: both masks empty).
    iou: Option<f64>,
    /// Heightmap RMS error, 2 mm cells, mm.
    height_rms_mm: Option<f64>,
    /// Heightmap RMS error at the shape scale, mm.
    shape_rms_mm: Option<f64>,
}

impl TruthLog {
    /// The IoU of `plant`'s world now with the desired state (`None` without a desired
    /// heightmap, or when both masks are empty).
    pub fn iou_now(&self, plant: &SimPlant) -> Option<f64> {
        self.truth_now(plant)?.iou
    }

    /// IoU and heightmap RMS errors of the world now against the desired state, from one
    /// heightmap (`None` without a desired heightmap).
    fn truth_now(&self, plant: &SimPlant) -> Option<TruthNow> {
        let desired = self.desired.as_ref()?;
        let now = plant.world().heightmap(TRUTH_CELL_M);
        let shape = now
            .box_mean(TRUTH_SHAPE_WINDOW_M)
            .rms_difference_m(&desired.box_mean(TRUTH_SHAPE_WINDOW_M));
        Some(TruthNow {
            iou: now.occupancy_iou(desired, TRUTH_MIN_HEIGHT_M),
            height_rms_mm: now.rms_difference_m(desired).map(|m| m * 1e3),
            shape_rms_mm: shape.map(|m| m * 1e3),
        })
    }

    /// The heightmap RMS error at each observation so far, mm, in the order of
    /// [`TruthLog::iou_per_observation`].
    pub fn height_rms_mm_per_observation(&self) -> &[f64] {
        &self.height_rms_mm
    }

    /// The shape-scale heightmap RMS error at each observation so far, mm (see
    /// [`TruthRecord::shape_rms_mm_per_iteration`]).
    pub fn shape_rms_mm_per_observation(&self) -> &[f64] {
        &self.shape_rms_mm
    }

    /// The IoU at each observation so far, in order: entry `k - 1` belongs to the image `I_k`
    /// (the loop observes once per iteration). Empty without a desired heightmap.
    pub fn iou_per_observation(&self) -> &[f64] {
        &self.iou
    }
}

impl PlantHooks<SimPlant> for TruthLog {
    fn after_settle(&mut self, plant: &mut SimPlant) -> Result<(), PlantError> {
        if let Some(now) = self.truth_now(plant) {
            // Both masks empty never happens on a scene with sand; count it as no overlap.
            self.iou.push(now.iou.unwrap_or(0.0));
            if let Some(rms) = now.height_rms_mm {
                self.height_rms_mm.push(rms);
            }
            if let Some(rms) = now.shape_rms_mm {
                self.shape_rms_mm.push(rms);
            }
        }
        Ok(())
    }
}
