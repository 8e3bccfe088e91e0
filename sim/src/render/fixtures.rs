//! Hand-made scene views for tests, benchmarks and demos, without the physics world: beds of
//! hexagonally packed grains with seeded albedo, and a tool pose.

use crate::view::{GrainsView, SandboxView, SceneView, ToolBox, ToolPart};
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
        let mut albedo = self.albedo.iter();
        let mut kept_albedo = Vec::with_capacity(self.albedo.len());
        self.centers_m.retain(|c| {
            let a = albedo.next().copied().unwrap_or(1.0);
            let k = keep(*c);
            if k {
                kept_albedo.push(a);
            }
            k
        });
        self.albedo = kept_albedo;
        self
    }

    /// The grains as the renderer sees them.
    pub fn view(&self) -> GrainsView<'_> {
        GrainsView {
            centers_m: &self.centers_m,
            radius_m: self.radius_m,
            albedo: &self.albedo,
        }
    }
}

/// The default tool (the physics world's `ToolShape::default()`: a 20 x 26 x 40 mm tip and a
/// 16 x 10 mm handle rising at 0.35 rad along the tool's `+x`), with its tip's bottom centre
/// at `tcp_m` and yaw `yaw_rad` about the vertical.
pub fn tool_at(tcp_m: [f32; 3], yaw_rad: f32) -> Vec<ToolBox> {
    let tip = [0.010f32, 0.013, 0.020];
    let (hw, ht, len, pitch) = (0.008f32, 0.005f32, 0.12f32, 0.35f32);
    let (s, c) = (yaw_rad / 2.0).sin_cos();
    let yaw_q = [0.0, 0.0, s, c];
    let (cy, sy) = (yaw_rad.cos(), yaw_rad.sin());
    let local_to_world = |p: [f32; 3]| {
        [
            tcp_m[0] + cy * p[0] - sy * p[1],
            tcp_m[1] + sy * p[0] + cy * p[1],
            tcp_m[2] + p[2],
        ]
    };
    // Handle: pitched by -pitch about the tool's y (rising along +x), then yawed.
    let l = len / 2.0;
    let handle_local = [
        tip[0] * 0.5 + l * pitch.cos(),
        0.0,
        2.0 * tip[2] - ht + l * pitch.sin(),
    ];
    let (ps, pc) = (-pitch / 2.0).sin_cos();
    let pitch_q = [0.0, ps, 0.0, pc];
    vec![
        ToolBox {
            center_m: local_to_world([0.0, 0.0, tip[2]]),
            half_extents_m: tip,
            rotation_xyzw: yaw_q,
            part: ToolPart::Tip,
        },
        ToolBox {
            center_m: local_to_world(handle_local),
            half_extents_m: [l, hw, ht],
            rotation_xyzw: quat_mul(yaw_q, pitch_q),
            part: ToolPart::Handle,
        },
    ]
}

/// Hamilton product of `[x, y, z, w]` quaternions.
fn quat_mul(a: [f32; 4], b: [f32; 4]) -> [f32; 4] {
    let [ax, ay, az, aw] = a;
    let [bx, by, bz, bw] = b;
    [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ]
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
