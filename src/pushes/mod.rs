//! Real pushes in the simulator (issue 38): replay the paper's human pushes on beds made from
//! their before-contours, score the simulated edge against the real after-contour, and read
//! the score against two baselines; calibrate the sand on them by leave-one-user-out
//! cross-validation.
//!
//! - [`cases`]: the cases file (JSON lines), checked line by line.
//! - [`metric`]: the error between two edges, and the identity and footprint baselines.
//! - [`replay`]: one case in the simulator.
//! - [`run`]: every case of a file on all cores into an output folder, resumable.
//! - [`stats`]: summaries, paired comparisons with bootstrap intervals, cross-validation.
//! - [`report`]: the overlays, the histogram and the page.

pub mod calibrate;
pub mod cases;
pub mod metric;
pub mod replay;
pub mod report;
pub mod run;
pub mod stats;

pub use cases::{PushCase, read_cases};
pub use replay::{PathMode, ReplaySettings, Replayer};
pub use run::{ReplayLine, replay_cases};
