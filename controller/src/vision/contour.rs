//! The push-controlled feature `x^P` (paper eq. 3): `N` pixels sampled along the sand's outer
//! contour inside a ROI.
//!
//! What "the outer contour" is, here:
//! 1. The sand mask (HSV segmentation of the whole image, then opening and closing) is cut to
//!    the ROI, and OpenCV `findContours` (Suzuki-Abe border following, `RETR_EXTERNAL`,
//!    `CHAIN_APPROX_NONE`) gives the outer borders of its blobs; holes are ignored.
//! 2. The blob of largest area is the sand. Where it touches the ROI's edge (or the image's),
//!    border following also walks along that edge: those points are not the sand/floor
//!    boundary and are dropped (`contour.border_margin_px`), as are points outside the
//!    workspace. What is left is one or more runs of boundary pixels, in border-following
//!    order. If the largest blob keeps no point, the next largest that does is used.
//!
//! Sampling (uniform along the contour): the runs are joined in border-following order
//! (starting after a dropped point, so no run is cut in two) and parametrised by arc length
//! (steps of 1 or √2 px within a run; a jump between runs adds no length). Sample `i` of `N`
//! is the boundary pixel nearest to arc length `i L / (N - 1)`: both ends of the boundary are
//! samples, and every sample is a boundary pixel. With no arc length (isolated pixels), the
//! samples are spread uniformly by index instead. A blob wholly inside the ROI has a closed
//! boundary with no ends; its samples are `L / N` apart around the loop.
//!
//! Ordering: the samples are sorted by `v`, then `u` (as the authors' code orders them, and as
//! the human triplets are stored), so the order does not depend on where border following
//! started. The sand in the paper's set-up lies on the left and its contour runs along `v`.
//! Where order matters (distances, interpolation) contours are paired first
//! ([`super::match_contours`], [`super::pair_contours`]).

use image::GrayImage;
use opencv::core::{self, Mat, Point, Vector};
use opencv::imgproc;
use opencv::prelude::*;
use serde::{Deserialize, Serialize};

use crate::cv;
use crate::error::{ControllerError, Result};
use crate::vision::roi::Roi;
use crate::vision::workspace::Workspace;

/// A contour sampled to `N` points: `x^P = [u_1 v_1 ... u_N v_N]` of eq. 3.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Contour {
    /// The samples `[u, v]`, px.
    pub points_px: Vec<[f64; 2]>,
}

impl Contour {
    /// A contour from its samples, px.
    pub fn new(points_px: Vec<[f64; 2]>) -> Self {
        Self { points_px }
    }

    /// Number of samples `N`.
    pub fn len(&self) -> usize {
        self.points_px.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.points_px.is_empty()
    }

    /// The 2N scalars `[u_1, v_1, ..., u_N, v_N]` (the network's input layout, Sect. 5.4.3).
    pub fn to_flat(&self) -> Vec<f64> {
        self.points_px.iter().flatten().copied().collect()
    }

    /// Centroid `[u, v]` of the samples, px (`None` when empty). The average strategy
    /// pushes between centroids (eq. 15).
    pub fn centroid_px(&self) -> Option<[f64; 2]> {
        if self.points_px.is_empty() {
            return None;
        }
        let n = self.points_px.len() as f64;
        let s = self
            .points_px
            .iter()
            .fold([0.0, 0.0], |a, p| [a[0] + p[0], a[1] + p[1]]);
        Some([s[0] / n, s[1] / n])
    }

    /// Sorts the samples by `v`, then `u` (the module's canonical order).
    pub fn sort_by_v(&mut self) {
        self.points_px
            .sort_by(|a, b| a[1].total_cmp(&b[1]).then(a[0].total_cmp(&b[0])));
    }

    pub(crate) fn check(&self, what: &'static str) -> Result<()> {
        if self.points_px.is_empty() || self.points_px.iter().flatten().any(|c| !c.is_finite()) {
            return Err(ControllerError::BadContour { what });
        }
        Ok(())
    }
}

/// The sand/floor boundary inside a ROI: runs of boundary pixels in border-following order.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Boundary {
    /// Runs of 8-connected boundary pixels `[u, v]`, px, in image coordinates.
    pub runs_px: Vec<Vec<[i32; 2]>>,
    /// Whether the boundary is one closed loop (a blob that touches neither the ROI's edge nor
    /// the workspace's): then it has no ends, and samples are spread over the whole loop.
    pub closed: bool,
}

impl Boundary {
    /// Every boundary pixel, run after run.
    pub fn points_px(&self) -> impl Iterator<Item = [i32; 2]> + '_ {
        self.runs_px.iter().flatten().copied()
    }

    /// Number of boundary pixels.
    pub fn len(&self) -> usize {
        self.runs_px.iter().map(Vec::len).sum()
    }

    /// Whether there is no boundary pixel.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Total arc length, px (jumps between runs excluded).
    pub fn length_px(&self) -> f64 {
        self.runs_px.iter().map(|r| run_length(r)).sum()
    }

    /// `n` samples, uniform along the arc length, sorted by `v` (see the module doc). An open
    /// boundary has a sample at each end; a closed one has `n` samples `L / n` apart.
    pub fn sample(&self, n: usize) -> Contour {
        let pts: Vec<[i32; 2]> = self.points_px().collect();
        if pts.is_empty() || n == 0 {
            return Contour::default();
        }
        if self.closed && pts.len() > 1 {
            return self.sample_closed(&pts, n);
        }
        // Cumulative arc length at each point; no length across a jump between runs.
        let mut cum = Vec::with_capacity(pts.len());
        let mut s = 0.0;
        for run in &self.runs_px {
            for (i, p) in run.iter().enumerate() {
                if i > 0 {
                    s += step(run[i - 1], *p);
                }
                cum.push(s);
            }
        }
        let total = s;
        let mut out = Vec::with_capacity(n);
        for i in 0..n {
            let frac = if n == 1 {
                0.5
            } else {
                i as f64 / (n - 1) as f64
            };
            let idx = if total > 0.0 {
                let target = frac * total;
                // First point at or past the target, or the previous one if nearer.
                let j = cum.partition_point(|&c| c < target).min(pts.len() - 1);
                if j > 0 && (target - cum[j - 1]) < (cum[j] - target) {
                    j - 1
                } else {
                    j
                }
            } else {
                ((frac * (pts.len() - 1) as f64).round() as usize).min(pts.len() - 1)
            };
            let [u, v] = pts[idx];
            out.push([f64::from(u), f64::from(v)]);
        }
        let mut c = Contour::new(out);
        c.sort_by_v();
        c
    }
}

impl Boundary {
    fn sample_closed(&self, pts: &[[i32; 2]], n: usize) -> Contour {
        let mut cum = Vec::with_capacity(pts.len());
        let mut s = 0.0;
        for (i, p) in pts.iter().enumerate() {
            if i > 0 {
                s += step(pts[i - 1], *p);
            }
            cum.push(s);
        }
        let total = s + step(pts[pts.len() - 1], pts[0]);
        let out = (0..n)
            .map(|i| {
                let target = i as f64 * total / n as f64;
                let j = cum.partition_point(|&c| c < target).min(pts.len() - 1);
                let j = if j > 0 && (target - cum[j - 1]) < (cum[j] - target) {
                    j - 1
                } else {
                    j
                };
                [f64::from(pts[j][0]), f64::from(pts[j][1])]
            })
            .collect();
        let mut c = Contour::new(out);
        c.sort_by_v();
        c
    }
}

fn step(a: [i32; 2], b: [i32; 2]) -> f64 {
    let du = f64::from(b[0] - a[0]);
    let dv = f64::from(b[1] - a[1]);
    (du * du + dv * dv).sqrt()
}

fn run_length(run: &[[i32; 2]]) -> f64 {
    run.windows(2).map(|w| step(w[0], w[1])).sum()
}

/// The sand/floor boundary of `sand_mask` inside `roi` (see the module doc).
pub fn boundary(
    sand_mask: &GrayImage,
    roi: Roi,
    workspace: &Workspace,
    border_margin_px: u32,
) -> Result<Boundary> {
    let (w, h) = (sand_mask.width(), sand_mask.height());
    let mat = cv::gray_mat("sand mask", sand_mask)?;
    roi.check_inside(w, h)?;
    boundary_in_mat(&mat, roi, workspace, border_margin_px, None)
}

/// [`boundary`] without the points where `hidden` (same size as the mask) is non-zero: where
/// something (the tool) covers the sand, the edge of the sand mask is the edge of the cover,
/// not a sand/floor boundary.
pub fn boundary_unhidden(
    sand_mask: &GrayImage,
    hidden: &GrayImage,
    roi: Roi,
    workspace: &Workspace,
    border_margin_px: u32,
) -> Result<Boundary> {
    let (w, h) = (sand_mask.width(), sand_mask.height());
    if hidden.dimensions() != (w, h) {
        return Err(ControllerError::SizeMismatch {
            what: "hidden mask",
            current_px: [w, h],
            desired_px: [hidden.width(), hidden.height()],
        });
    }
    let mat = cv::gray_mat("sand mask", sand_mask)?;
    roi.check_inside(w, h)?;
    boundary_in_mat(&mat, roi, workspace, border_margin_px, Some(hidden))
}

pub(crate) fn boundary_in_mat(
    sand_mask: &(impl MatTraitConst + core::ToInputArray),
    roi: Roi,
    workspace: &Workspace,
    border_margin_px: u32,
    hidden: Option<&GrayImage>,
) -> Result<Boundary> {
    let crop = Mat::roi(sand_mask, roi.rect())?;
    if core::count_non_zero(&crop)? == 0 {
        return Err(ControllerError::NoSand {
            what: "push feature",
        });
    }
    let mut contours: Vector<Vector<Point>> = Vector::new();
    imgproc::find_contours(
        &crop,
        &mut contours,
        imgproc::RETR_EXTERNAL,
        imgproc::CHAIN_APPROX_NONE,
        Point::new(0, 0),
    )?;
    // Largest blob first (ties: longer contour first, then first found).
    let mut order: Vec<(f64, usize, usize)> = Vec::with_capacity(contours.len());
    for (i, c) in contours.iter().enumerate() {
        order.push((imgproc::contour_area_def(&c)?, c.len(), i));
    }
    order.sort_by(|a, b| b.0.total_cmp(&a.0).then(b.1.cmp(&a.1)).then(a.2.cmp(&b.2)));

    let m = i64::from(border_margin_px);
    let (rw, rh) = (i64::from(roi.width_px), i64::from(roi.height_px));
    let (u0, v0) = (i64::from(roi.u_px), i64::from(roi.v_px));
    let keep = |p: &Point| {
        let (x, y) = (i64::from(p.x), i64::from(p.y));
        let inner = x >= m && y >= m && x < rw - m && y < rh - m;
        let (gu, gv) = (x + u0, y + v0);
        let covered = hidden.is_some_and(|h| {
            u32::try_from(gu)
                .ok()
                .zip(u32::try_from(gv).ok())
                .and_then(|(u, v)| h.get_pixel_checked(u, v))
                .is_some_and(|p| p[0] > 0)
        });
        inner && !covered && workspace.contains([gu as f64, gv as f64])
    };
    for &(_, _, i) in &order {
        let chain: Vec<Point> = contours.get(i)?.to_vec();
        let kept: Vec<bool> = chain.iter().map(keep).collect();
        if !kept.iter().any(|&k| k) {
            continue;
        }
        // Start right after a dropped point, so that no run wraps around the chain's start.
        let start = kept.iter().position(|&k| !k).map_or(0, |j| j + 1);
        let mut runs: Vec<Vec<[i32; 2]>> = Vec::new();
        let mut current: Vec<[i32; 2]> = Vec::new();
        for k in 0..chain.len() {
            let j = (start + k) % chain.len();
            if kept[j] {
                let p = chain[j];
                current.push([p.x + roi.u_px as i32, p.y + roi.v_px as i32]);
            } else if !current.is_empty() {
                runs.push(std::mem::take(&mut current));
            }
        }
        if !current.is_empty() {
            runs.push(current);
        }
        return Ok(Boundary {
            runs_px: runs,
            closed: kept.iter().all(|&k| k),
        });
    }
    Err(ControllerError::NoBoundary {
        what: "push feature",
        roi_px: roi.to_array(),
    })
}

#[cfg(test)]
// Samples are pixel coordinates: exact comparison is the point.
#[allow(clippy::float_cmp)]
mod tests {
    use super::*;

    #[test]
    fn sampling_hits_both_ends_and_is_uniform() {
        let run: Vec<[i32; 2]> = (0..=90).map(|v| [5, v]).collect();
        let b = Boundary {
            runs_px: vec![run],
            closed: false,
        };
        let c = b.sample(10);
        let vs: Vec<f64> = c.points_px.iter().map(|p| p[1]).collect();
        assert_eq!(
            vs,
            vec![0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 90.0]
        );
    }

    #[test]
    fn jumps_between_runs_add_no_length() {
        let a: Vec<[i32; 2]> = (0..=45).map(|v| [0, v]).collect();
        let b: Vec<[i32; 2]> = (0..=45).map(|v| [100, v + 200]).collect();
        let bd = Boundary {
            runs_px: vec![a, b],
            closed: false,
        };
        assert!((bd.length_px() - 90.0).abs() < 1e-12);
        let c = bd.sample(3);
        assert_eq!(c.points_px[0], [0.0, 0.0]);
        assert_eq!(c.points_px[2], [100.0, 245.0]);
    }
}
