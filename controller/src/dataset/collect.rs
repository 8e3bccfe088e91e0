//! Self-learning data (the paper's future work): a plant wrapper that keeps the frames the
//! robot sees while it acts and, when the arm stops (the loop stops it before each
//! observation), turns the last action's frames into triplets by the same extraction as the human recordings, appended to a dataset folder.
//!
//! The robot labels its own frames as a person labels a recording's: "pushing" while the tool
//! is low (below `label_below_m`, between the push and the travel heights).

use std::path::PathBuf;

use image::RgbImage;

use crate::dataset::extract::extract;
use crate::dataset::triplets::append_dir;
use crate::plant::wrap::{PlantHooks, Wrapped};
use crate::plant::{CameraFrame, Plant, PlantError};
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

/// The hooks of [`Collecting`]: with a target, every new camera frame is kept with the tool's
/// height until the arm stops (the end of an action: the loop stops it before each
/// observation), when the triplets are extracted and appended. Without one it does nothing.
pub struct Collector {
    target: Option<CollectTarget>,
    frames: Vec<(RgbImage, bool)>,
    last_sequence: Option<u64>,
    triplets: usize,
}

impl std::fmt::Debug for Collector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Collector")
            .field("target", &self.target)
            .field("frames", &self.frames.len())
            .field("triplets", &self.triplets)
            .finish_non_exhaustive()
    }
}

/// A plant whose frames are collected into triplets.
pub type Collecting<P> = Wrapped<P, Collector>;

/// Wraps `plant` so that it collects into `target` (or only forwards, with `None`).
pub fn collecting<P: Plant>(plant: P, target: Option<CollectTarget>) -> Collecting<P> {
    Wrapped::new(
        plant,
        Collector {
            target,
            frames: Vec::new(),
            last_sequence: None,
            triplets: 0,
        },
    )
}

impl Collector {
    /// Triplets appended so far.
    pub fn triplets(&self) -> usize {
        self.triplets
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

impl<P: Plant> PlantHooks<P> for Collector {
    fn after_frame(&mut self, plant: &mut P, frame: &CameraFrame) -> Result<(), PlantError> {
        let Some(label_below_m) = self.target.as_ref().map(|t| t.label_below_m) else {
            return Ok(());
        };
        if self.last_sequence != Some(frame.sequence) {
            self.last_sequence = Some(frame.sequence);
            if self.frames.len() < MAX_FRAMES_PER_ACTION {
                let low = plant.tool_height_m()? < label_below_m;
                self.frames.push(((*frame.image).clone(), low));
            }
        }
        Ok(())
    }

    fn after_stop(&mut self, _plant: &mut P) -> Result<(), PlantError> {
        self.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Params;
    use crate::plant::fake::{FakePlant, FakePlantConfig};
    use crate::plant::{Arm, Camera, Clock};
    use crate::vision::Workspace;

    #[test]
    fn each_new_frame_is_kept_once_and_a_stop_ends_the_action() {
        let dir = std::env::temp_dir().join(format!("sandservo_collect_{}", std::process::id()));
        let mut config = FakePlantConfig::new(RgbImage::new(64, 48), [32.0, 24.0]);
        config.start_height_m = 0.005;
        let target = CollectTarget {
            vision: Vision::new(Params::default(), Workspace::whole_image()).expect("vision"),
            dataset: dir.clone(),
            label_below_m: 0.01,
        };
        let mut p = collecting(FakePlant::new(config), Some(target));
        p.latest_frame().expect("a frame");
        p.latest_frame().expect("the same frame");
        assert_eq!(p.hooks().frames.len(), 1, "one frame per sequence number");
        for _ in 0..4 {
            p.wait_control_period().expect("waits");
        }
        p.latest_frame().expect("a new frame");
        assert_eq!(p.hooks().frames.len(), 2);
        assert!(
            p.hooks().frames.iter().all(|(_, low)| *low),
            "the tool is low"
        );
        p.stop().expect("stops");
        // The frames went to the extraction; blank frames hold no push, so nothing was written.
        assert!(p.hooks().frames.is_empty());
        assert_eq!(p.hooks().triplets(), 0);
        assert!(!dir.exists());
    }
}
