//! One image's vision products ([`Frame`]) and the features between a current and a desired
//! frame ([`Vision`]): what one iteration of the shaping loop computes.

use image::{GrayImage, RgbImage};
use opencv::core::Mat;
use opencv::imgproc;
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::cv;
use crate::error::{ControllerError, Result};
use crate::metrics::{self, MutualInformation};
use crate::params::Params;
use crate::vision::contour::{self, Boundary, Contour};
use crate::vision::matching::{self, NearContour};
use crate::vision::roi::{self, Roi};
use crate::vision::segment;
use crate::vision::tap::{self, TapImage, TapTarget};
use crate::vision::tool::{self, ToolDetection};
use crate::vision::workspace::{Workspace, WorkspaceCache};

/// Everything the controller extracts from one image on its own. Compute the desired image's
/// frame once per experiment and the current one once per iteration.
#[derive(Debug, Clone)]
pub struct Frame {
    grey: GrayImage,
    sand_mask: GrayImage,
    tool_mask: GrayImage,
    tool: ToolDetection,
    sand_fraction: f64,
    tap: TapImage,
}

impl Frame {
    /// Width, px.
    pub fn width_px(&self) -> u32 {
        self.grey.width()
    }

    /// Height, px.
    pub fn height_px(&self) -> u32 {
        self.grey.height()
    }

    /// The 8-bit luminance image (OpenCV `RGB2GRAY`) the image error and ROI use.
    pub fn grey(&self) -> &GrayImage {
        &self.grey
    }

    /// The sand mask (255 = sand).
    pub fn sand_mask(&self) -> &GrayImage {
        &self.sand_mask
    }

    /// The tool-tip mask (255 = blue tip).
    pub fn tool_mask(&self) -> &GrayImage {
        &self.tool_mask
    }

    /// Tool detection.
    pub fn tool(&self) -> &ToolDetection {
        &self.tool
    }

    /// Fraction of the image that is sand, in `[0, 1]`.
    pub fn sand_fraction(&self) -> f64 {
        self.sand_fraction
    }

    /// `Ĩ`, the tap-controlled feature.
    pub fn tap_image(&self) -> &TapImage {
        &self.tap
    }

    fn size(&self) -> [u32; 2] {
        [self.width_px(), self.height_px()]
    }
}

/// The local push features of one iteration (Sect. 5.4.2, steps 1-5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PushFeatures {
    /// The ROI where the images differ most (step 1), padded.
    pub roi: Roi,
    /// The clipped ROI chosen at random (steps 2-3), where the contours are taken.
    pub clipped_roi: Roi,
    /// `x^P_k`, the current contour in the clipped ROI (step 4), sorted by `v`.
    pub current: Contour,
    /// `x^P*` matched to `x^P_k`, `x^P⋆`, and `d` (step 5).
    pub near: NearContour,
}

/// The vision pipeline: parameters and workspace, and the features of the paper.
#[derive(Debug, Clone, Default)]
pub struct Vision {
    params: Params,
    workspace: WorkspaceCache,
}

/// Side of the opening that keeps the sand/floor rim out of the cover mask, px.
const COVER_OPEN_PX: u32 = 5;

impl Vision {
    /// A pipeline with these parameters (validated) and workspace.
    pub fn new(params: Params, workspace: Workspace) -> Result<Self> {
        params.validate()?;
        Ok(Self {
            params,
            workspace: WorkspaceCache::new(workspace),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The workspace.
    pub fn workspace(&self) -> &Workspace {
        self.workspace.workspace()
    }

    /// Segments an image, detects the tool and resamples it for tapping.
    pub fn frame(&self, image: &RgbImage) -> Result<Frame> {
        let p = &self.params;
        let rgb = cv::rgb_mat("image", image)?;
        let masks = segment::masks(image, &p.segmentation)?;
        let tool = tool::detect_in_mask(&masks.tool, p.segmentation.min_tool_area_px)?;
        let mut grey_mat = Mat::default();
        imgproc::cvt_color(&rgb, &mut grey_mat, imgproc::COLOR_RGB2GRAY, 0)?;
        let mut tap = tap::resample_mat(&grey_mat, &p.tap)?;
        let cover = segment::tool_cover(&masks, COVER_OPEN_PX, 2 * p.contour.cover_margin_px + 1)?;
        tap::mark_covered(&mut tap, &cover)?;
        tap::mark_sand(&mut tap, &masks.sand)?;
        let sand_pixels = opencv::core::count_non_zero(&masks.sand)?;
        Ok(Frame {
            grey: cv::to_gray_image(&grey_mat)?,
            sand_fraction: f64::from(sand_pixels)
                / (f64::from(image.width()) * f64::from(image.height())),
            sand_mask: cv::to_gray_image(&masks.sand)?,
            tool_mask: cv::to_gray_image(&masks.tool)?,
            tool,
            tap,
        })
    }

    /// Tool detection alone, for tracking the tool at camera rate while an action runs (about
    /// a third of [`frame`](Self::frame)'s cost).
    pub fn detect_tool(&self, image: &RgbImage) -> Result<ToolDetection> {
        let s = &self.params.segmentation;
        tool::detect_in_mask(&segment::tool_only(image, s)?, s.min_tool_area_px)
    }

    /// The sand/floor boundary inside `roi` (module [`contour`](super::contour)).
    pub fn boundary(&self, frame: &Frame, roi: Roi) -> Result<Boundary> {
        roi.check_inside(frame.width_px(), frame.height_px())?;
        contour::boundary(
            &frame.sand_mask,
            roi,
            self.workspace(),
            self.params.contour.border_margin_px,
        )
    }

    /// `x^P` of an image with the tool in view (a recording, Sect. 5.4.1 step 5): the outer
    /// contour inside `roi` without the points along whatever covers the sand (neither sand
    /// nor floor: the tool, its shaft, a hand; grown by `contour.cover_margin_px`), where the
    /// mask's edge is the cover's outline, sampled to `N` points. `frame` is `image`'s.
    pub fn push_feature_uncovered(
        &self,
        image: &RgbImage,
        frame: &Frame,
        roi: Roi,
    ) -> Result<Contour> {
        roi.check_inside(frame.width_px(), frame.height_px())?;
        let p = &self.params;
        let cover = segment::cover_mask(
            image,
            &frame.sand_mask,
            &p.segmentation,
            COVER_OPEN_PX,
            2 * p.contour.cover_margin_px + 1,
        )?;
        Ok(contour::boundary_unhidden(
            &frame.sand_mask,
            &cover,
            roi,
            self.workspace(),
            p.contour.border_margin_px,
        )?
        .sample(p.contour.samples))
    }

    /// `x^P`: the outer contour inside `roi`, sampled to `N` points, sorted by `v`.
    pub fn push_feature(&self, frame: &Frame, roi: Roi) -> Result<Contour> {
        Ok(self
            .boundary(frame, roi)?
            .sample(self.params.contour.samples))
    }

    /// ROI identification (Sect. 5.4.2 step 1): bounding box of the largest blob where
    /// `|I_k - I*|` is large, away from the tool and inside the workspace, padded by
    /// `roi.padding_px`. `None` when nothing changed.
    pub fn identify_roi(&self, current: &Frame, desired: &Frame) -> Result<Option<Roi>> {
        self.roi_of_change(current, desired, true)
    }

    /// The ROI of a motion in a recording (Sect. 5.4.1 step 5): the same blob of
    /// `|I_in - I_fin|`, but the tool is not masked out. Between the first and last image of
    /// a push the tool's own path is where the sand changed, and masking the tool where it
    /// ends would cut the change in two.
    pub fn identify_motion_roi(&self, first: &Frame, last: &Frame) -> Result<Option<Roi>> {
        self.roi_of_change(first, last, false)
    }

    fn roi_of_change(
        &self,
        current: &Frame,
        desired: &Frame,
        exclude_tool: bool,
    ) -> Result<Option<Roi>> {
        check_sizes("ROI identification", current, desired)?;
        let p = &self.params.roi;
        let cg = cv::gray_mat("current", &current.grey)?;
        let dg = cv::gray_mat("desired", &desired.grey)?;
        let (w, h) = (current.width_px(), current.height_px());
        let exclude: Vec<Roi> = [current.tool(), desired.tool()]
            .into_iter()
            .filter(|_| exclude_tool)
            .filter_map(|t| t.blob())
            .map(|b| b.bbox.padded(p.tool_exclusion_px, w, h))
            .filter(|r| r.width_px > 0 && r.height_px > 0)
            .collect();
        let keep = self.workspace.mask(w, h);
        let roi = roi::identify(&cg, &dg, &exclude, keep.as_deref(), p)?;
        Ok(roi.map(|r| r.padded(p.padding_px, w, h)))
    }

    /// Clipped ROI chosen at random (Sect. 5.4.2 steps 2-3) from an identified ROI.
    pub fn choose_clipped_roi<R: Rng + ?Sized>(&self, roi: Roi, rng: &mut R) -> Roi {
        let h = self.params.push.mean_height_px.round().max(1.0) as u32;
        roi::choose_clipped_roi(roi, h, self.params.roi.clip_step_px, rng)
    }

    /// The whole local-shaping pipeline for a push (Sect. 5.4.2): identify the ROI, clip it,
    /// pick one clipped ROI at random, take both contours there, match them and interpolate.
    /// `Ok(None)` when no region has changed (nothing to push).
    pub fn push_features<R: Rng + ?Sized>(
        &self,
        current: &Frame,
        desired: &Frame,
        rng: &mut R,
    ) -> Result<Option<PushFeatures>> {
        let Some(roi) = self.identify_roi(current, desired)? else {
            return Ok(None);
        };
        let clipped_roi = self.choose_clipped_roi(roi, rng);
        let now = self.push_feature(current, clipped_roi)?;
        let goal = self.push_feature(desired, clipped_roi)?;
        let push = &self.params.push;
        let near = matching::near_contour(&now, &goal, push.mean_distance_px, push.matching)?;
        Ok(Some(PushFeatures {
            roi,
            clipped_roi,
            current: now,
            near,
        }))
    }

    /// The tap target (eq. 13): centre of the cell of largest `|Ĩ_k - Ĩ*|` in the workspace.
    pub fn tap_target<R: Rng + ?Sized>(
        &self,
        current: &Frame,
        desired: &Frame,
        rng: &mut R,
    ) -> Result<TapTarget> {
        self.tap_target_skipping(current, desired, &[], rng)
    }

    /// [`tap_target`](Self::tap_target) without the cells `i` where `skip[i]`.
    pub fn tap_target_skipping<R: Rng + ?Sized>(
        &self,
        current: &Frame,
        desired: &Frame,
        skip: &[bool],
        rng: &mut R,
    ) -> Result<TapTarget> {
        check_sizes("tap target", current, desired)?;
        tap::tap_target(
            &current.tap,
            &desired.tap,
            self.workspace(),
            self.params.tap.tie_tolerance,
            skip,
            rng,
        )
    }

    /// The image error `e_k = 1 - NMI(I_k, I*)` with the configured bins and normalisation.
    pub fn image_error(&self, current: &Frame, desired: &Frame) -> Result<f64> {
        Ok(self
            .mutual_information(current, desired)?
            .error(self.params.error.normalization))
    }

    /// The mutual-information terms between the two frames' grey images.
    pub fn mutual_information(
        &self,
        current: &Frame,
        desired: &Frame,
    ) -> Result<MutualInformation> {
        check_sizes("image error", current, desired)?;
        metrics::mutual_information(&current.grey, &desired.grey, self.params.error.bins)
    }
}

fn check_sizes(what: &'static str, current: &Frame, desired: &Frame) -> Result<()> {
    if current.size() != desired.size() {
        return Err(ControllerError::SizeMismatch {
            what,
            current_px: current.size(),
            desired_px: desired.size(),
        });
    }
    Ok(())
}
