//! The visible sand surface, reconstructed from the splatted grains.
//!
//! The grains are coarse stand-ins (a few millimetres) for a sand far finer than a pixel, so
//! the camera must not see them as balls. Per pixel the splat gives the nearest grain's
//! height and albedo; this pass turns that into a surface at about the grain scale:
//!
//! - **coverage** and **height** are smoothed with a tent filter (two box filters, half-width
//!   [`SurfaceParams::radius_px`], about a grain radius), the height as a normalised
//!   convolution (mean height of the grains present), so the surface closes the gaps between
//!   grains and does not droop at its edge;
//! - a pixel is sand where at least half of its neighbourhood is grain, so the sand's edge
//!   follows the smoothed surface (smooth at the grain scale, like the real contours) and a
//!   lone grain row thinner than the filter disappears;
//! - the **normal** comes from the smoothed heights (central differences), so the image shows
//!   relief (piles, walls, footprints) rather than spheres;
//! - the **albedo** is the smoothed albedo of the grains around (soft mottling at the grain
//!   scale, without the discs of single grains) times the sub-grain texture of the grain seen
//!   (from the splat; where the surface bridges a gap, none), so sand that did not move keeps
//!   its look exactly and sand that moved carries it;
//! - a **cavity** term (how far the surface lies above the grain seen) darkens the gaps a
//!   little;
//! - **loose sand** (grains flagged loose in the view) is crumbly: it carries a coarser crumb
//!   texture, some of the boundaries between its grains are dark one-pixel cracks, and it is
//!   a little darker as a whole (the smoothed share of loose grains), so a pressed patch in it
//!   shows smooth, as in the real `ref_tap2.png`.
//!
//! The sums are integers (heights in micrometres), so a pixel's result depends only on the
//! grain buffers within [`surface_reach_px`] and not on which rectangle is recomputed: a
//! region re-render is bit for bit a whole one.

use super::splat::{EMPTY_DEPTH_M, PixelRect, SplatCamera};
use rayon::prelude::*;

/// How the surface is reconstructed, fixed for one renderer and grain radius.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SurfaceParams {
    /// Half-width of each of the two box filters, pixels (the tent reaches twice as far), at
    /// most [`MAX_RADIUS_PX`].
    pub radius_px: usize,
    /// Camera height above the floor, m (height = this minus the z-depth).
    pub camera_height_m: f32,
    /// Drawn grain radius, m (the cavity term's scale).
    pub grain_radius_m: f32,
    /// Amplitude of the grains' sub-grain texture (relative albedo).
    pub texture_contrast: f32,
    /// How loose sand is drawn.
    pub loose: LooseLook,
}

/// How loose sand differs from settled sand in the surface's albedo (the renderer's
/// `Appearance::loose_*`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct LooseLook {
    /// Texture amplitude over the settled sand's.
    pub texture_gain: f32,
    /// Relative albedo lost on an open crack (a boundary between two loose grains).
    pub crack_darkening: f32,
    /// Share of those boundaries that are open cracks, `0..=1`.
    pub open_crack_share: f32,
    /// Relative albedo lost where all the grains around are loose.
    pub darkening: f32,
}

/// The widest box filter, pixels: the 2-D tent's weights sum to `(2 r + 1)^4`, and the albedo
/// bytes' sum (up to 255 times that) must fit the `i32` of the sums; at 24 px it reaches
/// 1.5e9. (The default surface, 2.5 drawn radii, is 13 px on the letters' camera.)
pub(crate) const MAX_RADIUS_PX: usize = 24;
const _: () = assert!((2 * MAX_RADIUS_PX + 1).pow(4) * 255 <= i32::MAX as usize);

/// How far, in pixels, a change of the grain buffers at one pixel can change the surface:
/// the tent filter's reach plus one pixel for the normals' central differences.
pub(crate) fn surface_reach_px(params: &SurfaceParams) -> usize {
    2 * params.radius_px + 1
}

/// Sums over a window: grains present, their heights (um), their albedo bytes. (How many of
/// them are loose is summed apart, only where the window has loose sand, so that frames of
/// settled sand do not carry a fourth sum through the filter.)
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
struct Acc {
    height_um: i64,
    grains: i32,
    albedo: i32,
}

/// What the tent filter sums: integer running sums, exact in any order.
trait Summable: Copy + Default + Send + Sync {
    fn add(&mut self, o: &Self);
    fn sub(&mut self, o: &Self);
}

impl Summable for Acc {
    fn add(&mut self, o: &Acc) {
        self.height_um += o.height_um;
        self.grains += o.grains;
        self.albedo += o.albedo;
    }

    fn sub(&mut self, o: &Acc) {
        self.height_um -= o.height_um;
        self.grains -= o.grains;
        self.albedo -= o.albedo;
    }
}

impl Summable for i32 {
    fn add(&mut self, o: &i32) {
        *self += o;
    }

    fn sub(&mut self, o: &i32) {
        *self -= o;
    }
}

/// Loose sand's crumb texture from a uniform `-1..1` noise value: mean 0, skewed dark
/// (`2/3 - (1 - c)^2 / 2`, in `-4/3..2/3`), because loose kinetic sand is mostly bright
/// crumbs with dark gaps between them (`ref_tap2.png`'s loose sand: V's 5th / 50th / 95th
/// percentiles 145 / 179 / 188 left of the square).
fn crumb_profile(c: f32) -> f32 {
    2.0 / 3.0 - 0.5 * (1.0 - c) * (1.0 - c)
}

/// Whether the pixel `idx` (at `u, v`) of loose sand lies on a crack: where the grain seen
/// changes to another loose grain to the right or below (a boundary between two crumbs) and
/// the pair's hash says this boundary is open. Grains are told apart by their albedo byte,
/// so the cracks move with the grains and stay put when they do not.
fn is_crack(attr: &[u32], idx: usize, [u, v, w, h]: [usize; 4], open_of_256: u64) -> bool {
    let key = |a: u32| a & 0xff;
    let me = attr[idx];
    let open = |other: u32| {
        if other & LOOSE_BIT == 0 || key(other) == key(me) {
            return false;
        }
        let (lo, hi) = if key(other) < key(me) {
            (key(other), key(me))
        } else {
            (key(me), key(other))
        };
        // SplitMix-style mix of the pair: a pseudo-random byte per boundary.
        let mut z = (u64::from(lo) << 32 | u64::from(hi)).wrapping_add(0x9e37_79b9_7f4a_7c15);
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        (z >> 56) < open_of_256
    };
    (u + 1 < w && open(attr[idx + 1])) || (v + 1 < h && open(attr[idx + w]))
}

/// The splat's attribute word of a pixel, from the nearest grain seen (0: no grain): bits
/// 0-7 its albedo byte (`albedo * 127.5`, at least 1), 8-15 its sub-grain texture there
/// (`-1..1` as `0..255`), bit 16 ([`LOOSE_BIT`]) set when it is loose, 24-31 its crumb
/// texture there (loose grains only; `-1..1` as `0..255`).
pub(crate) const LOOSE_BIT: u32 = 1 << 16;

/// How many taps of a 1-D tent (two boxes of half-width `r`, weights `1, 2, ..., 2r + 1,
/// ..., 1`) centred on each of `out.len()` positions, the first at `start`, fall inside
/// `0..len`.
fn tent_inside(start: isize, len: usize, r: usize, out: &mut [i64]) {
    let r = r as isize;
    let n = 2 * r + 1;
    for (k, o) in out.iter_mut().enumerate() {
        let c = start + k as isize;
        let mut s = 0;
        for d in -2 * r..=2 * r {
            let x = c + d;
            if x >= 0 && (x as usize) < len {
                s += n - d.abs();
            }
        }
        *o = s as i64;
    }
}

/// Reusable allocations of the surface pass.
#[derive(Debug, Default)]
pub(crate) struct SurfaceScratch {
    /// After the horizontal tent.
    horizontal: Vec<Acc>,
    /// After the vertical tent.
    sums: Vec<Acc>,
    /// Tent taps inside the image along u and v, per pixel of the height window.
    inside_u: Vec<i64>,
    inside_v: Vec<i64>,
    /// Smoothed height of each pixel of the window grown by 1, m (NaN: not sand).
    height_m: Vec<f32>,
    /// The loose grains' tent sums (as `horizontal` and `sums`), where there is loose sand.
    loose_horizontal: Vec<i32>,
    loose_sums: Vec<i32>,
}

/// The tent (two box filters of half-width `r`) along a line: `out[i]` is the tent-weighted
/// sum of `input[i..=i + 4r]`, with `out.len() == input.len() - 4r`. One pass, the inner
/// box's last `2r + 1` sums in `ring`. Integer running sums: exact in any order.
fn tent_line<T: Summable>(input: &[T], r: usize, ring: &mut Vec<T>, out: &mut [T]) {
    let n = 2 * r + 1;
    ring.clear();
    ring.resize(n, T::default());
    let (mut inner, mut outer) = (T::default(), T::default());
    for (j, x) in input.iter().enumerate() {
        inner.add(x);
        if j >= n {
            inner.sub(&input[j - n]);
        }
        if j + 1 < n {
            continue;
        }
        // `inner` is the box sum starting at `k`.
        let k = j + 1 - n;
        outer.add(&inner);
        if k >= n {
            outer.sub(&ring[k % n]);
        }
        ring[k % n] = inner;
        if k + 1 >= n {
            out[k + 1 - n] = outer;
        }
    }
}

/// The tent down the columns of a row-major `input` of rows `width` long: output row `j` is
/// the tent-weighted sum of input rows `j..=j + 4r`. In parallel over bands of output rows,
/// each starting its running sums afresh (integers: the same result for any banding).
fn tent_columns<T: Summable>(input: &[T], width: usize, r: usize, out: &mut [T]) {
    let n = 2 * r + 1;
    let rows_out = out.len() / width;
    let band_rows = rows_out
        .div_ceil(2 * rayon::current_num_threads().max(1))
        .max(1);
    out.par_chunks_mut(band_rows * width)
        .enumerate()
        .for_each(|(b, band)| {
            let j0 = b * band_rows;
            let rows = band.len() / width;
            let row = |j: usize| &input[j * width..(j + 1) * width];
            let mut inner = vec![T::default(); width];
            let mut outer = vec![T::default(); width];
            let mut ring = vec![T::default(); n * width];
            for j in j0..j0 + rows + 2 * (n - 1) {
                for (a, x) in inner.iter_mut().zip(row(j)) {
                    a.add(x);
                }
                if j >= j0 + n {
                    for (a, x) in inner.iter_mut().zip(row(j - n)) {
                        a.sub(x);
                    }
                }
                if j + 1 < j0 + n {
                    continue;
                }
                let k = j + 1 - n - j0;
                let slot = &mut ring[(k % n) * width..(k % n + 1) * width];
                for ((o, i), old) in outer.iter_mut().zip(&inner).zip(slot.iter_mut()) {
                    o.add(i);
                    if k >= n {
                        o.sub(old);
                    }
                    *old = *i;
                }
                if k + 1 >= n {
                    let o = k + 1 - n;
                    band[o * width..(o + 1) * width].copy_from_slice(&outer);
                }
            }
        });
}

/// The splat's per-pixel buffers (row-major, one entry per pixel).
#[derive(Clone, Copy)]
pub(crate) struct GrainBuffers<'a> {
    /// Z-depth of the nearest grain, m ([`EMPTY_DEPTH_M`] where none).
    pub depth_m: &'a [f32],
    /// The nearest grain's attribute word (layout: [`LOOSE_BIT`]).
    pub attr: &'a [u32],
    /// Z-depth of the box and table (ignored unless one entry per pixel).
    pub background_depth_m: &'a [f32],
}

/// Where the surface is written (row-major, one entry per pixel).
pub(crate) struct SurfaceOut<'a> {
    /// Surface z-depth, or the box and table's where they are nearer or no sand is.
    pub depth_m: &'a mut [f32],
    /// World normal `x, y` as `n * 0.5 + 0.5`, cavity `0..1`, albedo byte; alpha 0 where the
    /// surface is not sand.
    pub packed: &'a mut [u32],
}

/// Where the tent filter runs: a source window of the image (pixels outside the image count
/// for nothing) and the output window it gives, `4 r` smaller each way.
#[derive(Debug, Clone, Copy)]
struct TentWindow {
    /// Image pixel of the source window's first column and row (may lie outside the image).
    origin: [isize; 2],
    /// Source window width and height.
    source: [usize; 2],
    /// Output window width and height.
    out: [usize; 2],
    /// Image width and height.
    image: [usize; 2],
    /// Box half-width, pixels.
    r: usize,
}

impl TentWindow {
    /// The tent of `pixel(image index)` over the window: along the rows into `horizontal`, in
    /// parallel over rows, then down the columns into `sums` (both resized here).
    fn tent<T: Summable>(
        &self,
        horizontal: &mut Vec<T>,
        sums: &mut Vec<T>,
        pixel: impl Fn(usize) -> T + Sync,
    ) {
        let ([u0, v0], [sw, sh], [tw, th], [w, h]) =
            (self.origin, self.source, self.out, self.image);
        horizontal.clear();
        horizontal.resize(sh * tw, T::default());
        horizontal.par_chunks_mut(tw).enumerate().for_each_init(
            || (Vec::new(), Vec::new()),
            |(src, ring), (j, out)| {
                src.clear();
                src.resize(sw, T::default());
                let v = v0 + j as isize;
                if v >= 0 && v < h as isize {
                    for (i, s) in src.iter_mut().enumerate() {
                        let u = u0 + i as isize;
                        if u >= 0 && u < w as isize {
                            *s = pixel(v as usize * w + u as usize);
                        }
                    }
                }
                tent_line(src, self.r, ring, out);
            },
        );
        sums.clear();
        sums.resize(th * tw, T::default());
        tent_columns(horizontal, tw, self.r, sums);
    }
}

/// Reconstructs the surface over `rect` from the splat's buffers, writing every pixel of
/// `rect` of `out`.
pub(crate) fn reconstruct(
    cam: &SplatCamera,
    params: &SurfaceParams,
    grains: GrainBuffers<'_>,
    rect: PixelRect,
    out: SurfaceOut<'_>,
    scratch: &mut SurfaceScratch,
) {
    let GrainBuffers {
        depth_m: grain_depth_m,
        attr: grain_attr,
        background_depth_m,
    } = grains;
    let SurfaceOut {
        depth_m: depth_out,
        packed: packed_out,
    } = out;
    let (w, h) = (cam.width(), cam.height());
    if rect.is_empty() || grain_depth_m.len() != w * h {
        return;
    }
    let r = params.radius_px.max(1);
    let reach = 2 * r;
    // The smoothed height is needed one pixel around `rect` (normals); the sums need the
    // tent's reach around that. Coordinates outside the image count for nothing.
    let (hu0, hv0) = (rect.u0 as isize - 1, rect.v0 as isize - 1);
    let (hw, hh) = (rect.u1 - rect.u0 + 2, rect.v1 - rect.v0 + 2);
    let (su0, sv0) = (hu0 - reach as isize, hv0 - reach as isize);
    let (sw, sh) = (hw + 2 * reach, hh + 2 * reach);
    let cam_h = params.camera_height_m;

    // 1-2. The tent along rows, then down the columns, of what the grains seen contribute.
    let window = TentWindow {
        origin: [su0, sv0],
        source: [sw, sh],
        out: [hw, hh],
        image: [w, h],
        r,
    };
    let (tw, th) = (hw, hh);
    window.tent(&mut scratch.horizontal, &mut scratch.sums, |idx| {
        let d = grain_depth_m[idx];
        if d < EMPTY_DEPTH_M {
            Acc {
                height_um: ((cam_h - d) * 1e6).round() as i64,
                grains: 1,
                albedo: (grain_attr[idx] & 0xff) as i32,
            }
        } else {
            Acc::default()
        }
    });

    // 2b. The same for the loose grains, where the window has any.
    let window_rows = sv0.max(0) as usize..((sv0 + sh as isize).max(0) as usize).min(h);
    let window_cols = su0.max(0) as usize..((su0 + sw as isize).max(0) as usize).min(w);
    let has_loose = window_rows.clone().any(|v| {
        grain_attr[v * w + window_cols.start..v * w + window_cols.end]
            .iter()
            .any(|a| a & LOOSE_BIT != 0)
    });
    scratch.loose_sums.clear();
    if has_loose {
        window.tent(
            &mut scratch.loose_horizontal,
            &mut scratch.loose_sums,
            |idx| {
                let seen = grain_depth_m[idx] < EMPTY_DEPTH_M;
                i32::from(seen && grain_attr[idx] & LOOSE_BIT != 0)
            },
        );
    }

    // 3. Smoothed height where the neighbourhood is at least half grain (of its part inside
    //    the image: the image border is no edge of the sand).
    scratch.inside_u.resize(tw, 0);
    scratch.inside_v.resize(th, 0);
    tent_inside(hu0, w, r, &mut scratch.inside_u);
    tent_inside(hv0, h, r, &mut scratch.inside_v);
    scratch.height_m.clear();
    let (iu, iv) = (&scratch.inside_u, &scratch.inside_v);
    scratch
        .height_m
        .extend(scratch.sums.iter().enumerate().map(|(k, s)| {
            let inside = iu[k % tw] * iv[k / tw];
            let grains = i64::from(s.grains);
            if grains > 0 && 2 * grains >= inside {
                (s.height_um as f64 / grains as f64 * 1e-6) as f32
            } else {
                f32::NAN
            }
        }));

    // 4. Normals, cavity, albedo and the merge with the box and table, per pixel of `rect`.
    let [ax_u, ax_v] = cam.image_axes_world();
    let fx = cam.fx();
    let inv_r = 1.0 / params.grain_radius_m.max(1e-6);
    let heights = &scratch.height_m;
    let sums = &scratch.sums;
    let loose_sums = &scratch.loose_sums;
    let open_of_256 = (params.loose.open_crack_share.clamp(0.0, 1.0) * 256.0).round() as u64;
    let background = (background_depth_m.len() == w * h).then_some(background_depth_m);
    let (u0, u1) = (rect.u0, rect.u1);
    depth_out[rect.v0 * w..rect.v1 * w]
        .par_chunks_mut(w)
        .zip(packed_out[rect.v0 * w..rect.v1 * w].par_chunks_mut(w))
        .enumerate()
        .for_each(|(i, (drow, prow))| {
            let v = rect.v0 + i;
            // Row of this pixel in the height window (which starts one row above `rect`).
            let hr = (i + 1) * tw;
            for u in u0..u1 {
                let idx = v * w + u;
                let hc = hr + (u - u0 + 1);
                let hs = heights[hc];
                let (mut d, mut p) = (EMPTY_DEPTH_M, 0u32);
                if !hs.is_nan() {
                    d = cam_h - hs;
                    let at = |k: usize| {
                        let x = heights[k];
                        if x.is_nan() { hs } else { x }
                    };
                    // Rise per metre along image u and v (a pixel spans d / fx metres).
                    let scale = fx / (2.0 * d);
                    let su = (at(hc + 1) - at(hc - 1)) * scale;
                    let sv = (at(hc + tw) - at(hc - tw)) * scale;
                    let gx = su * ax_u[0] + sv * ax_v[0];
                    let gy = su * ax_u[1] + sv * ax_v[1];
                    let norm = (gx * gx + gy * gy + 1.0).sqrt();
                    let (nx, ny) = (-gx / norm, -gy / norm);
                    let gd = grain_depth_m[idx];
                    // The mean albedo byte of the grains around (s[0] > 0 on sand).
                    let s = sums[hc];
                    let mean_albedo = s.albedo as f32 / s.grains.max(1) as f32;
                    let loose_around = loose_sums.get(hc).copied().unwrap_or(0);
                    let byte = |x: u32| (x & 0xff) as f32 / 127.5 - 1.0;
                    let (cavity, tex, loose, crumb) = if gd < EMPTY_DEPTH_M {
                        let raw_height = cam_h - gd;
                        let attr = grain_attr[idx];
                        let cavity = ((hs - raw_height) * inv_r).clamp(0.0, 1.0);
                        let loose = attr & LOOSE_BIT != 0;
                        let crumb = if loose {
                            crumb_profile(byte(attr >> 24))
                        } else {
                            0.0
                        };
                        (cavity, byte(attr >> 8), loose, crumb)
                    } else {
                        (1.0, 0.0, loose_around > 0, 0.0)
                    };
                    let mut a = mean_albedo * (1.0 + params.texture_contrast * tex);
                    if loose_around > 0 {
                        let lk = &params.loose;
                        let share = loose_around as f32 / s.grains.max(1) as f32;
                        a *= 1.0 - lk.darkening * share;
                        if loose {
                            a *= 1.0 + params.texture_contrast * lk.texture_gain * crumb;
                            if gd < EMPTY_DEPTH_M
                                && is_crack(grain_attr, idx, [u, v, w, h], open_of_256)
                            {
                                a *= 1.0 - lk.crack_darkening;
                            }
                        }
                    }
                    let albedo = (a + 0.5).clamp(1.0, 255.0) as u32;
                    let q = |x: f32| ((x * 0.5 + 0.5) * 255.0 + 0.5).clamp(0.0, 255.0) as u32;
                    let c = (cavity * 255.0 + 0.5) as u32;
                    p = q(nx) | (q(ny) << 8) | (c.min(255) << 16) | (albedo << 24);
                }
                // Where the box or table is nearer than the sand, or there is no sand, the
                // surface is theirs: its depth, and no sand data (alpha 0).
                if let Some(bg) = background
                    && bg[idx] <= d
                {
                    d = bg[idx];
                    p = 0;
                }
                drow[u] = d;
                prow[u] = p;
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;

    fn acc(i: i64) -> Acc {
        Acc {
            height_um: i * i,
            grains: i as i32,
            albedo: 1,
        }
    }

    /// The tent-weighted sum of `x[c - 2r..=c + 2r]`, directly.
    fn tent_direct(x: &[Acc], c: usize, r: usize) -> Acc {
        let mut s = Acc::default();
        for d in 0..=4 * r {
            let wgt = (2 * r + 1) as i64 - (d as i64 - 2 * r as i64).abs();
            let v = x[c - 2 * r + d];
            s.height_um += wgt * v.height_um;
            s.grains += wgt as i32 * v.grains;
            s.albedo += wgt as i32 * v.albedo;
        }
        s
    }

    #[test]
    fn tent_line_and_columns_match_the_direct_sums() {
        let r = 2;
        let input: Vec<Acc> = (0..17).map(|i| acc(i * 7 % 11)).collect();
        let mut out = vec![Acc::default(); 17 - 4 * r];
        tent_line(&input, r, &mut Vec::new(), &mut out);
        for (i, o) in out.iter().enumerate() {
            assert_eq!(*o, tent_direct(&input, i + 2 * r, r), "at {i}");
        }
        // The same line as a column of a 3-wide image, and banded.
        let width = 3;
        let grid: Vec<Acc> = input
            .iter()
            .flat_map(|a| [*a, Acc::default(), *a])
            .collect();
        let mut cols = vec![Acc::default(); (17 - 4 * r) * width];
        tent_columns(&grid, width, r, &mut cols);
        for (i, o) in out.iter().enumerate() {
            assert_eq!(cols[i * width], *o);
            assert_eq!(cols[i * width + 1], Acc::default());
            assert_eq!(cols[i * width + 2], *o);
        }
    }

    #[test]
    fn tent_inside_counts_the_taps_in_the_image() {
        let r = 2;
        let full: i64 = (2 * r as i64 + 1).pow(2);
        let mut out = vec![0; 30];
        tent_inside(-10, 20, r, &mut out);
        // Far outside none; at position 0 the taps at -4..-1 (weights 1, 2, 3, 4) are
        // outside; at 3 only the one at -1 (weight 1); far inside the whole tent.
        assert_eq!(out[0], 0);
        assert_eq!(out[10], full - 10);
        assert_eq!(out[13], full - 1);
        assert_eq!(out[20], full);
    }
}
