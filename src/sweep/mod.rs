//! Parameter sweeps (`sandservo sweep`): a plan names scenes, strategies, seeds and a grid or
//! list of overrides of any params (or scene) field; every combination is one run (a cell)
//! with its own folder and a stable id. Cells run locally on all cores, or as a slice
//! (`--shard I/N`) of a Slurm array job written by `sweep slurm`; finished cells are skipped
//! and interrupted ones redone, so a sweep resumes after any stop. `sweep merge` gathers the
//! results into one table (CSV and Parquet) and the policy-benchmark report.
//!
//! - [`plan`]: the plan file, its resolution and expansion into cells, the ids;
//! - [`shard`]: slices of the cells;
//! - [`run`]: running a cell in its folder (lock, skip, resume, result);
//! - [`slurm`]: the sbatch array script;
//! - [`merge`]: the merged table and report;
//! - [`charts`]: the report's charts.

pub mod charts;
pub mod merge;
pub mod plan;
pub mod run;
pub mod shard;
pub mod slurm;

pub use plan::{Cell, Expansion, Plan, Setting};
pub use run::{Outcome, Sweep};
pub use shard::Shard;
