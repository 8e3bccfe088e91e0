//! Compaction by the tool's face: loose sand that the tip's bottom face comes down on is
//! pressed (the paper: a tap "adjusts the height and compactness of the kinetic sand", and the
//! real tapped square of `ref_tap2.png` is smooth where the loose sand around it is crumbly).
//!
//! A grain is pressed when its centre lies under the tip's bottom face (inside the face's
//! footprint, in the tip's frame) and its top comes within [`PRESS_DEPTH_RADII`] grain radii
//! below the face: the grains the face touches and the layer just under them. A grain of a
//! few millimetres stands for many real ones, and the face compacts the sand it comes down
//! on, not single grains (the grains the face pushes aside uncover the ones beneath, up to a
//! grain's height lower, and those are the top the camera then sees). A push presses nothing
//! as long as it comes down beside the sand, as the paper's pushes do (their start pixel lies
//! outside the contour): its face then runs along the floor, and the sand it moves keeps its
//! look.

use super::SandWorld;

/// How far below the face a grain's top may be and still be pressed, grain radii: a radius
/// (the layer under the grains in contact, half hidden by them) and a little for Rapier's
/// contact gaps. Sand a whole grain lower (holes in loose sand) stays loose.
const PRESS_DEPTH_RADII: f32 = 1.3;

impl SandWorld {
    /// Presses the loose grains under the tip's bottom face; returns how many it pressed.
    pub(super) fn press_under_tool(&mut self) -> usize {
        if self.grains.loose_count() == 0 {
            return 0;
        }
        let r = self.material.grain_radius_m as f32;
        let [hx, hy, _] = self.tool_shape.tip_half_extents_m.map(|h| h as f32);
        let p = self.tool.position_m.map(|x| x as f32);
        let (s, c) = (self.tool.yaw_rad as f32).sin_cos();
        let reach = PRESS_DEPTH_RADII * r;
        self.grains.press_where(|g| {
            let top_gap = p[2] - (g[2] + r);
            if g[2] >= p[2] || top_gap > reach {
                return false;
            }
            let (dx, dy) = (g[0] - p[0], g[1] - p[1]);
            // Into the tip's frame (its yaw about z).
            let (lx, ly) = (c * dx + s * dy, -s * dx + c * dy);
            lx.abs() <= hx && ly.abs() <= hy
        })
    }
}
