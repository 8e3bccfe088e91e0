//! Hand-made scene views for tests, benchmarks and demos, without the physics world: beds of
//! hexagonally packed grains with seeded albedo, and a tool pose.

use crate::tool::{ToolShape, ToolState};
use crate::view::{GrainsView, SandboxView, SceneView, ToolBox};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Grains owned by the caller, viewable as a [`GrainsView`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GrainSet {
    /// Grain centres, world metres.
    pub centers_m: Vec<[f32; 3]>,
    /// Radius shared by all grains, metres.
    pub radius_m: f32,
    /// Per-grain albedo (the world's draw: uniform in `0.80..1.12`).
    pub albedo: Vec<f32>,
    /// Per-grain loose flags (empty: none loose; see [`GrainSet::loosen`]).
    pub loose: Vec<bool>,
}

/// Albedo range the physics world draws from (`SandWorld`), reused so hand-made beds look
/// like simulated ones.
pub const WORLD_ALBEDO_RANGE: std::ops::Range<f32> = 0.80..1.12;

impl GrainSet {
    /// An empty set of grains of radius `radius_m`.
    pub fn new(radius_m: f32) -> Self {
        GrainSet {
            radius_m,
            ..Default::default()
        }
    }

    /// Adds `layers` hexagonally close-packed layers (ABC stacking) filling the rectangle
    /// `x_m` x `y_m` on the floor (see [`hex_fill`](Self::hex_fill) for jitter and seed).
    pub fn hex_bed(
        self,
        x_m: [f32; 2],
        y_m: [f32; 2],
        layers: usize,
        jitter_radii: f32,
        seed: u64,
    ) -> Self {
        let r = self.radius_m;
        let top_m = 2.0 * r + layers.saturating_sub(1) as f32 * (8.0f32 / 3.0).sqrt() * r;
        if layers == 0 {
            return self;
        }
        self.hex_fill(x_m, y_m, jitter_radii, seed, |_, _| top_m + 1e-6)
    }

    /// Adds hexagonally close-packed grains (ABC stacking) over the rectangle `x_m` x `y_m`,
    /// every lattice site whose grain top stays under the surface `top_m(x, y)` (metres above
    /// the floor): flat beds, piles and grooves as height functions. Each centre is jittered
    /// by up to `jitter_radii` radii in `x` and `y` so the top does not look like a lattice;
    /// albedo is drawn from [`WORLD_ALBEDO_RANGE`]. Everything random comes from `seed`.
    pub fn hex_fill(
        mut self,
        x_m: [f32; 2],
        y_m: [f32; 2],
        jitter_radii: f32,
        seed: u64,
        top_m: impl Fn(f32, f32) -> f32,
    ) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let r = self.radius_m;
        if r.is_nan() || r <= 0.0 {
            return self;
        }
        let dx = 2.0 * r;
        let dy = 3f32.sqrt() * r;
        let dz = (8.0f32 / 3.0).sqrt() * r;
        for layer in 0.. {
            let z = r + layer as f32 * dz;
            // ABC stacking: each layer shifted by a third of the unit cell.
            let (ox, oy) = match layer % 3 {
                0 => (0.0, 0.0),
                1 => (r, dy / 3.0),
                _ => (0.0, 2.0 * dy / 3.0),
            };
            let mut any = false;
            let mut row = 0usize;
            loop {
                let y = y_m[0] + r + oy + row as f32 * dy;
                if y > y_m[1] - r {
                    break;
                }
                let shift = if row % 2 == 1 { r } else { 0.0 };
                let mut col = 0usize;
                loop {
                    let x = x_m[0] + r + ox + shift + col as f32 * dx;
                    if x > x_m[1] - r {
                        break;
                    }
                    // Draw the jitter and albedo for every site, so a site's grain does not
                    // depend on which other sites are filled.
                    let jx = rng.random_range(-1.0f32..=1.0) * jitter_radii * r;
                    let jy = rng.random_range(-1.0f32..=1.0) * jitter_radii * r;
                    let albedo = rng.random_range(WORLD_ALBEDO_RANGE);
                    if z + r <= top_m(x, y) {
                        self.centers_m.push([x + jx, y + jy, z]);
                        self.albedo.push(albedo);
                        any = true;
                    }
                    col += 1;
                }
                row += 1;
            }
            if !any || layer > 10_000 {
                break;
            }
        }
        self
    }

    /// Keeps only the grains for which `keep(center)` holds (e.g. to dig a groove).
    pub fn retain(mut self, keep: impl Fn([f32; 3]) -> bool) -> Self {
        let kept: Vec<bool> = self.centers_m.iter().map(|c| keep(*c)).collect();
        let mut k = kept.iter();
        self.centers_m.retain(|_| *k.next().unwrap_or(&false));
        let mut k = kept.iter();
        self.albedo.retain(|_| *k.next().unwrap_or(&false));
        if !self.loose.is_empty() {
            let mut k = kept.iter();
            self.loose.retain(|_| *k.next().unwrap_or(&false));
        }
        self
    }

    /// Marks the grains for which `loose(center)` holds as lying in loose sand (the others
    /// settled).
    pub fn loosen(mut self, loose: impl Fn([f32; 3]) -> bool) -> Self {
        self.loose = self.centers_m.iter().map(|c| loose(*c)).collect();
        self
    }

    /// The grains as the renderer sees them.
    pub fn view(&self) -> GrainsView<'_> {
        GrainsView {
            centers_m: &self.centers_m,
            radius_m: self.radius_m,
            albedo: &self.albedo,
            loose: &self.loose,
        }
    }
}

/// The physics world's default tool (`ToolShape::default()`), with its tip's bottom centre at
/// `tcp_m` and yaw `yaw_rad` about the vertical: the same boxes the world hands the renderer.
pub fn tool_at(tcp_m: [f32; 3], yaw_rad: f32) -> Vec<ToolBox> {
    let state = ToolState {
        position_m: tcp_m.map(f64::from),
        yaw_rad: f64::from(yaw_rad),
        ..ToolState::default()
    };
    state.boxes(&ToolShape::default())
}

/// A scene view of `grains` in `sandbox`, with `tool` boxes.
pub fn scene_view<'a>(
    grains: &'a GrainSet,
    sandbox: SandboxView,
    tool: Vec<ToolBox>,
) -> SceneView<'a> {
    SceneView {
        grains: grains.view(),
        sandbox,
        tool,
    }
}

/// The default sandbox of the scenes (0.42 x 0.32 m inside, 6 cm walls, 1 cm thick).
pub fn default_sandbox() -> SandboxView {
    SandboxView {
        inner_size_m: [0.42, 0.32],
        wall_height_m: 0.06,
        wall_thickness_m: 0.01,
    }
}
