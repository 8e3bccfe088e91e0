//! Mutual information between two aligned 8-bit grey images, from their joint histogram, and
//! the image error `e_k = 1 - NMI(I_k, I*)` (paper eqs. 4-5).

use image::{DynamicImage, GrayImage, RgbImage};
use serde::{Deserialize, Serialize};

use crate::cv;
use crate::error::{ControllerError, Result};
use crate::params::{ErrorParams, Normalization};

/// The entropies behind MI, in nats (natural logarithm; normalised values do not depend on
/// the base).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MutualInformation {
    /// `MI(I_k, I*) = H(I_k) + H(I*) - H(I_k, I*)`, nats (eq. 4).
    pub mi_nats: f64,
    /// `H(I_k)`, nats.
    pub current_entropy_nats: f64,
    /// `H(I*)`, nats.
    pub desired_entropy_nats: f64,
    /// `H(I_k, I*)`, nats.
    pub joint_entropy_nats: f64,
}

impl MutualInformation {
    /// `NMI` in `[0, 1]`, 1 for identical images under every normalisation.
    ///
    /// Degenerate images: when the normalising entropy is 0 (a constant image), MI is 0 too.
    /// Then `NMI = 1` if both images are constant (their joint histogram is one bin: each
    /// predicts the other exactly) and `NMI = 0` otherwise. Never NaN.
    pub fn normalized(&self, normalization: Normalization) -> f64 {
        let (h1, h2) = (self.current_entropy_nats, self.desired_entropy_nats);
        let denominator = match normalization {
            Normalization::Desired => h2,
            Normalization::Arithmetic => 0.5 * (h1 + h2),
            Normalization::Geometric => (h1 * h2).sqrt(),
            Normalization::Joint => self.joint_entropy_nats,
        };
        if denominator.is_nan() || denominator <= 0.0 {
            return if h1 <= 0.0 && h2 <= 0.0 { 1.0 } else { 0.0 };
        }
        (self.mi_nats / denominator).clamp(0.0, 1.0)
    }

    /// `e_k = 1 - NMI`, in `[0, 1]` (eq. 5).
    pub fn error(&self, normalization: Normalization) -> f64 {
        1.0 - self.normalized(normalization)
    }
}

fn entropy(counts: &[u32], total: f64) -> f64 {
    // Summed in a fixed order, so that identical histograms give bit-identical entropies.
    counts
        .iter()
        .filter(|&&c| c > 0)
        .map(|&c| {
            let p = f64::from(c) / total;
            -p * p.ln()
        })
        .sum()
}

/// MI and entropies of two aligned grey images, with `bins` bins per axis (grey level `g` falls
/// in bin `g * bins / 256`).
pub fn mutual_information(
    current: &GrayImage,
    desired: &GrayImage,
    bins: usize,
) -> Result<MutualInformation> {
    check_pair("image error", current.dimensions(), desired.dimensions())?;
    if !(2..=256).contains(&bins) {
        return Err(ControllerError::InvalidParam {
            name: "error.bins",
            reason: format!("need 2..=256 bins, got {bins}"),
        });
    }
    let bin_of: Vec<usize> = (0..256).map(|g| g * bins / 256).collect();
    let mut joint = vec![0u32; bins * bins];
    for (&a, &b) in current.as_raw().iter().zip(desired.as_raw()) {
        joint[bin_of[a as usize] * bins + bin_of[b as usize]] += 1;
    }
    let mut hist_current = vec![0u32; bins];
    let mut hist_desired = vec![0u32; bins];
    for i in 0..bins {
        for j in 0..bins {
            let c = joint[i * bins + j];
            hist_current[i] += c;
            hist_desired[j] += c;
        }
    }
    let total = current.as_raw().len() as f64;
    let h1 = entropy(&hist_current, total);
    let h2 = entropy(&hist_desired, total);
    let h12 = entropy(&joint, total);
    Ok(MutualInformation {
        mi_nats: (h1 + h2 - h12).max(0.0),
        current_entropy_nats: h1,
        desired_entropy_nats: h2,
        joint_entropy_nats: h12,
    })
}

fn check_pair(what: &'static str, current: (u32, u32), desired: (u32, u32)) -> Result<()> {
    for (size, name) in [(current, "current image"), (desired, "desired image")] {
        if size.0 == 0 || size.1 == 0 {
            return Err(ControllerError::EmptyImage { what: name });
        }
    }
    if current != desired {
        return Err(ControllerError::SizeMismatch {
            what,
            current_px: [current.0, current.1],
            desired_px: [desired.0, desired.1],
        });
    }
    Ok(())
}

/// `e_k = 1 - NMI(I_k, I*)` of two grey images.
pub fn image_error(current: &GrayImage, desired: &GrayImage, params: &ErrorParams) -> Result<f64> {
    Ok(mutual_information(current, desired, params.bins)?.error(params.normalization))
}

/// `e_k` of two RGB images, compared on their luminance (OpenCV `RGB2GRAY`).
pub fn image_error_rgb(
    current: &RgbImage,
    desired: &RgbImage,
    params: &ErrorParams,
) -> Result<f64> {
    check_pair("image error", current.dimensions(), desired.dimensions())?;
    image_error(
        &cv::to_grey("current image", current)?,
        &cv::to_grey("desired image", desired)?,
        params,
    )
}

/// `e_k` of two decoded image files. Both must have the same size and channel count (grey vs
/// RGB is a mistake, not a comparison); 8-bit grey, grey+alpha, RGB and RGBA are accepted, and
/// alpha is ignored.
pub fn image_error_dynamic(
    current: &DynamicImage,
    desired: &DynamicImage,
    params: &ErrorParams,
) -> Result<f64> {
    check_pair(
        "image error",
        (current.width(), current.height()),
        (desired.width(), desired.height()),
    )?;
    let a = channels("current image", current)?;
    let b = channels("desired image", desired)?;
    if a != b {
        return Err(ControllerError::ChannelMismatch {
            what: "image error",
            current: a,
            desired: b,
        });
    }
    if a <= 2 {
        image_error(&current.to_luma8(), &desired.to_luma8(), params)
    } else {
        image_error_rgb(&current.to_rgb8(), &desired.to_rgb8(), params)
    }
}

/// Colour channels (alpha not counted) of an 8-bit image; other formats are refused.
fn channels(what: &'static str, img: &DynamicImage) -> Result<u8> {
    match img {
        DynamicImage::ImageLuma8(_) | DynamicImage::ImageLumaA8(_) => Ok(1),
        DynamicImage::ImageRgb8(_) | DynamicImage::ImageRgba8(_) => Ok(3),
        other => Err(ControllerError::UnsupportedFormat {
            what,
            format: format!("{:?}", other.color()),
        }),
    }
}
