//! The off-screen top-down camera: renders a [`SceneView`](crate::view::SceneView) to the
//! 8-bit RGB image the controller sees and a float z-depth image, with wgpu.
//!
//! It runs headless on any wgpu adapter: a GPU when there is one, Mesa's lavapipe (Vulkan on
//! the CPU) on CI and the 2-core machines ([`AdapterChoice`], `SANDSERVO_WGPU_FALLBACK=1`).
//! The grains are splatted on the CPU with rayon (exact ray-sphere hits, nearest first; on
//! lavapipe this beat instanced impostors, a compute splat and meshes); the camera does not
//! see them but the sand surface they make (`surface`: heights and coverage smoothed over
//! about a grain, normals from the smoothed heights, a sub-grain texture carried by each
//! grain). The floor, walls, table and tool are rasterised, and the lighting is done once per
//! change of the sand: an oblique key light with heightfield shadows, ambient light darkened
//! in grooves, and the real images' large-scale luminance field, so relief shows in
//! luminance as in the real images. That lit sand-and-box layer is cached and reused while
//! only the tool moves. Colours are calibrated on the real RealSense images (see
//! [`Appearance`]); seeded [`CameraEffects`] add the real sensor's blur and noise (on by
//! default) and optional exposure / white-balance jitter.
//!
//! ```text
//! box changed?   [box + table -> geometry G-buffer] -> its depth read back to the CPU
//! sand changed?  CPU splat -> surface, merged with that depth -> upload -> [relief, 1/8 res]
//!                -> [shade] -> static layer (only the rectangles the moved grains can change)
//! every frame:   copy static layer -> [tool] -> copy -> map -> RGB8 + depth -> camera effects (CPU)
//! ```
//!
//! Build a [`Renderer`] from a [`Camera`](crate::camera::Camera) and a [`RenderConfig`], then
//! [`Renderer::render`] a view into a [`Frame`]; [`fixtures`] makes views by hand (no physics)
//! for tests and benchmarks, and [`renderer_or_skip`] is how tests get a renderer.

pub use adapter::{AdapterSummary, renderer_or_skip};
pub use config::{
    AdapterChoice, Appearance, CameraEffects, ENV_FORCE_FALLBACK, ENV_REQUIRE_ADAPTER, Lighting,
    RenderConfig,
};
pub use error::RenderError;
pub use renderer::{DepthImage, Frame, RenderStats, Renderer};

mod adapter;
mod config;
mod dirty;
mod effects;
mod error;
pub mod fixtures;
mod geometry;
mod pipelines;
mod readback;
mod renderer;
mod splat;
mod surface;
