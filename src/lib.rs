//! The `sandservo` facade: the workspace's crates under one roof, for the CLI, the
//! integration tests in `tests/` and the benchmarks in `benches/`.
//!
//! - [`scenes`]: experiments as data.
//! - [`sim`]: the kinetic-sand simulator and the top-down camera.
//! - [`controller`]: the paper's controller.
//! - [`learn`]: the learned push strategy's network and its training.
//! - [`beds`]: initial beds traced from photographs.
//! - [`demos`]: synthetic push demonstrations recorded in the simulator.
//! - [`experiment`]: one shaping experiment, from a scene to a finished output folder.
//! - [`models`]: the shipped default push model.
//! - [`policy_bench`]: push strategies against each other on scenes over seeds.
//! - [`pushes`]: real pushes replayed in the simulator, scored, and the sand calibrated on them.
//! - [`realism`]: how close the simulated camera is to the real one.
//! - [`truth`]: ground truth measured beside a closed-loop run.
//! - [`report`]: a run's report page, charts and image strip.
//! - [`schedule`]: the order in which a benchmark's workers take its cells.
//! - [`suite`]: the paper's experiments as one suite, with its report.
//! - [`sweep`]: parameter sweeps, local or on Slurm, resumable, merged into one table.

pub use sandservo_controller as controller;
pub use sandservo_learn as learn;
pub use sandservo_scenes as scenes;
pub use sandservo_sim as sim;

pub mod beds;
pub mod demos;
pub mod experiment;
pub mod models;
pub mod policy_bench;
pub mod pushes;
pub mod realism;
pub mod report;
pub mod schedule;
#[cfg(feature = "kinova")]
pub mod sim_driver;
pub mod suite;
pub mod sweep;
pub mod truth;
