//! The robot's workspace in the image: the pixels it can reach (the hatched area of the
//! paper's Fig. 7). Features and actions are restricted to it.

use std::sync::{Arc, Mutex};

use image::{GrayImage, Luma};
use serde::{Deserialize, Serialize};

use crate::error::{ControllerError, Result};

/// A polygon of reachable pixels, `[u, v]` vertices in image pixels; empty means the whole
/// image. A point is inside when the even-odd rule says so or it lies on an edge, so the
/// rectangle `[[150, 0], [640, 0], [640, 480], [150, 480]]` holds columns 150..=639 of a
/// 640 x 480 image and every row.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Workspace {
    polygon_px: Vec<[f64; 2]>,
}

impl Workspace {
    /// The whole image.
    pub fn whole_image() -> Self {
        Self::default()
    }

    /// A polygon (as in a scene's `workspace_px`). Empty means the whole image; otherwise it
    /// needs at least 3 finite vertices.
    pub fn polygon(polygon_px: Vec<[f64; 2]>) -> Result<Self> {
        if !polygon_px.is_empty()
            && (polygon_px.len() < 3 || polygon_px.iter().flatten().any(|c| !c.is_finite()))
        {
            return Err(ControllerError::InvalidParam {
                name: "workspace_px",
                reason: format!(
                    "need at least 3 finite vertices or none, got {:?}",
                    polygon_px
                ),
            });
        }
        Ok(Self { polygon_px })
    }

    /// The vertices, px (empty: whole image).
    pub fn vertices_px(&self) -> &[[f64; 2]] {
        &self.polygon_px
    }

    /// Whether this is the whole image.
    pub fn is_whole_image(&self) -> bool {
        self.polygon_px.is_empty()
    }

    /// Whether the point `[u, v]` (px) is reachable.
    pub fn contains(&self, p_px: [f64; 2]) -> bool {
        let poly = &self.polygon_px;
        if poly.is_empty() {
            return true;
        }
        let [x, y] = p_px;
        let mut inside = false;
        let mut j = poly.len() - 1;
        for i in 0..poly.len() {
            let [xi, yi] = poly[i];
            let [xj, yj] = poly[j];
            if on_segment(p_px, poly[j], poly[i]) {
                return true;
            }
            if (yi > y) != (yj > y) && x < (xj - xi) * (y - yi) / (yj - yi) + xi {
                inside = !inside;
            }
            j = i;
        }
        inside
    }

    /// A `width_px x height_px` mask: 255 where [`contains`](Self::contains) holds, 0 elsewhere.
    pub fn mask(&self, width_px: u32, height_px: u32) -> GrayImage {
        if self.is_whole_image() {
            return GrayImage::from_pixel(width_px, height_px, Luma([255]));
        }
        let (lo, hi) = self.polygon_px.iter().fold(
            ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
            |(lo, hi), p| {
                (
                    [lo[0].min(p[0]), lo[1].min(p[1])],
                    [hi[0].max(p[0]), hi[1].max(p[1])],
                )
            },
        );
        let clamp = |x: f64, n: u32| x.clamp(0.0, n as f64) as u32;
        let (u0, u1) = (
            clamp(lo[0].floor(), width_px),
            clamp(hi[0].ceil() + 1.0, width_px),
        );
        let (v0, v1) = (
            clamp(lo[1].floor(), height_px),
            clamp(hi[1].ceil() + 1.0, height_px),
        );
        let mut mask = GrayImage::new(width_px, height_px);
        for v in v0..v1 {
            for u in u0..u1 {
                if self.contains([u as f64, v as f64]) {
                    mask.put_pixel(u, v, Luma([255]));
                }
            }
        }
        mask
    }
}

fn on_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> bool {
    let cross = (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]);
    let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
    cross.abs() <= 1e-9 * len.max(1.0)
        && p[0] >= a[0].min(b[0]) - 1e-9
        && p[0] <= a[0].max(b[0]) + 1e-9
        && p[1] >= a[1].min(b[1]) - 1e-9
        && p[1] <= a[1].max(b[1]) + 1e-9
}

/// A workspace with its mask cached for the last image size asked.
#[derive(Debug, Default)]
pub(crate) struct WorkspaceCache {
    workspace: Workspace,
    mask: Mutex<Option<(u32, u32, Arc<GrayImage>)>>,
}

impl WorkspaceCache {
    pub(crate) fn new(workspace: Workspace) -> Self {
        Self {
            workspace,
            mask: Mutex::new(None),
        }
    }

    pub(crate) fn workspace(&self) -> &Workspace {
        &self.workspace
    }

    /// The mask for this size, `None` when the workspace is the whole image.
    pub(crate) fn mask(&self, width_px: u32, height_px: u32) -> Option<Arc<GrayImage>> {
        if self.workspace.is_whole_image() {
            return None;
        }
        // A poisoned lock only means another thread panicked mid-update; recompute.
        let mut guard = match self.mask.lock() {
            Ok(g) => g,
            Err(poisoned) => poisoned.into_inner(),
        };
        if let Some((_, _, m)) = guard
            .as_ref()
            .filter(|(w, h, _)| (*w, *h) == (width_px, height_px))
        {
            return Some(Arc::clone(m));
        }
        let m = Arc::new(self.workspace.mask(width_px, height_px));
        *guard = Some((width_px, height_px, Arc::clone(&m)));
        Some(m)
    }
}

impl Clone for WorkspaceCache {
    fn clone(&self) -> Self {
        Self::new(self.workspace.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rectangle_includes_its_edges() {
        let w = Workspace::polygon(vec![
            [150.0, 0.0],
            [640.0, 0.0],
            [640.0, 480.0],
            [150.0, 480.0],
        ])
        .expect("valid");
        assert!(w.contains([150.0, 0.0]));
        assert!(w.contains([639.0, 479.0]));
        assert!(w.contains([300.0, 200.0]));
        assert!(!w.contains([149.0, 200.0]));
        let m = w.mask(640, 480);
        let inside = m.pixels().filter(|p| p.0[0] == 255).count();
        assert_eq!(inside, 490 * 480);
    }

    #[test]
    fn triangle() {
        let w = Workspace::polygon(vec![[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]]).expect("valid");
        assert!(w.contains([2.0, 2.0]));
        assert!(w.contains([5.0, 5.0]));
        assert!(!w.contains([6.0, 6.0]));
    }

    #[test]
    fn rejects_degenerate() {
        assert!(Workspace::polygon(vec![[0.0, 0.0], [1.0, 1.0]]).is_err());
        assert!(Workspace::polygon(vec![]).is_ok());
    }
}
