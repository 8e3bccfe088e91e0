//! Regions of interest: identification from `|I_k - I*|`, clipping to the height of a human
//! push, and the seeded random choice among the clipped ROIs (paper Sect. 5.4.2, steps 1-3).

use image::GrayImage;
use opencv::core::{self, Mat, Rect};
use opencv::imgproc;
use opencv::prelude::*;
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::cv::{self, Kernel};
use crate::error::{ControllerError, Result};
use crate::params::RoiParams;

/// An axis-aligned rectangle of pixels: columns `u_px..u_px + width_px`, rows
/// `v_px..v_px + height_px`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Roi {
    /// Left column, px.
    pub u_px: u32,
    /// Top row, px.
    pub v_px: u32,
    /// Width, px.
    pub width_px: u32,
    /// Height, px.
    pub height_px: u32,
}

impl Roi {
    /// A ROI from its left column, top row, width and height, px.
    pub fn new(u_px: u32, v_px: u32, width_px: u32, height_px: u32) -> Self {
        Self {
            u_px,
            v_px,
            width_px,
            height_px,
        }
    }

    /// The whole `width_px x height_px` image.
    pub fn whole(width_px: u32, height_px: u32) -> Self {
        Self::new(0, 0, width_px, height_px)
    }

    /// `[u, v, w, h]`, px (the CLI's `roi_px`).
    pub fn to_array(&self) -> [u32; 4] {
        [self.u_px, self.v_px, self.width_px, self.height_px]
    }

    /// Whether the pixel `(u, v)` lies inside.
    pub fn contains(&self, u_px: u32, v_px: u32) -> bool {
        u_px >= self.u_px
            && v_px >= self.v_px
            && u_px - self.u_px < self.width_px
            && v_px - self.v_px < self.height_px
    }

    /// `Ok` when the ROI is non-empty and lies inside a `width_px x height_px` image.
    pub fn check_inside(&self, width_px: u32, height_px: u32) -> Result<()> {
        let fits = |start: u32, len: u32, n: u32| {
            len > 0 && start.checked_add(len).is_some_and(|end| end <= n)
        };
        if fits(self.u_px, self.width_px, width_px) && fits(self.v_px, self.height_px, height_px) {
            Ok(())
        } else {
            Err(ControllerError::RoiOutsideImage {
                roi_px: self.to_array(),
                width_px,
                height_px,
            })
        }
    }

    /// This ROI grown by `by_px` on every side, clipped to a `width_px x height_px` image.
    pub fn padded(&self, by_px: u32, width_px: u32, height_px: u32) -> Roi {
        let u0 = self.u_px.saturating_sub(by_px).min(width_px);
        let v0 = self.v_px.saturating_sub(by_px).min(height_px);
        let u1 = self
            .u_px
            .saturating_add(self.width_px)
            .saturating_add(by_px)
            .min(width_px);
        let v1 = self
            .v_px
            .saturating_add(self.height_px)
            .saturating_add(by_px)
            .min(height_px);
        Roi::new(u0, v0, u1.saturating_sub(u0), v1.saturating_sub(v0))
    }

    pub(crate) fn rect(&self) -> Rect {
        let i = |x: u32| i32::try_from(x).unwrap_or(i32::MAX);
        Rect::new(
            i(self.u_px),
            i(self.v_px),
            i(self.width_px),
            i(self.height_px),
        )
    }
}

/// ROI clipping (Sect. 5.4.2 step 2): every ROI of the same width as `roi` and of height
/// `height_px` (`μ(Δv)`) inside it, from top to bottom in steps of `step_px` (the last one
/// always ends at the bottom of `roi`). A ROI not taller than `height_px` is returned unclipped.
pub fn clipped_rois(roi: Roi, height_px: u32, step_px: u32) -> Vec<Roi> {
    if roi.height_px <= height_px || height_px == 0 {
        return vec![roi];
    }
    let step = step_px.max(1);
    let last = roi.height_px - height_px;
    let mut out: Vec<Roi> = (0..=last)
        .step_by(step as usize)
        .map(|dv| Roi::new(roi.u_px, roi.v_px + dv, roi.width_px, height_px))
        .collect();
    if !last.is_multiple_of(step) {
        out.push(Roi::new(roi.u_px, roi.v_px + last, roi.width_px, height_px));
    }
    out
}

/// ROI random selection (Sect. 5.4.2 step 3): one of the clipped ROIs of `roi`, chosen
/// uniformly with the caller's seeded generator. "The randomization strategy also has the
/// benefit of getting the algorithm out of local minima."
pub fn choose_clipped_roi<R: Rng + ?Sized>(
    roi: Roi,
    height_px: u32,
    step_px: u32,
    rng: &mut R,
) -> Roi {
    let all = clipped_rois(roi, height_px, step_px);
    let i = rng.random_range(0..all.len());
    all[i]
}

/// ROI identification (Sect. 5.4.2 step 1, as Sect. 5.4.1 step 5): the bounding box of the
/// largest blob of changed pixels between two aligned grey images.
///
/// A pixel has changed when `|I_k - I*| > diff_threshold`; pixels in the `exclude` rectangles
/// (the tool) or outside `keep` (workspace) never count. The changed mask is opened (texture
/// speckle) and closed (one pushed region in one blob) with square kernels. `None` when no blob
/// reaches `min_area_px`.
pub(crate) fn identify(
    current_grey: &(impl MatTraitConst + core::ToInputArray),
    desired_grey: &(impl MatTraitConst + core::ToInputArray),
    exclude: &[Roi],
    keep: Option<&GrayImage>,
    p: &RoiParams,
) -> Result<Option<Roi>> {
    let mut diff = Mat::default();
    core::absdiff(current_grey, desired_grey, &mut diff)?;
    let mut changed = Mat::default();
    imgproc::threshold(
        &diff,
        &mut changed,
        f64::from(p.diff_threshold),
        255.0,
        imgproc::THRESH_BINARY,
    )?;
    for r in exclude {
        let mut area = Mat::roi_mut(&mut changed, r.rect())?;
        area.set_to_def(&core::Scalar::all(0.0))?;
    }
    if let Some(k) = keep {
        let k = cv::gray_mat("workspace mask", k)?;
        let mut tmp = Mat::default();
        core::bitwise_and_def(&changed, &k, &mut tmp)?;
        changed = tmp;
    }
    let opened = cv::morph(
        &changed,
        imgproc::MORPH_OPEN,
        Kernel::Rect,
        p.open_kernel_px,
    )?;
    let closed = cv::morph(
        &opened,
        imgproc::MORPH_CLOSE,
        Kernel::Rect,
        p.close_kernel_px,
    )?;
    let Some(blob) = cv::largest_blob(&closed)? else {
        return Ok(None);
    };
    if u32::try_from(blob.area_px).unwrap_or(0) < p.min_area_px.max(1) {
        return Ok(None);
    }
    let to_u32 = |x: i32| u32::try_from(x).unwrap_or(0);
    Ok(Some(Roi::new(
        to_u32(blob.u_px),
        to_u32(blob.v_px),
        to_u32(blob.width_px),
        to_u32(blob.height_px),
    )))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn clipping_keeps_width_and_covers_the_roi() {
        let roi = Roi::new(10, 20, 50, 130);
        let all = clipped_rois(roi, 100, 1);
        assert_eq!(all.len(), 31);
        assert!(
            all.iter()
                .all(|r| r.width_px == 50 && r.height_px == 100 && r.u_px == 10)
        );
        assert_eq!(all[0].v_px, 20);
        assert_eq!(all[30].v_px, 50);
        let coarse = clipped_rois(roi, 100, 7);
        assert_eq!(coarse.last().map(|r| r.v_px), Some(50));
    }

    #[test]
    fn small_roi_is_not_clipped() {
        let roi = Roi::new(0, 0, 40, 80);
        assert_eq!(clipped_rois(roi, 100, 1), vec![roi]);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        assert_eq!(choose_clipped_roi(roi, 100, 1, &mut rng), roi);
    }

    #[test]
    fn choice_is_seeded() {
        let roi = Roi::new(0, 0, 40, 400);
        let pick = |seed| {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            (0..5)
                .map(|_| choose_clipped_roi(roi, 100, 1, &mut rng))
                .collect::<Vec<_>>()
        };
        assert_eq!(pick(3), pick(3));
        assert_ne!(pick(3), pick(4));
    }

    #[test]
    fn inside_checks() {
        assert!(Roi::new(0, 0, 640, 480).check_inside(640, 480).is_ok());
        assert!(Roi::new(1, 0, 640, 480).check_inside(640, 480).is_err());
        assert!(Roi::new(0, 0, 0, 10).check_inside(640, 480).is_err());
        assert!(Roi::new(u32::MAX, 0, 2, 10).check_inside(640, 480).is_err());
    }
}
