//! The paper's controller (Cherubini et al., "Model-free vision-based shaping of deformable
//! plastic materials"): pixels in, actions out.
//!
//! - [`params`]: every number of the paper in one typed config, paper values as defaults.
//! - [`vision`]: segmentation, tool detection, the push and tap features, ROIs, matching.
//! - [`metrics`]: the mutual-information image error and the testbed's shape metrics.
//! - [`error`]: the crate's error type.
//!
//! The controller never reads simulator internals: it sees `image::RgbImage`s only.

pub mod error;
pub mod metrics;
pub mod params;
pub mod vision;

mod cv;

pub use error::ControllerError;
pub use params::Params;
