//! HSV segmentation of the sand and of the blue tool tip (OpenCV `cvtColor` to HSV,
//! `inRange`, morphological opening/closing).

use image::{GrayImage, RgbImage};
use opencv::core::{self, Mat, Scalar};
use opencv::imgproc;
use opencv::prelude::*;

use crate::cv::{self, Kernel};
use crate::error::Result;
use crate::params::{HsvRange, SegmentationParams};

/// The 8-bit HSV image (OpenCV convention, `H` in `0..=180`) of an RGB image.
fn hsv(img: &RgbImage) -> Result<Mat> {
    let src = cv::rgb_mat("segmentation", img)?;
    let mut out = Mat::default();
    imgproc::cvt_color(&src, &mut out, imgproc::COLOR_RGB2HSV, 0)?;
    Ok(out)
}

fn in_range(hsv: &Mat, r: &HsvRange) -> Result<Mat> {
    let lo = Scalar::new(r.h_min.into(), r.s_min.into(), r.v_min.into(), 0.0);
    let hi = Scalar::new(r.h_max.into(), r.s_max.into(), r.v_max.into(), 0.0);
    let mut out = Mat::default();
    core::in_range(hsv, &lo, &hi, &mut out)?;
    Ok(out)
}

/// Sand and tool masks of one image (255 = in, 0 = out), as OpenCV `Mat`s.
pub(crate) struct Masks {
    pub sand: Mat,
    pub tool: Mat,
    /// The floor box (`segmentation.floor`), raw.
    pub floor: Mat,
}

/// Both masks from one HSV conversion.
pub(crate) fn masks(img: &RgbImage, p: &SegmentationParams) -> Result<Masks> {
    let hsv = hsv(img)?;
    let sand_raw = in_range(&hsv, &p.sand)?;
    // Opening drops crumbs on the floor and specks of bright floor; closing then fills the dark
    // cracks of the sand's texture.
    let sand_open = cv::morph(
        &sand_raw,
        imgproc::MORPH_OPEN,
        Kernel::Ellipse,
        p.sand_kernel_px,
    )?;
    let sand = cv::morph(
        &sand_open,
        imgproc::MORPH_CLOSE,
        Kernel::Ellipse,
        p.sand_kernel_px,
    )?;
    let tool_raw = in_range(&hsv, &p.tool)?;
    let tool = cv::morph(
        &tool_raw,
        imgproc::MORPH_OPEN,
        Kernel::Ellipse,
        p.tool_kernel_px,
    )?;
    let floor = in_range(&hsv, &p.floor)?;
    Ok(Masks { sand, tool, floor })
}

/// What the tool covers: the connected regions of "neither sand nor floor" (opened by
/// `open_px`, so that the sand/floor rim drops out) that touch the tool tip, with the tip,
/// grown by `grow_px`. That is the tip, its shaft and the arm behind it, but not a shaded patch
/// of sand elsewhere that also falls out of both colour boxes.
pub(crate) fn tool_cover(masks: &Masks, open_px: u32, grow_px: u32) -> Result<Mat> {
    let mut either = Mat::default();
    core::bitwise_or_def(&masks.sand, &masks.floor, &mut either)?;
    let mut neither = Mat::default();
    core::bitwise_not_def(&either, &mut neither)?;
    let opened = cv::morph(&neither, imgproc::MORPH_OPEN, Kernel::Rect, open_px)?;
    let mut candidates = Mat::default();
    core::bitwise_or_def(&opened, &masks.tool, &mut candidates)?;
    let mut labels = Mat::default();
    let n = imgproc::connected_components(&candidates, &mut labels, 8, core::CV_32S)?;
    let n = usize::try_from(n).unwrap_or(0);
    let label = labels.data_typed::<i32>()?;
    let tool = masks.tool.data_bytes()?;
    let mut touches = vec![false; n.max(1)];
    for (l, t) in label.iter().zip(tool) {
        if *t > 0
            && let Some(slot) = usize::try_from(*l).ok().and_then(|i| touches.get_mut(i))
        {
            *slot = true;
        }
    }
    // Label 0 is the background.
    if let Some(bg) = touches.first_mut() {
        *bg = false;
    }
    let mut cover = Mat::new_rows_cols_with_default(
        labels.rows(),
        labels.cols(),
        core::CV_8UC1,
        Scalar::all(0.0),
    )?;
    for (out, l) in cover.data_bytes_mut()?.iter_mut().zip(label) {
        if usize::try_from(*l)
            .ok()
            .and_then(|i| touches.get(i).copied())
            == Some(true)
        {
            *out = 255;
        }
    }
    cv::morph(&cover, imgproc::MORPH_DILATE, Kernel::Rect, grow_px)
}

/// The tool mask alone (for tool tracking at camera rate, without the sand's morphology).
pub(crate) fn tool_only(img: &RgbImage, p: &SegmentationParams) -> Result<Mat> {
    let hsv = hsv(img)?;
    let tool_raw = in_range(&hsv, &p.tool)?;
    cv::morph(
        &tool_raw,
        imgproc::MORPH_OPEN,
        Kernel::Ellipse,
        p.tool_kernel_px,
    )
}

/// The sand mask of an RGB image: 255 where the pixel is sand (low saturation, bright), 0
/// elsewhere, after an opening and a closing with a `sand_kernel_px` ellipse.
pub fn sand_mask(img: &RgbImage, params: &SegmentationParams) -> Result<GrayImage> {
    cv::to_gray_image(&masks(img, params)?.sand)
}

/// The tool-tip mask of an RGB image: 255 where the pixel is saturated blue, after an opening.
pub fn tool_mask(img: &RgbImage, params: &SegmentationParams) -> Result<GrayImage> {
    cv::to_gray_image(&tool_only(img, params)?)
}

/// Fraction of the non-zero pixels of a mask, in `[0, 1]` (0 for an empty mask).
pub fn mask_fraction(mask: &GrayImage) -> f64 {
    let n = mask.as_raw().len();
    if n == 0 {
        return 0.0;
    }
    mask.as_raw().iter().filter(|&&b| b != 0).count() as f64 / n as f64
}

/// What covers the sand in an image with the tool in view: pixels that are neither sand
/// (`sand`, the frame's mask) nor floor, opened by a square of `open_px` (the anti-aliased
/// rim between sand and floor is neither, but only a pixel or two wide) and grown by a square
/// of `grow_px`.
pub(crate) fn cover_mask(
    img: &RgbImage,
    sand: &GrayImage,
    p: &SegmentationParams,
    open_px: u32,
    grow_px: u32,
) -> Result<GrayImage> {
    let hsv = hsv(img)?;
    let floor = in_range(&hsv, &p.floor)?;
    let sand = cv::gray_mat("sand mask", sand)?;
    let mut either = Mat::default();
    core::bitwise_or_def(&sand, &floor, &mut either)?;
    let mut neither = Mat::default();
    core::bitwise_not_def(&either, &mut neither)?;
    let opened = cv::morph(&neither, imgproc::MORPH_OPEN, Kernel::Rect, open_px)?;
    let grown = cv::morph(&opened, imgproc::MORPH_DILATE, Kernel::Rect, grow_px)?;
    cv::to_gray_image(&grown)
}
