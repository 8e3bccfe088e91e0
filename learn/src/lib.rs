//! The learned push strategy (Sect. 5.4.1, eq. 16): the paper's network (`4N -> 100 -> 100 ->
//! 100 -> 4`, ReLU) in candle on the CPU, trained on state-action pairs by full-batch Adam on
//! the smooth-L1 loss, saved as safetensors with a JSON description, and plugged into the
//! controller as a [`sandservo_controller::policy::PushModel`].
//!
//! ```no_run
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use sandservo_learn::{Samples, TrainConfig, model_file, train};
//! let samples = Samples::new(10)?; // fill with `Samples::push` or `Samples::from_triplets`
//! let net = train(&samples, &TrainConfig::default(), None, &[], &mut |_| {
//!     std::ops::ControlFlow::Continue(())
//! })?;
//! model_file::save(&net, std::path::Path::new("push.safetensors"))?;
//! # Ok(()) }
//! ```

pub mod error;
pub mod kernels;
pub mod model;
pub mod model_file;
pub mod network;
pub mod normalise;
pub mod samples;
pub mod train;

pub use error::LearnError;
pub use model::{MaePx, PushNet};
pub use samples::{Samples, Split, SplitFractions};
pub use train::{Progress, TrainConfig, TrainingInfo, train};
