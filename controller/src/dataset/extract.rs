//! The paper's triplet extraction (Sect. 5.4.1, steps 2-6) on an image sequence: tool
//! detection per image; positions smoothed with weights `[1 2 1]`; velocity; breakpoints where
//! the tool stops (< 1 px/image) or turns back (consecutive velocities with a negative dot
//! product); one set per clear motion; per set the ROI of `|I_in - I_fin|`; the contour
//! (`N` samples) of each image inside it; every pair `m < n` whose tool moved more than `τ_u`
//! and whose contour changed more than `τ_x` (after matching) is a triplet
//! `(x^P_m, x^P_n, [u_m, v_m, u_n, v_n])`.
//!
//! The images are read twice through a [`FrameSource`] (tool detection first, then the sets'
//! images), so a recording of thousands of frames is never held in memory at once.

use std::path::{Path, PathBuf};

use image::RgbImage;
use serde::Serialize;

use crate::dataset::triplets::Triplets;
use crate::error::{ControllerError, Result};
use crate::policy::distance_px;
use crate::vision::{Vision, match_contours};

/// Images in order, read on demand.
pub trait FrameSource {
    /// How many images.
    fn len(&self) -> usize;
    /// Whether there are none.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Image `i`.
    fn image(&self, i: usize) -> Result<RgbImage>;
}

/// Images held in memory.
impl FrameSource for [RgbImage] {
    fn len(&self) -> usize {
        <[RgbImage]>::len(self)
    }
    fn image(&self, i: usize) -> Result<RgbImage> {
        self.get(i).cloned().ok_or_else(|| ControllerError::Io {
            path: "frames in memory".into(),
            message: format!("no image {i}"),
        })
    }
}

/// A folder of PNG frames, in file-name order (e.g. `000000.png`, `000001.png`, ...).
#[derive(Debug, Clone)]
pub struct FolderFrames {
    files: Vec<PathBuf>,
}

/// Most frames a folder may hold (about 15 minutes at 30 Hz; bounds the tool track's memory).
pub const MAX_FRAMES: usize = 30 * 60 * 15;

impl FolderFrames {
    /// The `.png` files of `dir`, sorted by name.
    pub fn open(dir: &Path) -> Result<Self> {
        let io = |e: std::io::Error| ControllerError::Io {
            path: dir.display().to_string(),
            message: e.to_string(),
        };
        let mut files = Vec::new();
        for entry in std::fs::read_dir(dir).map_err(io)? {
            let path = entry.map_err(io)?.path();
            if path.extension().and_then(|e| e.to_str()) == Some("png") {
                files.push(path);
            }
            if files.len() > MAX_FRAMES {
                return Err(ControllerError::Io {
                    path: dir.display().to_string(),
                    message: format!("more than {MAX_FRAMES} frames"),
                });
            }
        }
        files.sort();
        Ok(Self { files })
    }

    /// The files.
    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }
}

impl FrameSource for FolderFrames {
    fn len(&self) -> usize {
        self.files.len()
    }
    fn image(&self, i: usize) -> Result<RgbImage> {
        let path = self.files.get(i).ok_or_else(|| ControllerError::Io {
            path: "frame folder".into(),
            message: format!("no frame {i}"),
        })?;
        image::open(path)
            .map(|im| im.to_rgb8())
            .map_err(|e| ControllerError::Io {
                path: path.display().to_string(),
                message: e.to_string(),
            })
    }
}

/// The tool in one image of the sequence.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TrackPoint {
    /// The image's index in the sequence.
    pub frame: usize,
    /// The blue blob's centroid, px.
    pub raw_px: [f64; 2],
    /// Smoothed with `[1 2 1] / 4` over the neighbouring detections, px.
    pub smoothed_px: [f64; 2],
    /// The smoothed position's change since the previous detection, px per image.
    pub velocity_px: [f64; 2],
}

/// One set: a clear tool motion between breakpoints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MotionSet {
    /// The images' indices in the sequence.
    pub frames: Vec<usize>,
    /// The ROI of `|I_in - I_fin|` (`u, v, w, h`, px); `None` when nothing changed.
    pub roi_px: Option<[u32; 4]>,
    /// Images whose contour was found inside the ROI.
    pub contours: usize,
    /// Triplets the set gave.
    pub triplets: usize,
}

/// What an extraction found.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Extraction {
    /// The triplets, in the dataset format's order (each contour sorted by `v`).
    pub triplets: Triplets,
    /// The tool track (detected images only).
    pub track: Vec<TrackPoint>,
    /// The sets.
    pub sets: Vec<MotionSet>,
    /// Images in the sequence.
    pub frames: usize,
}

/// Step 3: `[1 2 1] / 4` smoothing (the ends repeat themselves) and differentiation.
pub fn smooth_track(points: &[(usize, [f64; 2])]) -> Vec<TrackPoint> {
    let n = points.len();
    let mut out: Vec<TrackPoint> = Vec::with_capacity(n);
    for i in 0..n {
        let prev = points[i.saturating_sub(1)].1;
        let next = points[(i + 1).min(n - 1)].1;
        let p = points[i].1;
        let s = [
            (prev[0] + 2.0 * p[0] + next[0]) / 4.0,
            (prev[1] + 2.0 * p[1] + next[1]) / 4.0,
        ];
        out.push(TrackPoint {
            frame: points[i].0,
            raw_px: p,
            smoothed_px: s,
            velocity_px: [0.0, 0.0],
        });
    }
    for i in 1..n {
        let (a, b) = (out[i - 1].smoothed_px, out[i].smoothed_px);
        out[i].velocity_px = [b[0] - a[0], b[1] - a[1]];
    }
    if n > 1 {
        out[0].velocity_px = out[1].velocity_px;
    }
    out
}

/// Step 4: the sets of a smoothed track, as index ranges into it. A stopped image (speed
/// below `stopped_px`) ends the set and is dropped; a turn (negative dot product with the
/// previous velocity) or a missing detection (a gap in the frame numbers) starts a new set.
/// Sets of fewer than two images are dropped.
pub fn motion_sets(track: &[TrackPoint], stopped_px: f64) -> Vec<Vec<usize>> {
    let mut sets = Vec::new();
    let mut current: Vec<usize> = Vec::new();
    let mut flush = |current: &mut Vec<usize>| {
        if current.len() >= 2 {
            sets.push(std::mem::take(current));
        } else {
            current.clear();
        }
    };
    for (i, t) in track.iter().enumerate() {
        let v = t.velocity_px;
        if v[0].hypot(v[1]) < stopped_px {
            flush(&mut current);
            continue;
        }
        if let Some(&last) = current.last() {
            let prev: &TrackPoint = &track[last];
            let w = prev.velocity_px;
            let gap = t.frame != prev.frame + 1;
            if gap || v[0] * w[0] + v[1] * w[1] < 0.0 {
                flush(&mut current);
            }
        }
        current.push(i);
    }
    flush(&mut current);
    sets
}

/// Runs the extraction on a sequence with the vision pipeline's parameters (`N`, `τ_u`, `τ_x`,
/// the stop speed, segmentation and ROI). Images where the tool or the contour is not found
/// are dropped, as in the paper. `labelled` keeps only the images labelled "pushing" (the
/// paper's step 1 works on those; `None` keeps all): a dropped image breaks the sequence
/// like a missed detection.
pub fn extract<S: FrameSource + ?Sized>(
    vision: &Vision,
    source: &S,
    labelled: Option<&dyn Fn(usize) -> bool>,
) -> Result<Extraction> {
    let p = &vision.params().push;
    // Step 2: tool positions.
    let mut detections = Vec::new();
    for i in 0..source.len() {
        if labelled.is_some_and(|keep| !keep(i)) {
            continue;
        }
        let image = source.image(i)?;
        if let Some(c) = vision.detect_tool(&image)?.centroid_px() {
            detections.push((i, c));
        }
    }
    let track = smooth_track(&detections);
    let mut out = Extraction {
        track: track.clone(),
        frames: source.len(),
        ..Extraction::default()
    };
    for set in motion_sets(&track, p.stopped_speed_px_per_image) {
        let frames: Vec<usize> = set.iter().map(|&i| track[i].frame).collect();
        let first = vision.frame(&source.image(frames[0])?)?;
        let last = vision.frame(&source.image(frames[frames.len() - 1])?)?;
        let roi = vision.identify_motion_roi(&first, &last)?;
        let mut report = MotionSet {
            frames: frames.clone(),
            roi_px: roi.map(|r| r.to_array()),
            contours: 0,
            triplets: 0,
        };
        if let Some(roi) = roi {
            // Step 5: the contour of every image of the set inside the ROI.
            let mut samples = Vec::new();
            for &i in &set {
                let image = source.image(track[i].frame)?;
                let frame = vision.frame(&image)?;
                match vision.push_feature_uncovered(&image, &frame, roi) {
                    Ok(c) if c.len() == vision.params().contour.samples => {
                        samples.push((track[i].smoothed_px, c));
                    }
                    Ok(_)
                    | Err(ControllerError::NoBoundary { .. } | ControllerError::NoSand { .. }) => {}
                    Err(e) => return Err(e),
                }
            }
            report.contours = samples.len();
            // Step 6: every pair with enough tool motion and contour change.
            for m in 0..samples.len() {
                for n in m + 1..samples.len() {
                    let (tm, xm) = &samples[m];
                    let (tn, xn) = &samples[n];
                    if distance_px(*tm, *tn) <= p.tool_motion_threshold_px {
                        continue;
                    }
                    let matched = match_contours(xm, xn)?;
                    let change = xm
                        .points_px
                        .iter()
                        .zip(&matched.points_px)
                        .map(|(a, b)| (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2))
                        .sum::<f64>()
                        .sqrt();
                    if change <= p.contour_change_threshold_px {
                        continue;
                    }
                    out.triplets.pairs.push((xm.clone(), xn.clone()));
                    out.triplets.actions.push([tm[0], tm[1], tn[0], tn[1]]);
                    report.triplets += 1;
                }
            }
        }
        out.sets.push(report);
    }
    Ok(out)
}

#[cfg(test)]
// Exact sums of small binary fractions: exact comparison is the point.
#[allow(clippy::float_cmp)]
mod tests {
    use super::*;

    fn track(points: &[[f64; 2]]) -> Vec<TrackPoint> {
        let p: Vec<(usize, [f64; 2])> = points.iter().copied().enumerate().collect();
        smooth_track(&p)
    }

    #[test]
    fn smoothing_uses_weights_1_2_1() {
        let t = track(&[[0.0, 0.0], [4.0, 0.0], [8.0, 4.0]]);
        assert_eq!(t[1].smoothed_px, [4.0, 1.0]);
        assert_eq!(t[0].smoothed_px, [1.0, 0.0]);
        assert_eq!(
            t[2].velocity_px,
            [t[2].smoothed_px[0] - 4.0, t[2].smoothed_px[1] - 1.0]
        );
    }

    #[test]
    fn sets_break_at_stops_and_turns() {
        // Out 10 images at 3 px/image, hold 4 images, back 10 images.
        let mut pts = Vec::new();
        for i in 0..10 {
            pts.push([100.0 + 3.0 * i as f64, 50.0]);
        }
        for _ in 0..4 {
            pts.push([127.0, 50.0]);
        }
        for i in 0..10 {
            pts.push([127.0 - 3.0 * i as f64, 50.0]);
        }
        let t = track(&pts);
        let sets = motion_sets(&t, 1.0);
        assert_eq!(sets.len(), 2, "{sets:?}");
        // Every image of a set moves the same way.
        for s in &sets {
            let sign = t[s[0]].velocity_px[0].signum();
            assert!(s.iter().all(|&i| t[i].velocity_px[0].signum() == sign));
        }
        // A turn without a stop also breaks.
        let zigzag: Vec<[f64; 2]> = (0..12)
            .map(|i| {
                [
                    if (i / 4) % 2 == 0 {
                        4.0 * (i % 4) as f64
                    } else {
                        12.0 - 4.0 * (i % 4) as f64
                    },
                    0.0,
                ]
            })
            .collect();
        assert!(motion_sets(&track(&zigzag), 1.0).len() >= 2);
        // A gap in the detections breaks too.
        let mut gap: Vec<(usize, [f64; 2])> = (0..6).map(|i| (i, [3.0 * i as f64, 0.0])).collect();
        gap.extend((8..14).map(|i| (i, [3.0 * i as f64, 0.0])));
        assert_eq!(motion_sets(&smooth_track(&gap), 1.0).len(), 2);
    }
}
