//! The kinetic-sand testbed's simulator: a Rapier world of cohesive grains in a rigid sandbox,
//! a kinematic tool driven by Cartesian velocity commands, ground truth for metrics, and an
//! off-screen wgpu top-down camera.
//!
//! It knows nothing of the controller: the controller sees only rendered images and the tool
//! height, exactly as on the real arm.

pub mod cache;
pub mod camera;
mod cohesion;
pub mod error;
pub mod init;
pub mod material;
pub mod outline;
pub mod render;
pub mod scenario;
pub mod script;
pub mod tool;
pub mod truth;
pub mod view;
pub mod watch;
pub mod world;

pub use error::SimError;
pub use material::{SandMaterial, SimConfig};
pub use tool::{ToolCommand, ToolLimits, ToolPose, ToolShape, ToolState};
pub use truth::{GrainCount, Heightmap};
pub use view::{GrainsView, SandboxView, SceneView, ToolBox, ToolPart};
pub use world::{RapierStages, SandWorld, StepInfo, WorldBuilder, WorldStats};
