//! Initial-condition builders: grain centres filling a height profile on the floor.
//!
//! Grains are "rained": laid on a loose staggered lattice (in-layer spacing `2.6 r`, layers
//! `1.85 r` apart, alternate layers offset by half a spacing) with a seeded jitter of `0.2 r`,
//! so that no two overlap, then left to fall and settle into a disordered packing. A crystal
//! would hold vertical faces by geometry alone, hiding what cohesion does; a rained packing
//! slumps without cohesion as dry sand does. The lattice is filled to `h(x, y) / SHRINK`,
//! where `SHRINK` is the loose-to-settled height ratio, so the settled bed has the scene's
//! height.

use crate::SimError;
use crate::camera::Camera;
use crate::outline::{Footprint, PixelOutline};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sandservo_scenes::{InitialSand, RegionM};

/// Settled over loose height of a rained bed (packing fraction ~0.34 loose, ~0.58 settled).
pub const SHRINK: f64 = 0.6;

/// In-layer spacing of the rain lattice, grain radii.
const SPACING_RADII: f64 = 2.6;
/// Spacing of the rain lattice's layers, grain radii.
const LAYER_RADII: f64 = 1.85;
/// Most layers the rain lattice stacks.
const MAX_LAYERS: usize = 200;

/// Most grains a world may hold. 500k grains need ~7 GiB ([`BYTES_PER_GRAIN`]) and minutes per
/// push; past it a scene is a mistake (grains far too small, a box far too big), refused before
/// any memory is spent.
pub const MAX_GRAINS: usize = 500_000;

/// Resident memory per grain, bytes: ~15 KiB, from the `sim` bench (154 MiB at 10.5k grains,
/// 557 MiB at 36.5k: Rapier's bodies, colliders and contact pairs, and the renderer's share).
pub const BYTES_PER_GRAIN: f64 = 15.0 * 1024.0;

/// An upper estimate of how many grains [`grain_centers`] makes for `initial`, without making
/// them: lattice columns over the region times lattice layers up to the highest point.
pub fn estimated_grain_count(initial: &InitialSand, radius_m: f64, inner_size_m: [f64; 2]) -> f64 {
    let region = initial.region();
    let r = radius_m;
    let width = |lo: f64, hi: f64, half: f64| (hi.min(half) - lo.max(-half)).max(0.0);
    let wx = width(region.x_m[0], region.x_m[1], inner_size_m[0] / 2.0);
    let wy = width(region.y_m[0], region.y_m[1], inner_size_m[1] / 2.0);
    // Loose sand's bumps can overlap above its nominal top: allow for three of them.
    let top_m = match initial {
        InitialSand::Loose { roughness_m, .. } => initial.top_height_m() + 2.0 * roughness_m.abs(),
        _ => initial.top_height_m(),
    };
    let spacing = SPACING_RADII * r;
    let columns = (wx / spacing + 2.0) * (wy / spacing + 2.0);
    let layers = (top_m / SHRINK / (LAYER_RADII * r) + 2.0).min(MAX_LAYERS as f64 + 1.0);
    columns * layers
}

/// Refuses an initial sand of more than [`MAX_GRAINS`] grains (estimated), naming the estimate
/// and the memory it would need.
pub fn check_grain_budget(
    initial: &InitialSand,
    radius_m: f64,
    inner_size_m: [f64; 2],
) -> Result<(), SimError> {
    let n = estimated_grain_count(initial, radius_m, inner_size_m);
    if !(n.is_finite() && n <= MAX_GRAINS as f64) {
        return Err(crate::error::invalid(
            "initial",
            format!(
                "about {n:.3e} grains of radius {radius_m} m (~{:.3e} GiB); the limit is \
                 {MAX_GRAINS}: use coarser grains or less sand",
                n * BYTES_PER_GRAIN / f64::from(1u32 << 30)
            ),
        ));
    }
    Ok(())
}

/// Where an initial sand given in image pixels ([`InitialSand::Contour`],
/// [`InitialSand::Outline`]) lies on the floor: its outline seen through the scene's camera on
/// the bed's top plane. `None` for the kinds given in metres. An [`InitialSand::Image`] bed
/// must have been resolved to an outline by the application (which has the vision), and is an
/// error here.
pub fn footprint(initial: &InitialSand, camera: &Camera) -> Result<Option<Footprint>, SimError> {
    let size = [camera.width_px(), camera.height_px()];
    let (outline, height_m) = match initial {
        InitialSand::Contour {
            contour_px,
            sand_px,
            height_m,
            ..
        } => (
            PixelOutline::open_contour(contour_px, *sand_px, size)?,
            *height_m,
        ),
        InitialSand::Outline {
            polygons_px,
            height_m,
            ..
        } => (PixelOutline::polygons(polygons_px.clone())?, *height_m),
        InitialSand::Image { path, .. } => {
            return Err(crate::error::invalid(
                "initial",
                format!(
                    "kind = \"image\" ({}) is traced by the controller's vision: load the \
                     scene through `sandservo::beds` (the CLI does), which turns it into an \
                     outline",
                    path.display()
                ),
            ));
        }
        InitialSand::FlatBed { .. } | InitialSand::Piles { .. } | InitialSand::Loose { .. } => {
            return Ok(None);
        }
    };
    Ok(Some(Footprint::new(outline, camera.clone(), height_m)))
}

/// Height of the initial sand's surface at `(x, y)`, metres (0 outside its region, and for a
/// bed given in pixels, outside its `footprint`).
pub fn surface_height_m(
    initial: &InitialSand,
    bumps: &[Bump],
    footprint: Option<&Footprint>,
    x: f64,
    y: f64,
) -> f64 {
    let r = initial.region();
    if x < r.x_m[0] || x > r.x_m[1] || y < r.y_m[0] || y > r.y_m[1] {
        return 0.0;
    }
    match initial {
        InitialSand::FlatBed { height_m, .. } => *height_m,
        InitialSand::Contour { height_m, .. } | InitialSand::Outline { height_m, .. } => {
            if footprint.is_some_and(|f| f.contains(x, y)) {
                *height_m
            } else {
                0.0
            }
        }
        InitialSand::Image { .. } => 0.0,
        InitialSand::Piles {
            base_height_m,
            piles,
            ..
        } => piles.iter().fold(*base_height_m, |h, p| {
            let d2 =
                ((x - p.center_m[0]).powi(2) + (y - p.center_m[1]).powi(2)) / p.radius_m.powi(2);
            // A smooth mound: a raised cosine (flat top, sloping flanks).
            let mound = if d2 < 1.0 {
                p.height_m * 0.5 * (1.0 + (std::f64::consts::PI * d2.sqrt()).cos())
            } else {
                0.0
            };
            h.max(mound)
        }),
        InitialSand::Loose {
            mean_height_m,
            roughness_m,
            ..
        } => {
            let s: f64 = bumps.iter().map(|b| b.at(x, y)).sum();
            (mean_height_m + roughness_m * s).max(0.0)
        }
    }
}

/// One seeded bump of the loose-sand profile: a Gaussian of unit-ish amplitude.
#[derive(Debug, Clone, Copy)]
pub struct Bump {
    center_m: [f64; 2],
    sigma_m: f64,
    amplitude: f64,
}

impl Bump {
    fn at(&self, x: f64, y: f64) -> f64 {
        let d2 = (x - self.center_m[0]).powi(2) + (y - self.center_m[1]).powi(2);
        self.amplitude * (-d2 / (2.0 * self.sigma_m * self.sigma_m)).exp()
    }
}

/// Seeded bumps for loose sand (empty for the other kinds).
pub fn bumps(initial: &InitialSand, seed: u64) -> Vec<Bump> {
    let InitialSand::Loose { region, .. } = initial else {
        return Vec::new();
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x6c6f_6f73_6573_616e);
    let RegionM { x_m, y_m } = *region;
    let area = (x_m[1] - x_m[0]) * (y_m[1] - y_m[0]);
    let n = ((area / 0.002).ceil() as usize).clamp(4, 400);
    (0..n)
        .map(|_| Bump {
            center_m: [
                rng.random_range(x_m[0]..x_m[1]),
                rng.random_range(y_m[0]..y_m[1]),
            ],
            sigma_m: rng.random_range(0.01..0.025),
            amplitude: rng.random_range(-1.0..1.0),
        })
        .collect()
}

/// Grain centres filling the initial sand, clipped to the sandbox interior. A bed given in
/// image pixels needs the scene's `camera` ([`footprint`]); the others ignore it.
pub fn grain_centers(
    initial: &InitialSand,
    camera: Option<&Camera>,
    radius_m: f64,
    inner_size_m: [f64; 2],
    seed: u64,
) -> Result<Vec<[f64; 3]>, SimError> {
    let footprint = match camera {
        Some(camera) => footprint(initial, camera)?,
        None => None,
    };
    if footprint.is_none()
        && matches!(
            initial,
            InitialSand::Contour { .. } | InitialSand::Outline { .. } | InitialSand::Image { .. }
        )
    {
        return Err(crate::error::invalid(
            "initial",
            "a bed given in image pixels needs the scene's camera",
        ));
    }
    let bumps = bumps(initial, seed);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let region = initial.region();
    let r = radius_m;
    let jitter = 0.2 * r;
    let spacing = SPACING_RADII * r;
    // Keep a grain's surface at least a jitter away from the walls.
    let x_lo = region.x_m[0].max(-inner_size_m[0] / 2.0 + r * 1.25);
    let x_hi = region.x_m[1].min(inner_size_m[0] / 2.0 - r * 1.25);
    let y_lo = region.y_m[0].max(-inner_size_m[1] / 2.0 + r * 1.25);
    let y_hi = region.y_m[1].min(inner_size_m[1] / 2.0 - r * 1.25);
    let dz = LAYER_RADII * r;
    let mut out = Vec::new();
    let mut layer = 0usize;
    loop {
        let z = r * 1.01 + layer as f64 * dz;
        let off = if layer % 2 == 1 { spacing / 2.0 } else { 0.0 };
        let mut placed_any = false;
        let mut y = y_lo + off;
        while y <= y_hi + 1e-12 {
            let mut x = x_lo + off;
            while x <= x_hi + 1e-12 {
                let h = surface_height_m(initial, &bumps, footprint.as_ref(), x, y);
                // The grain's top must lie under the surface (half a radius of tolerance).
                if h > 0.0 && z + 0.5 * r <= h / SHRINK {
                    if out.len() > MAX_GRAINS {
                        // Over the budget: the world builder refuses it; stop allocating.
                        return Ok(out);
                    }
                    out.push([
                        x + rng.random_range(-jitter..jitter),
                        y + rng.random_range(-jitter..jitter),
                        z,
                    ]);
                    placed_any = true;
                }
                x += spacing;
            }
            y += spacing;
        }
        if !placed_any && layer > 0 {
            break;
        }
        layer += 1;
        if layer > MAX_LAYERS {
            break;
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flat_bed_fills_its_region_and_nothing_else() {
        let initial = InitialSand::FlatBed {
            region: RegionM {
                x_m: [-0.05, 0.0],
                y_m: [-0.02, 0.02],
            },
            height_m: 0.02,
            surface: None,
        };
        let g = grain_centers(&initial, None, 0.003, [0.2, 0.2], 1).expect("grains");
        assert!(!g.is_empty());
        for p in &g {
            assert!(p[0] >= -0.05 - 0.001 && p[0] <= 0.001, "{p:?}");
            assert!(p[2] + 0.003 <= 0.02 / SHRINK + 0.0015, "{p:?}");
        }
        // Same seed, same grains.
        assert_eq!(
            g,
            grain_centers(&initial, None, 0.003, [0.2, 0.2], 1).expect("grains")
        );
    }
}
