//! Self-learning data (the paper's future work): a plant wrapper that keeps the frames the
//! robot sees while it acts and, at each observation, turns the last action's frames into
//! triplets by the same extraction as the human recordings, appended to a dataset folder.
//!
//! The robot labels its own frames as a person labels a recording's: "pushing" while the tool
//! is low (below `label_below_m`, between the push and the travel heights).

use std::path::PathBuf;

use image::RgbImage;

use crate::dataset::extract::extract;
use crate::dataset::triplets::append_dir;
use crate::plant::{CameraFrame, Plant, PlantError, PlantWallTimes, VelocityCommand};
use crate::vision::Vision;

/// Most frames kept between two observations (one action at 30 Hz takes a few hundred; this
/// bounds a stuck action to ~830 MB of 640 x 480 frames).
pub const MAX_FRAMES_PER_ACTION: usize = 30 * 30;

/// Where and how to collect.
#[derive(Debug)]
pub struct CollectTarget {
    /// The extraction's parameters and workspace (the controller's own).
    pub vision: Vision,
    /// The dataset folder the triplets are appended to.
    pub dataset: PathBuf,
    /// Frames with the tool below this height are labelled pushing, metres.
    pub label_below_m: f64,
}

/// Wraps a plant; with a target, every new camera frame is kept with the tool's height until
/// the next `settle` (the loop's observation), which extracts and appends the triplets.
/// Without one it only forwards.
pub struct Collecting<P> {
    plant: P,
    target: Option<CollectTarget>,
    frames: Vec<(RgbImage, bool)>,
    last_sequence: Option<u64>,
    triplets: usize,
}

impl<P: std::fmt::Debug> std::fmt::Debug for Collecting<P> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Collecting")
            .field("plant", &self.plant)
            .field("target", &self.target)
            .field("triplets", &self.triplets)
            .finish_non_exhaustive()
    }
}

impl<P: Plant> Collecting<P> {
    /// Collects into `target` (or only forwards, with `None`).
    pub fn new(plant: P, target: Option<CollectTarget>) -> Self {
        Self {
            plant,
            target,
            frames: Vec::new(),
            last_sequence: None,
            triplets: 0,
        }
    }

    /// Triplets appended so far.
    pub fn triplets(&self) -> usize {
        self.triplets
    }

    /// The wrapped plant.
    pub fn inner(&self) -> &P {
        &self.plant
    }

    /// Unwraps the plant (frames not yet extracted are dropped).
    pub fn into_inner(self) -> P {
        self.plant
    }

    /// Extracts the kept frames' triplets and appends them; the frames are dropped.
    fn flush(&mut self) -> Result<(), PlantError> {
        let frames = std::mem::take(&mut self.frames);
        let Some(target) = &self.target else {
            return Ok(());
        };
        if !frames.iter().any(|(_, low)| *low) {
            return Ok(());
        }
        let labels: Vec<bool> = frames.iter().map(|(_, low)| *low).collect();
        let images: Vec<RgbImage> = frames.into_iter().map(|(im, _)| im).collect();
        let keep = |i: usize| labels.get(i).copied().unwrap_or(false);
        let found = extract(&target.vision, images.as_slice(), Some(&keep))
            .map_err(|e| PlantError::Sim(format!("collecting triplets: {e}")))?;
        if !found.triplets.actions.is_empty() {
            append_dir(&target.dataset, &found.triplets)
                .map_err(|e| PlantError::Sim(format!("collecting triplets: {e}")))?;
        }
        self.triplets += found.triplets.actions.len();
        Ok(())
    }
}

impl<P: Plant> Plant for Collecting<P> {
    fn latest_frame(&mut self) -> Result<CameraFrame, PlantError> {
        let frame = self.plant.latest_frame()?;
        let Some(label_below_m) = self.target.as_ref().map(|t| t.label_below_m) else {
            return Ok(frame);
        };
        if self.last_sequence != Some(frame.sequence) {
            self.last_sequence = Some(frame.sequence);
            if self.frames.len() < MAX_FRAMES_PER_ACTION {
                let low = self.plant.tool_height_m()? < label_below_m;
                self.frames.push(((*frame.image).clone(), low));
            }
        }
        Ok(frame)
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
        self.flush()
    }
    fn now_s(&self) -> f64 {
        self.plant.now_s()
    }
    fn wall_times(&self) -> Option<PlantWallTimes> {
        self.plant.wall_times()
    }
}
