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

/// An elliptic structuring element of side `side_px` (odd-ised), or `None` for 0.
pub(crate) fn ellipse(side_px: u32) -> Result<Option<Mat>> {
    if side_px == 0 {
        return Ok(None);
    }
    let side = i32::try_from(side_px | 1).unwrap_or(i32::MAX);
    Ok(Some(imgproc::get_structuring_element_def(
        imgproc::MORPH_ELLIPSE,
        core::Size::new(side, side),
    )?))
}

/// Morphological `op` (`MORPH_OPEN`, `MORPH_CLOSE`, ...) of `src` with an elliptic kernel, or a
/// copy when the kernel side is 0.
pub(crate) fn morph(src: &(impl MatTraitConst + core::ToInputArray), op: i32, side_px: u32) -> Result<Mat> {
    let mut dst = Mat::default();
    match ellipse(side_px)? {
        Some(kernel) => imgproc::morphology_ex(
            src,
            &mut dst,
            op,
            &kernel,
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
pub(crate) fn largest_blob(mask: &(impl MatTraitConst + core::ToInputArray)) -> Result<Option<Blob>> {
    let mut labels = Mat::default();
    let mut stats = Mat::default();
    let mut centroids = Mat::default();
    let n = imgproc::connected_components_with_stats(
        mask,
        &mut labels,
        &mut stats,
        &mut centroids,
        8,
        core::CV_32S,
    )?;
    let mut best: Option<Blob> = None;
    // Label 0 is the background.
    for label in 1..n {
        let stat = |col: i32| stats.at_2d::<i32>(label, col).copied();
        let area = stat(imgproc::CC_STAT_AREA)?;
        if best.is_some_and(|b| b.area_px >= area) {
            continue;
        }
        best = Some(Blob {
            u_px: stat(imgproc::CC_STAT_LEFT)?,
            v_px: stat(imgproc::CC_STAT_TOP)?,
            width_px: stat(imgproc::CC_STAT_WIDTH)?,
            height_px: stat(imgproc::CC_STAT_HEIGHT)?,
            area_px: area,
            centroid_px: [
                *centroids.at_2d::<f64>(label, 0)?,
                *centroids.at_2d::<f64>(label, 1)?,
            ],
        });
    }
    Ok(best)
}
