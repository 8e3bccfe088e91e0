//! The two actions of the paper (eqs. 7-8) and their restriction to the workspace.

use serde::{Deserialize, Serialize};

use crate::error::{ControllerError, Result};
use crate::vision::Workspace;

/// One action `a_k` (eq. 6), in image pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Action {
    /// `p = [u_S v_S u_E v_E]` (eq. 7): push the tool along the floor from `S` to `E`.
    Push {
        /// Start pixel `S = (u_S, v_S)`, px.
        start_px: [f64; 2],
        /// End pixel `E = (u_E, v_E)`, px.
        end_px: [f64; 2],
        /// `(θ_k, θ⋆)`, the tool orientation at `S` and at `E` (the Discussion, Sect. 8.4),
        /// as image angles: `θ = atan2(Δu, Δv)`, the direction `[sin θ, cos θ]` in `(u, v)`.
        /// `None`: the yaw is not controlled (the paper's experiments).
        theta_rad: Option<(f64, f64)>,
    },
    /// `t = [u_T v_T]` (eq. 8): tap straight down at `T`.
    Tap {
        /// Tap pixel `T`, px.
        at_px: [f64; 2],
    },
}

impl Action {
    /// `"push"` or `"tap"`.
    pub fn kind_name(&self) -> &'static str {
        match self {
            Action::Push { .. } => "push",
            Action::Tap { .. } => "tap",
        }
    }

    /// The action's pixels: `[S, E]` for a push, `[T]` for a tap.
    pub fn pixels_px(&self) -> Vec<[f64; 2]> {
        match self {
            Action::Push {
                start_px, end_px, ..
            } => vec![*start_px, *end_px],
            Action::Tap { at_px } => vec![*at_px],
        }
    }

    /// Push length `|E - S|`, px (0 for a tap).
    pub fn length_px(&self) -> f64 {
        match self {
            Action::Push {
                start_px, end_px, ..
            } => distance_px(*start_px, *end_px),
            Action::Tap { .. } => 0.0,
        }
    }

    /// Checks that every pixel and angle is finite.
    pub fn check_finite(&self) -> Result<()> {
        let angles_ok = match self {
            Action::Push {
                theta_rad: Some((a, b)),
                ..
            } => a.is_finite() && b.is_finite(),
            _ => true,
        };
        if angles_ok && self.pixels_px().iter().flatten().all(|c| c.is_finite()) {
            Ok(())
        } else {
            Err(ControllerError::InvalidParam {
                name: "action",
                reason: format!("non-finite pixel or angle in {self:?}"),
            })
        }
    }

    /// The action with each pixel outside the workspace (or the `size_px = [w, h]` image
    /// shrunk by `margin_px` on every side) moved to the nearest reachable pixel
    /// ([`clip_point_px`]), and whether anything moved.
    ///
    /// Actions are clipped rather than refused: the vision already keeps contours and tap
    /// cells inside the workspace, so only a learned push or a contour interpolated across a
    /// concave workspace can leave it, and the nearest reachable push is still a useful one.
    /// A non-finite action is refused (an error).
    pub fn clipped(
        &self,
        workspace: &Workspace,
        size_px: [u32; 2],
        margin_px: f64,
    ) -> Result<(Action, bool)> {
        self.check_finite()?;
        let clip = |p: [f64; 2]| clip_point_px(p, workspace, size_px, margin_px);
        let out = match *self {
            Action::Push {
                start_px,
                end_px,
                theta_rad,
            } => Action::Push {
                start_px: clip(start_px),
                end_px: clip(end_px),
                theta_rad,
            },
            Action::Tap { at_px } => Action::Tap { at_px: clip(at_px) },
        };
        let moved = out
            .pixels_px()
            .iter()
            .zip(self.pixels_px())
            .any(|(a, b)| distance_px(*a, b) > 0.0);
        Ok((out, moved))
    }
}

/// Euclidean distance between two pixels, px.
pub fn distance_px(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// `p` clamped into the `size_px = [w, h]` image shrunk by `margin_px` on every side
/// (`[m, w - 1 - m] x [m, h - 1 - m]`, the margin capped at half the image), then, if the
/// workspace does not contain it, moved to the nearest point of the workspace polygon's edges
/// and clamped into the shrunk image again.
///
/// The margin keeps a servoed tool wholly in view (`servo.image_margin_px`): a target on the
/// image's edge puts part of the tip out of view, the visible part's centroid lags inward, and
/// the servo drives the tip further out until it is lost.
pub fn clip_point_px(
    p: [f64; 2],
    workspace: &Workspace,
    size_px: [u32; 2],
    margin_px: f64,
) -> [f64; 2] {
    let clamp = |p: [f64; 2]| {
        let axis = |x: f64, n: u32| {
            let max = f64::from(n.max(1) - 1);
            let m = if margin_px.is_finite() {
                margin_px.clamp(0.0, max / 2.0)
            } else {
                0.0
            };
            x.clamp(m, max - m)
        };
        [axis(p[0], size_px[0]), axis(p[1], size_px[1])]
    };
    let p = clamp(p);
    if workspace.contains(p) {
        return p;
    }
    let poly = workspace.vertices_px();
    let mut best = p;
    let mut best_d = f64::INFINITY;
    for (i, &a) in poly.iter().enumerate() {
        let b = poly[(i + 1) % poly.len()];
        let q = nearest_on_segment(p, a, b);
        let d = distance_px(p, q);
        if d < best_d {
            best_d = d;
            best = q;
        }
    }
    clamp(best)
}

fn nearest_on_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    let ab = [b[0] - a[0], b[1] - a[1]];
    let len2 = ab[0] * ab[0] + ab[1] * ab[1];
    if len2 <= 0.0 {
        return a;
    }
    let t = (((p[0] - a[0]) * ab[0] + (p[1] - a[1]) * ab[1]) / len2).clamp(0.0, 1.0);
    [a[0] + t * ab[0], a[1] + t * ab[1]]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clipping_moves_outside_points_to_the_polygon() {
        let ws = Workspace::polygon(vec![
            [100.0, 0.0],
            [640.0, 0.0],
            [640.0, 480.0],
            [100.0, 480.0],
        ])
        .expect("valid");
        let q = clip_point_px([50.0, 200.0], &ws, [640, 480], 0.0);
        assert!(distance_px(q, [100.0, 200.0]) < 1e-9);
        assert!(ws.contains(q));
        // The margin keeps targets off the image's edges, also where the workspace reaches them.
        let q = clip_point_px([639.0, 5.0], &ws, [640, 480], 24.0);
        assert!(distance_px(q, [615.0, 24.0]) < 1e-9, "{q:?}");
        let q = clip_point_px([50.0, 470.0], &ws, [640, 480], 24.0);
        assert!(distance_px(q, [100.0, 455.0]) < 1e-9, "{q:?}");
        // A margin wider than half the image is capped there.
        let q = clip_point_px([0.0, 0.0], &Workspace::whole_image(), [11, 11], 100.0);
        assert!(distance_px(q, [5.0, 5.0]) < 1e-9, "{q:?}");
        let a = Action::Tap {
            at_px: [300.0, 200.0],
        };
        let (b, moved) = a.clipped(&ws, [640, 480], 24.0).expect("finite");
        assert!(!moved && b == a);
        let edge = Action::Tap {
            at_px: [630.0, 200.0],
        };
        let (b, moved) = edge.clipped(&ws, [640, 480], 24.0).expect("finite");
        assert!(moved && distance_px(b.pixels_px()[0], [615.0, 200.0]) < 1e-9);
        let nan = Action::Tap {
            at_px: [f64::NAN, 1.0],
        };
        assert!(nan.clipped(&ws, [640, 480], 0.0).is_err());
    }
}
