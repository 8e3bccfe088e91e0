//! Which part of the cached static layer a change of the sand can alter.
//!
//! During a push only the grains near the tool move, yet every frame used to re-splat all
//! 10k grains and re-light all 640 x 480 pixels. Instead the renderer works out, from the
//! grains that changed since the layer was drawn, a rectangle of each stage's output that
//! can differ, and recomputes just those: the splat of the pixels the changed grains covered
//! or cover now; their surface and background merge (the surface filter's reach further);
//! the relief texels whose taps or shadow march read a re-merged pixel; the lit pixels that read
//! a re-merged pixel or sample a recomputed relief texel. Every other pixel keeps the value a
//! whole re-render would give it, so the result is bit for bit that of a whole re-render
//! (`render_incremental` tests this).
//!
//! The relief bound mirrors `relief.wgsl` (taps and shadow march) on the CPU with the same
//! uniforms; the shadow samples get two pixels of slack for f32 rounding differences.

use super::splat::{PixelRect, SplatCamera, grain_pixel_box};

/// The relief pass's view of the camera and light (the uniforms it reads), for the CPU.
#[derive(Debug, Clone)]
pub(crate) struct ReliefModel {
    /// Camera frame -> world, column-major like the shader's.
    pub cam_to_world: [[f32; 4]; 4],
    /// World -> camera frame.
    pub view: [[f32; 4]; 4],
    /// fx, fy, cx, cy.
    pub intrinsics: [f32; 4],
    /// Unit vector towards the key light (world).
    pub light_dir: [f32; 3],
    /// Camera height above the floor, m (heights are this minus the z-depth).
    pub camera_height_m: f32,
    /// Image size, px.
    pub width: usize,
    /// Image size, px.
    pub height: usize,
    /// Full-resolution pixels per relief texel.
    pub step: usize,
}

/// The rectangles of one incremental update of the static layer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct DirtyRegion {
    /// Pixels re-splatted (the changed grains' old and new pixel boxes).
    pub splat: PixelRect,
    /// Pixels whose surface and merge are recomputed and uploaded.
    pub merged: PixelRect,
    /// Relief texels recomputed (texel coordinates).
    pub relief: PixelRect,
    /// Pixels re-lit.
    pub shade: PixelRect,
}

fn mul(m: &[[f32; 4]; 4], p: [f32; 3]) -> [f32; 3] {
    // Column-major: m[c][r].
    [0, 1, 2].map(|r| m[0][r] * p[0] + m[1][r] * p[1] + m[2][r] * p[2] + m[3][r])
}

/// The per-grain appearance the splat reads besides the centres.
#[derive(Debug, Clone, Copy)]
pub(crate) struct GrainLook<'a> {
    /// Albedo, one per grain.
    pub albedo: &'a [f32],
    /// Loose flags, one per grain (empty: none loose).
    pub loose: &'a [bool],
}

impl GrainLook<'_> {
    fn loose(&self, i: usize) -> bool {
        self.loose.get(i).copied().unwrap_or(false)
    }
}

/// The pixels whose splat can change: the union of the old and new pixel boxes of every
/// grain whose centre, albedo or loose flag changed; and the nearest camera-frame depth of any grain
/// (old or new), for the occlusion reach. `None` when the grain sets cannot be compared
/// (different counts).
pub(crate) fn changed_pixels(
    cam: &SplatCamera,
    old_centers: &[[f32; 3]],
    new_centers: &[[f32; 3]],
    old: GrainLook<'_>,
    new: GrainLook<'_>,
    drawn_radius_m: f32,
) -> Option<(PixelRect, f32)> {
    let n = new_centers.len();
    if old_centers.len() != n
        || old.albedo.len() != n
        || new.albedo.len() != n
        || !(old.loose.is_empty() || old.loose.len() == n)
        || !(new.loose.is_empty() || new.loose.len() == n)
    {
        return None;
    }
    let r = drawn_radius_m;
    let mut rect = PixelRect {
        u0: 0,
        u1: 0,
        v0: 0,
        v1: 0,
    };
    let mut min_z = f32::INFINITY;
    let as_rect = |bb: [u16; 4]| PixelRect {
        u0: usize::from(bb[0]),
        u1: usize::from(bb[1]) + 1,
        v0: usize::from(bb[2]),
        v1: usize::from(bb[3]) + 1,
    };
    for (i, (a, b)) in old_centers.iter().zip(new_centers).enumerate() {
        min_z = min_z.min(cam.to_camera(*b)[2]);
        let same = bytemuck::cast_ref::<_, [u32; 3]>(a) == bytemuck::cast_ref::<_, [u32; 3]>(b)
            && old.albedo[i].to_bits() == new.albedo[i].to_bits()
            && old.loose(i) == new.loose(i);
        if same {
            continue;
        }
        min_z = min_z.min(cam.to_camera(*a)[2]);
        for c in [a, b] {
            if let Some(bb) = grain_pixel_box(cam, *c, r) {
                rect = rect.union(&as_rect(bb));
            }
        }
    }
    Some((rect, min_z - r))
}

impl ReliefModel {
    fn world_at(&self, u: f32, v: f32, d: f32) -> [f32; 3] {
        let [fx, fy, cx, cy] = self.intrinsics;
        let x = (u - cx) / fx * d;
        let y = (v - cy) / fy * d;
        mul(&self.cam_to_world, [x, y, d])
    }

    fn pixel_of(&self, p: [f32; 3]) -> [f32; 2] {
        let [fx, fy, cx, cy] = self.intrinsics;
        let c = mul(&self.view, p);
        [fx * c[0] / c[2] + cx, fy * c[1] / c[2] + cy]
    }

    /// The relief texels that read a pixel of `merged` (texel coordinates), given the new
    /// surface depth (row-major, one per pixel) and the grain radius (m).
    pub fn dirty_texels(&self, depth_m: &[f32], merged: PixelRect, radius_m: f32) -> PixelRect {
        let (w, h, step) = (self.width, self.height, self.step);
        let mut out = PixelRect {
            u0: 0,
            u1: 0,
            v0: 0,
            v1: 0,
        };
        if merged.is_empty() || depth_m.len() != w * h {
            return if merged.is_empty() {
                out
            } else {
                PixelRect::full(w.div_ceil(step), h.div_ceil(step))
            };
        }
        let depth_at = |u: isize, v: isize| {
            let u = u.clamp(0, w as isize - 1) as usize;
            let v = v.clamp(0, h as isize - 1) as usize;
            depth_m[v * w + u]
        };
        let hit = |u0: isize, u1: isize, v0: isize, v1: isize| {
            u1 >= merged.u0 as isize
                && u0 < merged.u1 as isize
                && v1 >= merged.v0 as isize
                && v0 < merged.v1 as isize
        };
        let l = self.light_dir;
        let lxy = (l[0] * l[0] + l[1] * l[1]).sqrt();
        let (l_h, tan_e) = if lxy > 0.0 {
            ([l[0] / lxy, l[1] / lxy], l[2] / lxy)
        } else {
            ([0.0, 0.0], 0.0)
        };
        let fx = self.intrinsics[0];
        let (tw, th) = (w.div_ceil(step), h.div_ceil(step));
        for tv in 0..th {
            for tu in 0..tw {
                let pu = (tu * step + step / 2) as isize;
                let pv = (tv * step + step / 2) as isize;
                let d = depth_at(pu, pv);
                let dirty = if !(d.is_finite() && d < 1e29 && d > 0.0) {
                    // No surface here: the shader's arithmetic is not worth mirroring.
                    true
                } else {
                    let r_px = radius_m * fx / d;
                    let e = (r_px.round() as isize).max(1);
                    let near_px = (3.0 * r_px).max(3.0);
                    let far_px = (7.0 * r_px).max(6.0);
                    let reach = (near_px + e as f32).max(far_px).ceil() as isize + 2;
                    let e_reach = e.max(reach);
                    if hit(pu - e_reach, pu + e_reach, pv - e_reach, pv + e_reach) {
                        true
                    } else {
                        // The envelope height at the texel, as the shader takes it.
                        let height = |du: isize, dv: isize| {
                            self.camera_height_m - depth_at(pu + du, pv + dv)
                        };
                        let hgt = height(0, 0).max(height(e, 0).max(height(0, e)));
                        let mut p = self.world_at(pu as f32, pv as f32, d);
                        p[2] = hgt;
                        let mut any = false;
                        for j in 1..=8 {
                            let dist = radius_m * 1.2 * (j as f32).powf(1.5);
                            let q = [
                                p[0] + l_h[0] * dist,
                                p[1] + l_h[1] * dist,
                                p[2] + dist * tan_e,
                            ];
                            let qpx = self.pixel_of(q);
                            if !(qpx[0].is_finite() && qpx[1].is_finite()) {
                                any = true;
                                break;
                            }
                            if qpx[0] < -2.0
                                || qpx[1] < -2.0
                                || qpx[0] > w as f32 + 1.0
                                || qpx[1] > h as f32 + 1.0
                            {
                                break;
                            }
                            let (qu, qv) = (qpx[0].round() as isize, qpx[1].round() as isize);
                            if hit(qu - 2, qu + 2, qv - 2, qv + 2) {
                                any = true;
                                break;
                            }
                        }
                        any
                    }
                };
                if dirty {
                    out = out.union(&PixelRect {
                        u0: tu,
                        u1: tu + 1,
                        v0: tv,
                        v1: tv + 1,
                    });
                }
            }
        }
        out
    }

    /// The pixels that sample (bilinearly) a texel of `texels`, clipped to the image.
    pub fn pixels_reading(&self, texels: PixelRect) -> PixelRect {
        if texels.is_empty() {
            return texels;
        }
        let s = self.step;
        PixelRect {
            u0: (texels.u0 * s).saturating_sub(s),
            u1: ((texels.u1 + 1) * s).min(self.width),
            v0: (texels.v0 * s).saturating_sub(s),
            v1: ((texels.v1 + 1) * s).min(self.height),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn texel_reach_covers_the_bilinear_taps() {
        let m = ReliefModel {
            cam_to_world: [[0.0; 4]; 4],
            view: [[0.0; 4]; 4],
            intrinsics: [600.0, 600.0, 320.0, 240.0],
            light_dir: [0.0, 0.0, 1.0],
            camera_height_m: 0.4,
            width: 640,
            height: 480,
            step: 8,
        };
        // Pixel u samples texel coordinate (u + 0.5) / 8 - 0.5: texels floor of that and +1.
        let t = PixelRect {
            u0: 10,
            u1: 11,
            v0: 20,
            v1: 21,
        };
        let px = m.pixels_reading(t);
        for u in 0..640usize {
            let x = (u as f32 + 0.5) / 8.0 - 0.5;
            let reads = [x.floor() as isize, x.floor() as isize + 1];
            if reads.contains(&10) {
                assert!(px.u0 <= u && u < px.u1, "pixel {u} reads texel 10");
            }
        }
    }
}
