//! The grains, splatted on the CPU into a layer the GPU composites with the rest.
//!
//! Why the CPU: on lavapipe (the CI's and the 2-core machines' only adapter) a rayon splat of
//! exact ray-sphere hits beat instanced impostors (35-45 ms per 10k-grain frame), a compute
//! splat (27-33 ms) and icospheres (80-230 ms). Per pixel it stores the nearest grain's
//! z-depth, its world normal, its albedo and the occlusion by the neighbouring grains (how far
//! the surface a grain radius away rises above the point: dark gaps between grains). Lighting
//! stays on the GPU, so grains and rigid geometry are shaded by one model.
//!
//! Only the top of the sand can be seen, so grains buried more than a few radii under the
//! local top (from a coarse grid of top heights) are skipped before splatting.

use crate::camera::Camera;
use crate::view::GrainsView;
use rayon::prelude::*;

/// Depth written where no grain is seen.
pub(crate) const EMPTY_DEPTH_M: f32 = f32::MAX;
/// Rows per parallel band (small enough for load balance on 2 cores, large enough that a
/// grain rarely spans more than two bands).
const BAND_ROWS: usize = 8;

/// The camera, in the form the splat needs it.
#[derive(Debug, Clone)]
pub(crate) struct SplatCamera {
    width: usize,
    height: usize,
    /// `(u - cx) / fx` for every column.
    ray_x: Vec<f32>,
    /// `(v - cy) / fy` for every row.
    ray_y: Vec<f32>,
    fx: f32,
    fy: f32,
    cx: f32,
    cy: f32,
    /// World-to-camera rotation rows.
    rot: [[f32; 3]; 3],
    center: [f32; 3],
}

impl SplatCamera {
    pub fn new(cam: &Camera) -> Self {
        let [fx, fy] = cam.focal_px();
        let [cx, cy] = cam.principal_point_px();
        let r = cam.world_to_camera_rotation();
        let c = cam.center_m();
        SplatCamera {
            width: cam.width_px() as usize,
            height: cam.height_px() as usize,
            ray_x: (0..cam.width_px())
                .map(|i| ((f64::from(i) - cx) / fx) as f32)
                .collect(),
            ray_y: (0..cam.height_px())
                .map(|j| ((f64::from(j) - cy) / fy) as f32)
                .collect(),
            fx: fx as f32,
            fy: fy as f32,
            cx: cx as f32,
            cy: cy as f32,
            rot: [0, 1, 2].map(|i| [0, 1, 2].map(|k| r[(i, k)] as f32)),
            center: c.map(|v| v as f32),
        }
    }

    fn to_camera(&self, p: [f32; 3]) -> [f32; 3] {
        let d = [
            p[0] - self.center[0],
            p[1] - self.center[1],
            p[2] - self.center[2],
        ];
        self.rot
            .map(|row| row[0] * d[0] + row[1] * d[1] + row[2] * d[2])
    }

    fn to_world_dir(&self, v: [f32; 3]) -> [f32; 3] {
        let r = &self.rot;
        [0, 1, 2].map(|k| r[0][k] * v[0] + r[1][k] * v[1] + r[2][k] * v[2])
    }
}

/// The splatted grain layer merged with the box and table: one entry per pixel, row-major.
#[derive(Debug, Clone, Default)]
pub(crate) struct GrainLayer {
    /// Z-depth of the surface seen (the nearest grain, or the box and table), metres
    /// ([`EMPTY_DEPTH_M`] where nothing is).
    pub depth_m: Vec<f32>,
    /// RGBA8 little-endian: world normal `x, y` as `n * 0.5 + 0.5` (`z >= 0` is implied: the
    /// camera sees only surfaces facing up), occlusion by the neighbouring grains `0..1`,
    /// albedo `/ 2` (at least 1/255: alpha 0 means the pixel is not a grain's).
    pub packed: Vec<u32>,
    /// Grains drawn after culling (for statistics).
    pub drawn: usize,
}

/// Reusable allocations of the splat.
#[derive(Debug, Default)]
pub(crate) struct SplatScratch {
    cam_centers: Vec<[f32; 3]>,
    order: Vec<u32>,
    cell_top: Vec<f32>,
    bands: Vec<Vec<u32>>,
    bbox: Vec<[u16; 4]>,
}

/// Extent of a sphere's image along one axis: the two tangent planes through the optical
/// centre that contain the other image axis. `x` is the camera-frame coordinate along that
/// axis, `z` the depth. Returns `(lo, hi)` in normalised image coordinates (`x / z`).
fn tangent_extent(x: f32, z: f32, r: f32) -> (f32, f32) {
    let a = z * z - r * r;
    let disc = (x * x + z * z - r * r).max(0.0).sqrt() * r;
    ((x * z - disc) / a, (x * z + disc) / a)
}

/// How the grains are splatted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SplatParams {
    /// Grains deeper than this many radii under the local top are skipped (infinite: none).
    pub cull_depth_radii: f32,
    /// Drawn radius over physical radius.
    pub radius_scale: f32,
}

/// Splats `grains` into `out` (resized to the image), in front of `background_depth_m` (the
/// rasterised box and table, row-major; ignored unless it has one entry per pixel).
pub(crate) fn splat(
    cam: &SplatCamera,
    grains: &GrainsView<'_>,
    params: SplatParams,
    background_depth_m: &[f32],
    out: &mut GrainLayer,
    scratch: &mut SplatScratch,
) {
    let cull_depth_radii = params.cull_depth_radii;
    let (w, h) = (cam.width, cam.height);
    out.depth_m.clear();
    out.depth_m.resize(w * h, EMPTY_DEPTH_M);
    out.packed.clear();
    out.packed.resize(w * h, 0);
    out.drawn = 0;
    let r_phys = grains.radius_m;
    // The drawn radius; culling works with the physical one.
    let r = r_phys * params.radius_scale;
    let n = grains.centers_m.len();
    if n == 0 || r.is_nan() || r <= 0.0 {
        merge_background(out, background_depth_m);
        return;
    }

    // 1. Cull: a grid of cells 2r wide holding the highest centre in each; a grain lower than
    //    the lowest top of its 3x3 neighbourhood by more than the cull depth is hidden under
    //    at least a layer of grains (empty cells count as -inf, so edges are never culled).
    let cull = cull_depth_radii.is_finite();
    let cell = 2.0 * r_phys;
    let (mut x0, mut y0, mut x1, mut y1) = (f32::MAX, f32::MAX, f32::MIN, f32::MIN);
    for c in grains.centers_m.iter().filter(|_| cull) {
        x0 = x0.min(c[0]);
        y0 = y0.min(c[1]);
        x1 = x1.max(c[0]);
        y1 = y1.max(c[1]);
    }
    let nx = (((x1 - x0) / cell) as usize + 1).min(4096);
    let ny = (((y1 - y0) / cell) as usize + 1).min(4096);
    let cell_of = |c: &[f32; 3]| -> (usize, usize) {
        (
            (((c[0] - x0) / cell) as usize).min(nx - 1),
            (((c[1] - y0) / cell) as usize).min(ny - 1),
        )
    };
    if cull {
        scratch.cell_top.clear();
        scratch.cell_top.resize(nx * ny, f32::NEG_INFINITY);
        for c in grains.centers_m {
            let (i, j) = cell_of(c);
            let t = &mut scratch.cell_top[j * nx + i];
            *t = t.max(c[2]);
        }
    }
    let cull_depth_m = cull_depth_radii * r_phys;
    let visible = |c: &[f32; 3]| -> bool {
        if !cull {
            return true;
        }
        let (i, j) = cell_of(c);
        let mut lowest_top = f32::INFINITY;
        for jj in j.saturating_sub(1)..=(j + 1).min(ny - 1) {
            for ii in i.saturating_sub(1)..=(i + 1).min(nx - 1) {
                lowest_top = lowest_top.min(scratch.cell_top[jj * nx + ii]);
            }
        }
        // A neighbourhood cut by the grid's border is open to the side: keep.
        let inner = i > 0 && j > 0 && i + 1 < nx && j + 1 < ny;
        !inner || c[2] >= lowest_top - cull_depth_m
    };

    // 2. Camera-frame centres of the kept grains, nearest first, so later (deeper) grains
    //    mostly fail the depth test before the square root.
    scratch.cam_centers.clear();
    scratch.order.clear();
    for (k, c) in grains.centers_m.iter().enumerate() {
        let m = cam.to_camera(*c);
        scratch.cam_centers.push(m);
        if m[2] > r * 1.01 && visible(c) {
            scratch.order.push(k as u32);
        }
    }
    let cc = &scratch.cam_centers;
    scratch
        .order
        .sort_by(|a, b| cc[*a as usize][2].total_cmp(&cc[*b as usize][2]));
    out.drawn = scratch.order.len();

    // 3. Bin the grains' pixel boxes into bands of rows.
    let n_bands = h.div_ceil(BAND_ROWS);
    scratch.bands.resize_with(n_bands, Vec::new);
    for b in &mut scratch.bands {
        b.clear();
    }
    scratch.bbox.clear();
    scratch.bbox.resize(n, [0; 4]);
    for &k in &scratch.order {
        let m = cc[k as usize];
        let (ulo, uhi) = tangent_extent(m[0], m[2], r);
        let (vlo, vhi) = tangent_extent(m[1], m[2], r);
        let u0 = (cam.fx * ulo + cam.cx).ceil().max(0.0);
        let u1 = (cam.fx * uhi + cam.cx).floor().min(w as f32 - 1.0);
        let v0 = (cam.fy * vlo + cam.cy).ceil().max(0.0);
        let v1 = (cam.fy * vhi + cam.cy).floor().min(h as f32 - 1.0);
        if u1 < u0 || v1 < v0 {
            continue;
        }
        let bb = [u0 as u16, u1 as u16, v0 as u16, v1 as u16];
        scratch.bbox[k as usize] = bb;
        for band in (bb[2] as usize / BAND_ROWS)..=(bb[3] as usize / BAND_ROWS) {
            scratch.bands[band].push(k);
        }
    }

    // 4. Per band, in parallel: exact ray-sphere hits, nearest wins. Grains are visited in
    //    the same order in every run, so the layer is deterministic.
    let r2 = r * r;
    let inv_r = 1.0 / r;
    let bands = &scratch.bands;
    let bbox = &scratch.bbox;
    out.depth_m
        .par_chunks_mut(BAND_ROWS * w)
        .zip(out.packed.par_chunks_mut(BAND_ROWS * w))
        .enumerate()
        .for_each(|(band, (depth, packed))| {
            let row0 = band * BAND_ROWS;
            let rows = depth.len() / w;
            for &k in &bands[band] {
                let k = k as usize;
                let m = cc[k];
                let mm = m[0] * m[0] + m[1] * m[1] + m[2] * m[2] - r2;
                let nearest = m[2] - r;
                let [u0, u1, v0, v1] = bbox[k].map(usize::from);
                // Alpha 0 marks "no grain here" for the shader: a black grain keeps 1.
                let albedo = (grains.albedo[k] * 127.5).clamp(1.0, 255.0) as u32;
                for v in v0.max(row0)..=v1.min(row0 + rows - 1) {
                    let b = cam.ray_y[v];
                    let line = (v - row0) * w;
                    for u in u0..=u1 {
                        let px = line + u;
                        if depth[px] <= nearest {
                            continue;
                        }
                        let a = cam.ray_x[u];
                        // Ray t * (a, b, 1): t is the z-depth of the hit.
                        let dd = a * a + b * b + 1.0;
                        let dm = a * m[0] + b * m[1] + m[2];
                        let disc = dm * dm - dd * mm;
                        if disc < 0.0 {
                            continue;
                        }
                        let t = (dm - disc.sqrt()) / dd;
                        if t >= depth[px] {
                            continue;
                        }
                        depth[px] = t;
                        let nc = [
                            (t * a - m[0]) * inv_r,
                            (t * b - m[1]) * inv_r,
                            (t - m[2]) * inv_r,
                        ];
                        let nw = cam.to_world_dir(nc);
                        let q = |x: f32| ((x * 0.5 + 0.5) * 255.0 + 0.5).clamp(0.0, 255.0) as u32;
                        packed[px] = q(nw[0]) | (q(nw[1]) << 8) | (albedo << 24);
                    }
                }
            }
        });

    // 5. Occlusion between grains: 4 taps of a rotated cross a grain radius away (rotated so
    //    the taps do not line up with packed rows); each tap that rises above the point by
    //    its distance or more occludes fully.
    let depth = &out.depth_m;
    let fx = cam.fx;
    out.packed
        .par_chunks_mut(w)
        .enumerate()
        .for_each(|(v, row)| {
            for (u, p) in row.iter_mut().enumerate() {
                let d = depth[v * w + u];
                if d >= EMPTY_DEPTH_M {
                    continue;
                }
                let rho = (fx * r / d).max(1.5);
                let (a, b) = ((rho).round() as isize, (0.5 * rho).round() as isize);
                let inv_rho_m = fx / (rho * 1.118 * d);
                let mut occ = 0.0;
                for (du, dv) in [(a, b), (-b, a), (-a, -b), (b, -a)] {
                    let (uu, vv) = (u as isize + du, v as isize + dv);
                    if uu < 0 || vv < 0 || uu >= w as isize || vv >= h as isize {
                        continue;
                    }
                    let dt = depth[vv as usize * w + uu as usize];
                    occ += ((d - dt) * inv_rho_m).clamp(0.0, 1.0);
                }
                let q = (occ * 0.25 * 255.0 + 0.5) as u32;
                *p |= q.min(255) << 16;
            }
        });
    merge_background(out, background_depth_m);
}

/// Where the box or table is nearer than any grain, the surface is theirs: its depth, and no
/// grain data (alpha 0).
fn merge_background(out: &mut GrainLayer, background_depth_m: &[f32]) {
    if background_depth_m.len() != out.depth_m.len() {
        return;
    }
    out.depth_m
        .par_iter_mut()
        .zip(out.packed.par_iter_mut())
        .zip(background_depth_m.par_iter())
        .for_each(|((d, p), b)| {
            if *b <= *d {
                *d = *b;
                *p = 0;
            }
        });
}
