//! Initial beds that need the controller's vision: a scene whose sand starts as a
//! photograph's sand mask (`kind = "image"`) is traced here into an outline the simulator
//! builds ([`InitialSand::Outline`]). Every command that loads a scene loads it through
//! [`load`].

use anyhow::{Context, Result, bail};
use sandservo_controller::Params;
use sandservo_controller::vision::{sand_mask, sand_outline};

use crate::scenes::{InitialSand, Scene};

/// Blobs and holes of the photograph's sand mask smaller than this are not traced, px
/// (crumbs on the floor, pores in the sand; the mask's own opening drops most of them).
pub const MIN_OUTLINE_AREA_PX: f64 = 50.0;

/// Largest photograph read, bytes.
pub const MAX_IMAGE_FILE_BYTES: u64 = 64 << 20;

/// A built-in scene by name or a scene file, with an image bed traced ([`resolve`]).
pub fn load(name_or_path: &str) -> Result<Scene> {
    let scene = Scene::load(name_or_path)?;
    resolve(scene)
}

/// `scene` with an [`InitialSand::Image`] bed replaced by the outline of the photograph's
/// sand mask (the controller's default segmentation); any other scene unchanged.
pub fn resolve(mut scene: Scene) -> Result<Scene> {
    let InitialSand::Image {
        region,
        height_m,
        path,
        surface,
    } = &scene.initial
    else {
        return Ok(scene);
    };
    let len = std::fs::metadata(path)
        .with_context(|| format!("scene {}: initial.path {}", scene.name, path.display()))?
        .len();
    if len > MAX_IMAGE_FILE_BYTES {
        bail!(
            "scene {}: initial.path {}: {len} bytes is not a camera image",
            scene.name,
            path.display()
        );
    }
    let image = image::open(path)
        .with_context(|| format!("scene {}: initial.path {}", scene.name, path.display()))?
        .to_rgb8();
    let want = (scene.camera.width_px, scene.camera.height_px);
    if image.dimensions() != want {
        bail!(
            "scene {}: initial.path {}: the image is {} x {} px, the camera's {} x {}",
            scene.name,
            path.display(),
            image.width(),
            image.height(),
            want.0,
            want.1
        );
    }
    let params = Params::default();
    let mask = sand_mask(&image, &params.segmentation)?;
    let polygons_px = sand_outline(&mask, MIN_OUTLINE_AREA_PX)?;
    if polygons_px.is_empty() {
        bail!(
            "scene {}: initial.path {}: no sand found in the image",
            scene.name,
            path.display()
        );
    }
    scene.initial = InitialSand::Outline {
        region: *region,
        height_m: *height_m,
        polygons_px,
        surface: *surface,
    };
    scene
        .validate(std::path::Path::new(&format!("scene {}", scene.name)))
        .context("the traced image bed")?;
    Ok(scene)
}
