//! Statistics of how an image looks, to check that rendered images look like real ones.
//!
//! They measure what the image error `e_k` responds to besides the shape: how the sand's
//! luminance is correlated in space (large-scale light and relief versus grain-scale
//! texture), how much fine texture it has, how ragged its contour is, and how noisy the
//! sensor is. The definitions are fixed (so that real and rendered images, and images from
//! other setups, are measured the same way; OpenCV's HSV scale, H in `0..180`):
//!
//! - **sand**: HSV S < 70 and V > 110, opened 5x5; the statistics of the sand's luminance
//!   (HSV V) are taken inside it eroded 21x21 (away from its edge);
//! - **autocorrelation** at horizontal lags 2, 4, 8, 16 px: Pearson correlation of V over the
//!   pixel pairs `(u, v)`, `(u + lag, v)` both inside the eroded sand;
//! - **high-pass std**: std of V minus its 9x9 box mean;
//! - **contour roughness**: perimeter of the largest sand blob's outer boundary over the
//!   perimeter of the same blob after a Gaussian blur of sigma 15 px and a threshold at 0.5
//!   (1 for a smooth outline; grains standing off the edge raise it);
//! - **floor noise**: over the floor (H 90-112, S > 90, V < 90, eroded 9x9), sqrt(pi/2) times
//!   the mean absolute deviation of the differences of horizontally adjacent grey pixels
//!   (OpenCV `RGB2GRAY`), divided by sqrt 2: the Gaussian-equivalent per-pixel noise.

use image::RgbImage;
use opencv::core::{self, Mat};
use opencv::imgproc;
use opencv::prelude::*;
use serde::{Deserialize, Serialize};

use crate::cv::{self, Kernel};
use crate::error::{ControllerError, Result};

/// Horizontal lags of [`LookStatistics::autocorrelation`], pixels.
pub const AUTOCORRELATION_LAGS_PX: [usize; 4] = [2, 4, 8, 16];

/// What [`look_statistics`] measures of one image (see the module docs for definitions).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LookStatistics {
    /// Pearson autocorrelation of the sand's V at [`AUTOCORRELATION_LAGS_PX`].
    pub autocorrelation: [f64; 4],
    /// Std of V minus its 9x9 box mean inside the sand, digital numbers.
    pub highpass_std_dn: f64,
    /// Std of V inside the sand, digital numbers.
    pub v_std_dn: f64,
    /// Median V inside the sand, digital numbers.
    pub v_median_dn: f64,
    /// Perimeter of the largest sand blob over that of its sigma-15 px blur.
    pub contour_roughness: f64,
    /// Gaussian-equivalent per-pixel noise over the floor, grey digital numbers.
    pub floor_noise_dn: f64,
    /// Pixels inside the eroded sand (where the luminance statistics come from).
    pub sand_pixels: usize,
    /// Pixels inside the eroded floor.
    pub floor_pixels: usize,
}

fn u8_plane(m: &Mat) -> Result<Vec<u8>> {
    Ok(if m.is_continuous() {
        m.data_bytes()?.to_vec()
    } else {
        m.try_clone()?.data_bytes()?.to_vec()
    })
}

fn not_enough(what: &str) -> ControllerError {
    ControllerError::OpenCv(opencv::Error::new(
        core::StsBadArg,
        format!("look statistics: {what}"),
    ))
}

/// HSV V minus its 9x9 box mean (reflected at the border), every pixel of a `w` x `h` plane.
fn box_highpass(val: &[u8], w: usize, h: usize) -> Result<Vec<f64>> {
    let v_mat = Mat::new_rows_cols_with_data(h as i32, w as i32, val)?.try_clone()?;
    let mut v32 = Mat::default();
    v_mat.convert_to(&mut v32, core::CV_32F, 1.0, 0.0)?;
    let mut boxed = Mat::default();
    imgproc::blur(
        &v32,
        &mut boxed,
        core::Size::new(9, 9),
        core::Point::new(-1, -1),
        core::BORDER_REFLECT_101,
    )?;
    let boxed: &[f32] = boxed.data_typed()?;
    Ok(val
        .iter()
        .zip(boxed)
        .map(|(v, b)| f64::from(*v) - f64::from(*b))
        .collect())
}

/// The fine texture of one rectangle of an image: how crumbly or smooth the sand there is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RegionTexture {
    /// Std of V minus its 9x9 box mean over the rectangle (every pixel, cracks included),
    /// digital numbers.
    pub highpass_std_dn: f64,
    /// Mean V over the rectangle, digital numbers.
    pub v_mean_dn: f64,
}

/// [`RegionTexture`] of `img` (RGB) over columns `u_px` and rows `v_px` (half-open ranges).
/// Errors when the rectangle is empty or leaves the image.
pub fn region_texture(
    img: &RgbImage,
    u_px: std::ops::Range<u32>,
    v_px: std::ops::Range<u32>,
) -> Result<RegionTexture> {
    let (w, h) = (img.width(), img.height());
    if u_px.is_empty() || v_px.is_empty() || u_px.end > w || v_px.end > h {
        return Err(ControllerError::InvalidParam {
            name: "region_texture u_px, v_px",
            reason: format!("u {u_px:?} x v {v_px:?} is empty or outside the {w} x {h} image"),
        });
    }
    let src = cv::rgb_mat("region texture image", img)?;
    let mut hsv = Mat::default();
    imgproc::cvt_color(&src, &mut hsv, imgproc::COLOR_RGB2HSV, 0)?;
    let val: Vec<u8> = u8_plane(&hsv)?.iter().skip(2).step_by(3).copied().collect();
    let hp = box_highpass(&val, w as usize, h as usize)?;
    let idx: Vec<usize> = v_px
        .flat_map(|v| u_px.clone().map(move |u| (v * w + u) as usize))
        .collect();
    let highpass: Vec<f64> = idx.iter().map(|&i| hp[i]).collect();
    let v_mean_dn = idx.iter().map(|&i| f64::from(val[i])).sum::<f64>() / idx.len() as f64;
    Ok(RegionTexture {
        highpass_std_dn: std(&highpass),
        v_mean_dn,
    })
}

/// Measures `img` (RGB). Errors when the image has no sand or no floor to measure.
pub fn look_statistics(img: &RgbImage) -> Result<LookStatistics> {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let src = cv::rgb_mat("look statistics image", img)?;
    let mut hsv = Mat::default();
    imgproc::cvt_color(&src, &mut hsv, imgproc::COLOR_RGB2HSV, 0)?;
    let hsv = u8_plane(&hsv)?;
    let (hue, sat, val): (Vec<u8>, Vec<u8>, Vec<u8>) = (
        hsv.iter().step_by(3).copied().collect(),
        hsv.iter().skip(1).step_by(3).copied().collect(),
        hsv.iter().skip(2).step_by(3).copied().collect(),
    );
    let mask_of = |f: &dyn Fn(usize) -> bool| -> Result<Mat> {
        let bytes: Vec<u8> = (0..w * h).map(|i| if f(i) { 255 } else { 0 }).collect();
        Ok(Mat::new_rows_cols_with_data(h as i32, w as i32, &bytes)?.try_clone()?)
    };
    let sand = mask_of(&|i| sat[i] < 70 && val[i] > 110)?;
    let sand = cv::morph(&sand, imgproc::MORPH_OPEN, Kernel::Rect, 5)?;
    let inner = erode(&sand, 21)?;
    let inner = u8_plane(&inner)?;
    let floor = mask_of(&|i| (90..=112).contains(&hue[i]) && sat[i] > 90 && val[i] < 90)?;
    let floor = u8_plane(&erode(&floor, 9)?)?;

    let sand_pixels = inner.iter().filter(|&&m| m != 0).count();
    if sand_pixels < 100 {
        return Err(not_enough(
            "fewer than 100 pixels of sand away from its edge",
        ));
    }
    let v: Vec<f64> = val.iter().map(|&x| f64::from(x)).collect();
    let inside: Vec<f64> = (0..w * h)
        .filter(|&i| inner[i] != 0)
        .map(|i| v[i])
        .collect();
    let v_std_dn = std(&inside);
    let mut sorted = inside.clone();
    sorted.sort_by(f64::total_cmp);
    let v_median_dn = sorted[sorted.len() / 2];

    let mut autocorrelation = [0.0; 4];
    for (out, &lag) in autocorrelation.iter_mut().zip(&AUTOCORRELATION_LAGS_PX) {
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for row in 0..h {
            for u in 0..w.saturating_sub(lag) {
                let (i, j) = (row * w + u, row * w + u + lag);
                if inner[i] != 0 && inner[j] != 0 {
                    a.push(v[i]);
                    b.push(v[j]);
                }
            }
        }
        *out = pearson(&a, &b);
    }

    let hp = box_highpass(&val, w, h)?;
    let highpass: Vec<f64> = (0..w * h)
        .filter(|&i| inner[i] != 0)
        .map(|i| hp[i])
        .collect();
    let highpass_std_dn = std(&highpass);

    let contour_roughness = roughness(&sand)?;

    let grey = cv::to_grey("look statistics image", img)?;
    let grey = grey.as_raw();
    let diffs: Vec<f64> = (0..h)
        .flat_map(|row| (0..w - 1).map(move |u| row * w + u))
        .filter(|&i| floor[i] != 0 && floor[i + 1] != 0)
        .map(|i| f64::from(grey[i + 1]) - f64::from(grey[i]))
        .collect();
    let floor_pixels = floor.iter().filter(|&&m| m != 0).count();
    if diffs.len() < 100 {
        return Err(not_enough("fewer than 100 floor pixel pairs"));
    }
    let mut sorted = diffs.clone();
    sorted.sort_by(f64::total_cmp);
    let med = sorted[sorted.len() / 2];
    let mad = diffs.iter().map(|d| (d - med).abs()).sum::<f64>() / diffs.len() as f64;
    let floor_noise_dn = (std::f64::consts::PI / 2.0).sqrt() * mad / 2f64.sqrt();

    Ok(LookStatistics {
        autocorrelation,
        highpass_std_dn,
        v_std_dn,
        v_median_dn,
        contour_roughness,
        floor_noise_dn,
        sand_pixels,
        floor_pixels,
    })
}

/// The sand's outer contour as a profile: for each row `v` of `rows_px`, the rightmost column
/// of the largest sand blob (sand as in [`look_statistics`]: HSV S < 70 and V > 110, opened
/// 5x5), `None` where the row holds none of it. The letters' desired shapes are compared to
/// the real ones this way.
pub fn sand_profile_px(img: &RgbImage, rows_px: &[u32]) -> Result<Vec<Option<u32>>> {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let src = cv::rgb_mat("sand profile image", img)?;
    let mut hsv = Mat::default();
    imgproc::cvt_color(&src, &mut hsv, imgproc::COLOR_RGB2HSV, 0)?;
    let hsv = u8_plane(&hsv)?;
    let bytes: Vec<u8> = (0..w * h)
        .map(|i| {
            if hsv[3 * i + 1] < 70 && hsv[3 * i + 2] > 110 {
                255
            } else {
                0
            }
        })
        .collect();
    let sand = Mat::new_rows_cols_with_data(h as i32, w as i32, &bytes)?.try_clone()?;
    let sand = cv::morph(&sand, imgproc::MORPH_OPEN, Kernel::Rect, 5)?;
    let Some(blob) = largest_blob_mask(&sand)? else {
        return Ok(vec![None; rows_px.len()]);
    };
    let blob = u8_plane(&blob)?;
    Ok(rows_px
        .iter()
        .map(|&v| {
            let v = v as usize;
            if v >= h {
                return None;
            }
            (0..w)
                .rev()
                .find(|&u| blob[v * w + u] != 0)
                .map(|u| u as u32)
        })
        .collect())
}

fn erode(mask: &Mat, side_px: u32) -> Result<Mat> {
    let mut out = Mat::default();
    let k = cv::kernel(Kernel::Rect, side_px)?.unwrap_or_default();
    imgproc::erode(
        mask,
        &mut out,
        &k,
        core::Point::new(-1, -1),
        1,
        core::BORDER_CONSTANT,
        imgproc::morphology_default_border_value()?,
    )?;
    Ok(out)
}

fn std(x: &[f64]) -> f64 {
    let n = x.len().max(1) as f64;
    let mean = x.iter().sum::<f64>() / n;
    (x.iter().map(|a| (a - mean) * (a - mean)).sum::<f64>() / n).sqrt()
}

fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().max(1) as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    if saa <= 0.0 || sbb <= 0.0 {
        return 0.0;
    }
    sab / (saa * sbb).sqrt()
}

/// The longest outer contour's length of a binary mask (0 when it has none).
fn outer_perimeter(mask: &Mat) -> Result<f64> {
    let mut contours: core::Vector<core::Vector<core::Point>> = core::Vector::new();
    imgproc::find_contours(
        mask,
        &mut contours,
        imgproc::RETR_EXTERNAL,
        imgproc::CHAIN_APPROX_NONE,
        core::Point::new(0, 0),
    )?;
    let mut best = 0.0f64;
    for c in contours.iter() {
        best = best.max(imgproc::arc_length(&c, true)?);
    }
    Ok(best)
}

/// Contour roughness of the largest blob of `sand` (see the module docs).
fn roughness(sand: &Mat) -> Result<f64> {
    let Some(blob) = largest_blob_mask(sand)? else {
        return Err(not_enough("no sand blob"));
    };
    let p_raw = outer_perimeter(&blob)?;
    let mut f = Mat::default();
    blob.convert_to(&mut f, core::CV_32F, 1.0 / 255.0, 0.0)?;
    let mut blurred = Mat::default();
    imgproc::gaussian_blur(
        &f,
        &mut blurred,
        core::Size::new(0, 0),
        15.0,
        15.0,
        core::BORDER_REFLECT_101,
    )?;
    let mut smooth = Mat::default();
    imgproc::threshold(
        &blurred,
        &mut smooth,
        0.5 - 1e-6,
        255.0,
        imgproc::THRESH_BINARY,
    )?;
    let mut smooth8 = Mat::default();
    smooth.convert_to(&mut smooth8, core::CV_8U, 1.0, 0.0)?;
    let p_smooth = outer_perimeter(&smooth8)?;
    if p_smooth <= 0.0 {
        return Err(not_enough("the smoothed sand blob vanished"));
    }
    Ok(p_raw / p_smooth)
}

/// The largest 8-connected component of a binary mask, as its own mask.
fn largest_blob_mask(mask: &Mat) -> Result<Option<Mat>> {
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
    let mut best: Option<(i32, i32)> = None;
    for label in 1..n {
        let area = *stats.at_2d::<i32>(label, imgproc::CC_STAT_AREA)?;
        if best.is_none_or(|(_, a)| area > a) {
            best = Some((label, area));
        }
    }
    let Some((label, _)) = best else {
        return Ok(None);
    };
    let mut out = Mat::default();
    core::compare(
        &labels,
        &core::Scalar::all(f64::from(label)),
        &mut out,
        core::CMP_EQ,
    )?;
    Ok(Some(out))
}
