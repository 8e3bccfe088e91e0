//! Bridges between `image` buffers and OpenCV `Mat`s, and the few OpenCV calls used in
//! several modules. Borrowed `Mat`s view the image's own bytes (no copy).

use image::{GrayImage, RgbImage};
use opencv::boxed_ref::BoxedRef;
use opencv::core::{self, Mat, Vec3b};
use opencv::imgproc;
use opencv::prelude::*;

use crate::error::{ControllerError, Result};

/// Width and height as OpenCV's `i32`, after checking the image is not empty.
pub(crate) fn dims(what: &'static str, width_px: u32, height_px: u32) -> Result<(i32, i32)> {
    if width_px == 0 || height_px == 0 {
        return Err(ControllerError::EmptyImage { what });
    }
    match (i32::try_from(width_px), i32::try_from(height_px)) {
        (Ok(w), Ok(h)) if (w as i64) * (h as i64) * 3 < i32::MAX as i64 => Ok((w, h)),
        _ => Err(ControllerError::ImageTooLarge {
            what,
            width_px,
            height_px,
        }),
    }
}

/// An 8-bit 3-channel `Mat` (RGB order) viewing `img`'s bytes.
pub(crate) fn rgb_mat<'a>(what: &'static str, img: &'a RgbImage) -> Result<BoxedRef<'a, Mat>> {
    let (w, h) = dims(what, img.width(), img.height())?;
    Ok(Mat::new_rows_cols_with_bytes::<Vec3b>(
        h,
        w,
        img.as_raw().as_slice(),
    )?)
}

/// An 8-bit 1-channel `Mat` viewing `img`'s bytes.
pub(crate) fn gray_mat<'a>(what: &'static str, img: &'a GrayImage) -> Result<BoxedRef<'a, Mat>> {
    let (w, h) = dims(what, img.width(), img.height())?;
    Ok(Mat::new_rows_cols_with_bytes::<u8>(
        h,
        w,
        img.as_raw().as_slice(),
    )?)
}

/// Copies an 8-bit 1-channel `Mat` into a `GrayImage`.
pub(crate) fn to_gray_image(m: &impl MatTraitConst) -> Result<GrayImage> {
    let w = u32::try_from(m.cols()).unwrap_or(0);
    let h = u32::try_from(m.rows()).unwrap_or(0);
    let bytes = if m.is_continuous() {
        m.data_bytes()?.to_vec()
    } else {
        m.try_clone()?.data_bytes()?.to_vec()
    };
    GrayImage::from_raw(w, h, bytes).ok_or_else(|| {
        ControllerError::OpenCv(opencv::Error::new(
            core::StsBadArg,
            format!("expected an 8-bit 1-channel {w} x {h} Mat"),
        ))
    })
}

/// Luminance (OpenCV `RGB2GRAY`: 0.299 R + 0.587 G + 0.114 B) of an RGB image.
pub(crate) fn to_grey(what: &'static str, img: &RgbImage) -> Result<GrayImage> {
    let src = rgb_mat(what, img)?;
    let mut grey = Mat::default();
    imgproc::cvt_color(&src, &mut grey, imgproc::COLOR_RGB2GRAY, 0)?;
    to_gray_image(&grey)
}

/// Shape of a structuring element.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Kernel {
    /// OpenCV `MORPH_ELLIPSE`: round, cost grows with its area.
    Ellipse,
    /// OpenCV `MORPH_RECT`: square, separable and fast for large sides.
    Rect,
}

/// A structuring element of side `side_px` (odd-ised), or `None` for 0.
pub(crate) fn kernel(shape: Kernel, side_px: u32) -> Result<Option<Mat>> {
    if side_px == 0 {
        return Ok(None);
    }
    let side = i32::try_from(side_px | 1).unwrap_or(i32::MAX);
    let shape = match shape {
        Kernel::Ellipse => imgproc::MORPH_ELLIPSE,
        Kernel::Rect => imgproc::MORPH_RECT,
    };
    Ok(Some(imgproc::get_structuring_element_def(
        shape,
        core::Size::new(side, side),
    )?))
}

/// Morphological `op` (`MORPH_OPEN`, `MORPH_CLOSE`, ...) of `src`, or a copy when the kernel
/// side is 0. The image border is replicated, so shapes touching it are not eroded from outside.
pub(crate) fn morph(
    src: &(impl MatTraitConst + core::ToInputArray),
    op: i32,
    shape: Kernel,
    side_px: u32,
) -> Result<Mat> {
    let mut dst = Mat::default();
    match kernel(shape, side_px)? {
        Some(k) => imgproc::morphology_ex(
            src,
            &mut dst,
            op,
            &k,
            core::Point::new(-1, -1),
            1,
            core::BORDER_REPLICATE,
            imgproc::morphology_default_border_value()?,
        )?,
        None => src.copy_to(&mut dst)?,
    }
    Ok(dst)
}

/// One connected blob of a binary mask.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Blob {
    pub u_px: i32,
    pub v_px: i32,
    pub width_px: i32,
    pub height_px: i32,
    pub area_px: i32,
    pub centroid_px: [f64; 2],
}

/// The largest 8-connected blob of non-zero pixels of `mask`, if any.
///
/// The blobs are found by their outer contours (`findContours`, `RETR_EXTERNAL`) and the largest
/// is the one whose contour encloses the most area (ties: the longer contour). Its pixel area and
/// centroid are then counted exactly by `connectedComponentsWithStats` on its bounding box only:
/// labelling the whole image costs ~2 ms, the contours ~0.15 ms.
pub(crate) fn largest_blob(
    mask: &(impl MatTraitConst + core::ToInputArray),
) -> Result<Option<Blob>> {
    let mut contours: core::Vector<core::Vector<core::Point>> = core::Vector::new();
    imgproc::find_contours(
        mask,
        &mut contours,
        imgproc::RETR_EXTERNAL,
        imgproc::CHAIN_APPROX_SIMPLE,
        core::Point::new(0, 0),
    )?;
    let mut best: Option<(f64, usize, core::Rect)> = None;
    for c in contours.iter() {
        let area = imgproc::contour_area_def(&c)?;
        let better = best.is_none_or(|(a, n, _)| {
            area.total_cmp(&a).then(c.len().cmp(&n)) == std::cmp::Ordering::Greater
        });
        if better {
            best = Some((area, c.len(), imgproc::bounding_rect(&c)?));
        }
    }
    let Some((_, _, bbox)) = best else {
        return Ok(None);
    };
    // The blob lies wholly inside its bounding box; parts of other blobs that reach into the
    // box are smaller than it, so the box's largest component is the blob.
    let crop = Mat::roi(mask, bbox)?;
    let mut labels = Mat::default();
    let mut stats = Mat::default();
    let mut centroids = Mat::default();
    let n = imgproc::connected_components_with_stats(
        &crop,
        &mut labels,
        &mut stats,
        &mut centroids,
        8,
        core::CV_32S,
    )?;
    let mut found: Option<Blob> = None;
    // Label 0 is the background.
    for label in 1..n {
        let stat = |col: i32| stats.at_2d::<i32>(label, col).copied();
        let area = stat(imgproc::CC_STAT_AREA)?;
        if found.is_some_and(|b| b.area_px >= area) {
            continue;
        }
        found = Some(Blob {
            u_px: bbox.x + stat(imgproc::CC_STAT_LEFT)?,
            v_px: bbox.y + stat(imgproc::CC_STAT_TOP)?,
            width_px: stat(imgproc::CC_STAT_WIDTH)?,
            height_px: stat(imgproc::CC_STAT_HEIGHT)?,
            area_px: area,
            centroid_px: [
                f64::from(bbox.x) + *centroids.at_2d::<f64>(label, 0)?,
                f64::from(bbox.y) + *centroids.at_2d::<f64>(label, 1)?,
            ],
        });
    }
    Ok(found)
}
