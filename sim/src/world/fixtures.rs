//! Small settled worlds for tests and examples (full-size scenes take a minute to build).

use super::SandWorld;
use crate::error::SimError;
use crate::init;
use crate::material::SandMaterial;
use crate::view::SandboxView;
use sandservo_scenes::{InitialSand, MaterialSpec, RegionM};

/// A settled bed of the default (kinetic sand) material, 6 x 6 cm and 1.5 cm deep, at the
/// left of a 14 x 10 cm box (its front edge at `x = 0`, a few hundred grains), packed from
/// seed 3, with the tool starting at `tool_start_m` for a robot base turned by
/// `base_yaw_rad`.
pub fn small_bed(tool_start_m: [f64; 3], base_yaw_rad: f64) -> Result<SandWorld, SimError> {
    const BOX_M: [f64; 2] = [0.14, 0.1];
    const SEED: u64 = 3;
    let material = SandMaterial::from_spec(&MaterialSpec::default())?;
    let initial = InitialSand::FlatBed {
        region: RegionM {
            x_m: [-0.06, 0.0],
            y_m: [-0.03, 0.03],
        },
        height_m: 0.015,
        surface: None,
    };
    let centers = init::grain_centers(&initial, None, material.grain_radius_m, BOX_M, SEED)?;
    let mut w = SandWorld::builder(
        material,
        SandboxView {
            inner_size_m: BOX_M.map(|m| m as f32),
            wall_height_m: 0.05,
            wall_thickness_m: 0.01,
        },
        &centers,
    )
    .base_yaw_rad(base_yaw_rad)
    .seed(SEED)
    .tool_start_m(tool_start_m)
    .build()?;
    w.settle(0.3, 1.0)?;
    Ok(w)
}
