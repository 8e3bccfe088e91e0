//! The grains, splatted on the CPU into a layer the GPU composites with the rest.
//!
//! Why the CPU: on lavapipe (the CI's and the 2-core machines' only adapter) a rayon splat of
//! exact ray-sphere hits beat instanced impostors, a compute splat and icospheres. Per pixel
//! it stores the nearest grain's z-depth and its albedo byte: the grain's seeded albedo times
//! a sub-grain texture fixed to the grain (a hash of the grain's albedo bits and of where on
//! the grain the ray lands), so the texture moves with the grain and stays put when it does
//! not. [`super::surface`] then turns these buffers into the visible sand surface. Lighting
//! stays on the GPU, so sand and rigid geometry are shaded by one model.
//!
//! Only the top of the sand can be seen, so grains buried more than a few radii under the
//! local top (from a coarse grid of top heights) are skipped before splatting.

use super::surface::{self, LooseLook, SurfaceParams, SurfaceScratch};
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

    /// Image width, px.
    pub(crate) fn width(&self) -> usize {
        self.width
    }

    /// Image height, px.
    pub(crate) fn height(&self) -> usize {
        self.height
    }

    /// Focal length along u, px.
    pub(crate) fn fx(&self) -> f32 {
        self.fx
    }

    /// World `xy` directions of the image's `u` and `v` axes.
    pub(crate) fn image_axes_world(&self) -> [[f32; 2]; 2] {
        [
            [self.rot[0][0], self.rot[0][1]],
            [self.rot[1][0], self.rot[1][1]],
        ]
    }

    pub(crate) fn to_camera(&self, p: [f32; 3]) -> [f32; 3] {
        let d = [
            p[0] - self.center[0],
            p[1] - self.center[1],
            p[2] - self.center[2],
        ];
        self.rot
            .map(|row| row[0] * d[0] + row[1] * d[1] + row[2] * d[2])
    }
}

/// A rectangle of pixels, `[u0, u1) x [v0, v1)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct PixelRect {
    pub u0: usize,
    pub u1: usize,
    pub v0: usize,
    pub v1: usize,
}

impl PixelRect {
    /// The whole `w x h` image.
    pub fn full(w: usize, h: usize) -> Self {
        PixelRect {
            u0: 0,
            u1: w,
            v0: 0,
            v1: h,
        }
    }

    /// Whether it holds no pixel.
    pub fn is_empty(&self) -> bool {
        self.u1 <= self.u0 || self.v1 <= self.v0
    }

    /// Pixels inside.
    pub fn area(&self) -> usize {
        if self.is_empty() {
            0
        } else {
            (self.u1 - self.u0) * (self.v1 - self.v0)
        }
    }

    /// The smallest rectangle holding both (an empty one is ignored).
    pub fn union(&self, o: &PixelRect) -> PixelRect {
        if self.is_empty() {
            return *o;
        }
        if o.is_empty() {
            return *self;
        }
        PixelRect {
            u0: self.u0.min(o.u0),
            u1: self.u1.max(o.u1),
            v0: self.v0.min(o.v0),
            v1: self.v1.max(o.v1),
        }
    }

    /// Grown by `m` pixels on every side, clipped to a `w x h` image.
    pub fn grown(&self, m: usize, w: usize, h: usize) -> PixelRect {
        if self.is_empty() {
            return *self;
        }
        PixelRect {
            u0: self.u0.saturating_sub(m),
            u1: (self.u1 + m).min(w),
            v0: self.v0.saturating_sub(m),
            v1: (self.v1 + m).min(h),
        }
    }

    fn intersects_bbox(&self, bb: &[u16; 4]) -> bool {
        (bb[0] as usize) < self.u1
            && (bb[1] as usize) >= self.u0
            && (bb[2] as usize) < self.v1
            && (bb[3] as usize) >= self.v0
    }
}

/// The splatted grain layer merged with the box and table: one entry per pixel, row-major.
/// The grains-only buffers are kept so that a region can be re-splatted on its own
/// ([`splat_region`]) with exactly the result of a whole splat.
#[derive(Debug, Clone, Default)]
pub(crate) struct GrainLayer {
    /// Z-depth of the surface seen (the nearest grain, or the box and table), metres
    /// ([`EMPTY_DEPTH_M`] where nothing is).
    pub depth_m: Vec<f32>,
    /// RGBA8 little-endian: the sand surface's world normal `x, y` as `n * 0.5 + 0.5` (`z >= 0`
    /// is implied: the camera sees only surfaces facing up), cavity `0..1`, albedo `/ 2` (at
    /// least 1/255: alpha 0 means the pixel is not sand).
    pub packed: Vec<u32>,
    /// Z-depth of the nearest grain alone, metres.
    grain_depth_m: Vec<f32>,
    /// The nearest grain alone: its attribute word (0: no grain; the layout is at
    /// [`surface::LOOSE_BIT`]).
    grain_attr: Vec<u32>,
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
    surface: SurfaceScratch,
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
    /// Texture cells across a grain radius.
    pub texture_cells_per_radius: f32,
    /// Loose sand's crumb cells across a grain radius.
    pub crumb_cells_per_radius: f32,
    /// How the surface is reconstructed from the splat.
    pub surface: SurfaceParams,
}

impl SurfaceParams {
    /// The surface pass's parameters for grains of physical radius `radius_m` drawn
    /// `radius_scale` times larger, smoothed over boxes of half-width `radius_radii` drawn
    /// radii (at the floor's depth).
    pub fn new(
        cam: &SplatCamera,
        camera_height_m: f32,
        radius_m: f32,
        radius_scale: f32,
        radius_radii: f32,
        texture_contrast: f32,
        loose: LooseLook,
    ) -> SurfaceParams {
        let r = radius_m * radius_scale;
        let r_px = cam.fx * r / camera_height_m.max(1e-3);
        SurfaceParams {
            radius_px: ((radius_radii * r_px).round() as usize).clamp(1, surface::MAX_RADIUS_PX),
            camera_height_m,
            grain_radius_m: r,
            texture_contrast,
            loose,
        }
    }
}

/// Mixed into a grain's texture seed for its crumb texture (so the two are independent).
const CRUMB_SEED: u32 = 0x6372_756d;

/// A hash of a grain's albedo bits and a texture cell to `-1..1` (SplitMix64 finaliser).
fn texture_noise(seed: u32, iu: i32, iv: i32) -> f32 {
    let mut z = u64::from(seed) << 32 ^ (u64::from(iu as u32) << 16) ^ u64::from(iv as u32);
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^= z >> 31;
    (z >> 40) as f32 / (1u64 << 23) as f32 - 1.0
}

/// The pixel box `[u0, u1, v0, v1]` (inclusive) that a grain of drawn radius `r` centred at
/// `c` (world) can cover, `None` when it is behind the camera or off the image. The splat
/// rasterises exactly this box.
pub(crate) fn grain_pixel_box(cam: &SplatCamera, c: [f32; 3], r: f32) -> Option<[u16; 4]> {
    let m = cam.to_camera(c);
    // Also refuses a NaN depth.
    if m[2].partial_cmp(&(r * 1.01)) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    pixel_box(cam, m, r)
}

fn pixel_box(cam: &SplatCamera, m: [f32; 3], r: f32) -> Option<[u16; 4]> {
    let (w, h) = (cam.width, cam.height);
    let (ulo, uhi) = tangent_extent(m[0], m[2], r);
    let (vlo, vhi) = tangent_extent(m[1], m[2], r);
    let u0 = (cam.fx * ulo + cam.cx).ceil().max(0.0);
    let u1 = (cam.fx * uhi + cam.cx).floor().min(w as f32 - 1.0);
    let v0 = (cam.fy * vlo + cam.cy).ceil().max(0.0);
    let v1 = (cam.fy * vhi + cam.cy).floor().min(h as f32 - 1.0);
    // NaN fails both comparisons: no box.
    if !(u1 >= u0 && v1 >= v0) {
        return None;
    }
    Some([u0 as u16, u1 as u16, v0 as u16, v1 as u16])
}

/// What a [`splat`] re-renders: the pixels whose grains may have changed, and the larger
/// rectangle whose surface and merge with the background are recomputed (it must hold the
/// first grown by [`surface::surface_reach_px`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SplatRegion {
    /// Re-splatted pixels.
    pub grains: PixelRect,
    /// Re-merged pixels.
    pub merged: PixelRect,
}

/// Splats `grains` into `out`, in front of `background_depth_m` (the rasterised box and
/// table, row-major; ignored unless it has one entry per pixel): the whole layer (`region`
/// `None`, or a layer not yet sized for this camera), or only `region`, every other pixel of
/// `out` keeping its value. On a layer last produced by this function for the same camera
/// and background, a region gives bit for bit the layer of a whole splat, provided every
/// pixel whose grains changed lies in `region.grains`. Burial culling looks at the whole
/// pile: with culling on, only a whole splat is exact.
pub(crate) fn splat(
    cam: &SplatCamera,
    grains: &GrainsView<'_>,
    params: SplatParams,
    background_depth_m: &[f32],
    out: &mut GrainLayer,
    scratch: &mut SplatScratch,
    region: Option<SplatRegion>,
) {
    let (w, h) = (cam.width, cam.height);
    let full = PixelRect::full(w, h);
    let region = match region {
        Some(r) if out.depth_m.len() == w * h => r,
        _ => {
            for (buf, fill) in [
                (&mut out.depth_m, EMPTY_DEPTH_M),
                (&mut out.grain_depth_m, EMPTY_DEPTH_M),
            ] {
                buf.clear();
                buf.resize(w * h, fill);
            }
            for buf in [&mut out.packed, &mut out.grain_attr] {
                buf.clear();
                buf.resize(w * h, 0);
            }
            SplatRegion {
                grains: full,
                merged: full,
            }
        }
    };
    let SplatRegion {
        grains: region,
        merged,
    } = region;
    // 0. Forget the grains of the region.
    for v in region.v0..region.v1 {
        let row = v * w;
        out.grain_depth_m[row + region.u0..row + region.u1].fill(EMPTY_DEPTH_M);
        out.grain_attr[row + region.u0..row + region.u1].fill(0);
    }
    out.drawn = splat_grains(cam, grains, &params, out, scratch, region);
    reconstruct(
        cam,
        &params.surface,
        background_depth_m,
        out,
        merged,
        &mut scratch.surface,
    );
}

/// Steps 1-4 of [`splat`]: the grains that reach `region` into the grains-only buffers.
/// Returns how many grains were drawn after culling.
fn splat_grains(
    cam: &SplatCamera,
    grains: &GrainsView<'_>,
    params: &SplatParams,
    out: &mut GrainLayer,
    scratch: &mut SplatScratch,
    region: PixelRect,
) -> usize {
    let cull_depth_radii = params.cull_depth_radii;
    let (w, h) = (cam.width, cam.height);
    let r_phys = grains.radius_m;
    // The drawn radius; culling works with the physical one.
    let r = r_phys * params.radius_scale;
    let n = grains.centers_m.len();
    if n == 0 || r.is_nan() || r <= 0.0 {
        return 0;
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

    // 2. Camera-frame centres and pixel boxes of the kept grains that reach the region,
    //    nearest first (a stable sort from index order: the same relative order for any
    //    region), so later (deeper) grains mostly fail the depth test before the square root.
    scratch.cam_centers.clear();
    scratch.order.clear();
    scratch.bbox.clear();
    scratch.bbox.resize(n, [0; 4]);
    let mut drawn = 0;
    for (k, c) in grains.centers_m.iter().enumerate() {
        let m = cam.to_camera(*c);
        scratch.cam_centers.push(m);
        if m[2] > r * 1.01 && visible(c) {
            drawn += 1;
            if let Some(bb) = pixel_box(cam, m, r).filter(|bb| region.intersects_bbox(bb)) {
                scratch.bbox[k] = bb;
                scratch.order.push(k as u32);
            }
        }
    }
    let cc = &scratch.cam_centers;
    scratch
        .order
        .sort_by(|a, b| cc[*a as usize][2].total_cmp(&cc[*b as usize][2]));

    // 3. Bin the grains' pixel boxes (clipped to the region) into bands of rows.
    let n_bands = h.div_ceil(BAND_ROWS);
    scratch.bands.resize_with(n_bands, Vec::new);
    for b in &mut scratch.bands {
        b.clear();
    }
    for &k in &scratch.order {
        let bb = &mut scratch.bbox[k as usize];
        bb[0] = bb[0].max(region.u0 as u16);
        bb[1] = bb[1].min((region.u1 - 1) as u16);
        bb[2] = bb[2].max(region.v0 as u16);
        bb[3] = bb[3].min((region.v1 - 1) as u16);
        for band in (bb[2] as usize / BAND_ROWS)..=(bb[3] as usize / BAND_ROWS) {
            scratch.bands[band].push(k);
        }
    }

    // 4. Per band, in parallel: exact ray-sphere hits, nearest wins. Grains are visited in
    //    the same order in every run, so the layer is deterministic.
    let r2 = r * r;
    let inv_r = 1.0 / r;
    let cells = params.texture_cells_per_radius;
    let crumb_cells = params.crumb_cells_per_radius;
    let bands = &scratch.bands;
    let bbox = &scratch.bbox;
    let (b0, b1) = (region.v0 / BAND_ROWS, region.v1.div_ceil(BAND_ROWS));
    out.grain_depth_m[b0 * BAND_ROWS * w..(b1 * BAND_ROWS * w).min(w * h)]
        .par_chunks_mut(BAND_ROWS * w)
        .zip(
            out.grain_attr[b0 * BAND_ROWS * w..(b1 * BAND_ROWS * w).min(w * h)]
                .par_chunks_mut(BAND_ROWS * w),
        )
        .enumerate()
        .for_each(|(i, (depth, packed))| {
            let band = b0 + i;
            let row0 = band * BAND_ROWS;
            let rows = depth.len() / w;
            for &k in &bands[band] {
                let k = k as usize;
                let m = cc[k];
                let mm = m[0] * m[0] + m[1] * m[1] + m[2] * m[2] - r2;
                let nearest = m[2] - r;
                let [u0, u1, v0, v1] = bbox[k].map(usize::from);
                let seed = grains.albedo[k].to_bits();
                let albedo8 = (grains.albedo[k] * 127.5).clamp(1.0, 255.0) as u32;
                let loose_bit = if grains.loose.get(k).copied().unwrap_or(false) {
                    surface::LOOSE_BIT
                } else {
                    0
                };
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
                        // Where on the grain the ray lands (camera frame, in grain radii):
                        // the texture cell, fixed to the grain (its rotations are locked).
                        let cell = |x: f32| ((x * inv_r + 1.0) * cells).floor() as i32;
                        let tex = texture_noise(seed, cell(t * a - m[0]), cell(t * b - m[1]));
                        let tex8 = ((tex * 0.5 + 0.5) * 255.0 + 0.5) as u32;
                        // Loose sand's crumbs: a coarser texture, in the top byte.
                        let crumb8 = if loose_bit != 0 {
                            let cell = |x: f32| ((x * inv_r + 1.0) * crumb_cells).floor() as i32;
                            let c = texture_noise(
                                seed ^ CRUMB_SEED,
                                cell(t * a - m[0]),
                                cell(t * b - m[1]),
                            );
                            (((c * 0.5 + 0.5) * 255.0 + 0.5) as u32).min(255) << 24
                        } else {
                            0
                        };
                        // 0 marks "no grain here": a black grain keeps 1.
                        packed[px] = albedo8 | (tex8.min(255) << 8) | loose_bit | crumb8;
                    }
                }
            }
        });
    drawn
}

/// The surface of `rect` from the grains-only buffers, written into the layer.
fn reconstruct(
    cam: &SplatCamera,
    surface: &SurfaceParams,
    background_depth_m: &[f32],
    out: &mut GrainLayer,
    rect: PixelRect,
    scratch: &mut SurfaceScratch,
) {
    surface::reconstruct(
        cam,
        surface,
        surface::GrainBuffers {
            depth_m: &out.grain_depth_m,
            attr: &out.grain_attr,
            background_depth_m,
        },
        rect,
        surface::SurfaceOut {
            depth_m: &mut out.depth_m,
            packed: &mut out.packed,
        },
        scratch,
    );
}
