//! The paper's controller (Cherubini et al., "Model-free vision-based shaping of deformable
//! plastic materials"): pixels in, actions out.
//!
//! - [`params`]: every number of the paper in one typed config, paper values as defaults.
//! - [`vision`]: segmentation, tool detection, the push and tap features, ROIs, matching.
//! - [`metrics`]: the mutual-information image error and the testbed's shape metrics.
//! - [`policy`]: the actions, the tap and push policies, action-type selection.
//! - [`servo`]: the control laws, waypoint plans and the IBVS executor.
//! - [`shaping`]: the loop of one experiment, its termination rules and its records.
//! - [`plant`]: the robot and camera behind a trait, and a fake one for tests.
//! - [`dataset`]: the human push dataset's text formats.
//! - [`error`]: the crate's error type.
//!
//! The controller never reads simulator internals: it sees `image::RgbImage`s only.

pub mod dataset;
pub mod error;
pub mod metrics;
pub mod params;
pub mod plant;
pub mod policy;
pub mod servo;
pub mod shaping;
pub mod vision;

mod cv;

pub use error::ControllerError;
pub use params::Params;

/// The controller's seeded random generator (clipped-ROI choice, tie-breaks): ChaCha8, the
/// same sequence on every platform for a given seed.
pub type SeededRng = rand_chacha::ChaCha8Rng;

/// Sets the number of threads OpenCV may use inside one call (0 or 1: run on the calling
/// thread). The suite runner, which already runs one experiment per core, and the benchmarks set
/// 1; OpenCV's default is every core.
pub fn set_opencv_threads(threads: i32) -> Result<(), ControllerError> {
    Ok(opencv::core::set_num_threads(threads)?)
}

/// A [`SeededRng`] from a seed (a scene's `seed`, the CLI's `--seed`).
pub fn seeded_rng(seed: u64) -> SeededRng {
    rand::SeedableRng::seed_from_u64(seed)
}
