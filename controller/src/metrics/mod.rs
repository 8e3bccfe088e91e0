//! How far the current image is from the desired one.
//!
//! The paper's image error (Sect. 5.1) is `e_k = MI(I*, I*) - MI(I_k, I*) = 1 - MI_k`, with MI
//! from the joint histogram of the 8-bit grey images (eq. 4) and the claim `MI(I*, I*) = 1`.
//! Plain MI of an image with itself is its entropy `H(I*)`, not 1, so MI must be normalised.
//! The paper's own formula fixes which: `e_k = MI(I*, I*) - MI_k` is `H(I*) - MI_k`, and
//! dividing by the constant `MI(I*, I*) = H(I*)` to make it 1 gives `NMI = MI / H(I*)`
//! ([`Normalization::Desired`](crate::params::Normalization::Desired), the default), i.e.
//! `e_k = H(I* | I_k) / H(I*)`. Since `I*` is fixed during an experiment, this `e_k` is an
//! affine function of the paper's MI, so every comparison `e_{k+1} > e_k` (the termination
//! rules) is the same as with unnormalised MI. The symmetric normalisations (`2 MI / (H1 + H2)`,
//! `MI / sqrt(H1 H2)`, `MI / H(joint)`) divide by a quantity that changes with `I_k` and are
//! offered for comparison.
//!
//! The testbed adds what the paper lacks: the IoU of the sand masks and the Chamfer distance
//! between contours, in pixels, and [`look_statistics`]: how an image looks (luminance
//! correlation, fine texture, contour roughness, sensor noise), to hold rendered images to
//! the real ones.

pub use look::{
    AUTOCORRELATION_LAGS_PX, LookStatistics, RegionTexture, look_statistics, region_texture,
    sand_profile_px,
};
pub use mutual_info::{
    MutualInformation, image_error, image_error_dynamic, image_error_rgb, mutual_information,
};
pub use shape::{chamfer_distance_px, mask_iou};

mod look;
mod mutual_info;
mod shape;
