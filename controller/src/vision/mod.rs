//! The controller's eyes: everything the paper computes from images, in pixels, on RGB images
//! (rendered or from the real camera alike), with OpenCV where the paper uses it.
//!
//! - Segmentation in HSV ([`sand_mask`], [`tool_mask`]) and tool detection, the centroid of the
//!   largest blue blob ([`ToolDetection`]).
//! - The push-controlled feature `x^P`: the sand's outer contour in a ROI sampled to `N` points
//!   ([`Contour`], [`Boundary`]; how it is sampled and ordered is in [`contour`]'s doc).
//! - ROI identification from `|I_k - I*|`, clipping to `μ(Δv)` and the seeded random choice
//!   ([`Roi`], [`clipped_rois`], [`choose_clipped_roi`]).
//! - Contour matching, `d`, `Δv` and the near contour `x^P⋆` ([`match_contours`],
//!   [`near_contour`]).
//! - The tap-controlled feature `Ĩ` and the tap target ([`TapImage`], [`tap_target`]).
//! - The workspace polygon ([`Workspace`]).
//!
//! [`Vision`] ties them together for one iteration: compute a [`Frame`] per image, then the
//! push features, the tap target and the image error between two frames.

pub use contour::{Boundary, Contour, boundary};
pub use matching::{
    NearContour, assignment, joint_height_px, match_contours, matched_distance_px,
    mean_pair_distance_px, near_contour, pair_contours,
};
pub use outline::sand_outline;
pub use pipeline::{Frame, PushFeatures, Vision};
pub use roi::{Roi, choose_clipped_roi, clipped_rois};
pub use segment::{mask_fraction, sand_mask, tool_mask};
pub use tap::{TapImage, TapTarget, resample_for_tap, tap_target};
pub use tool::{ToolBlob, ToolDetection, ToolNotVisible};
pub use workspace::Workspace;

pub mod contour;
mod matching;
pub mod outline;
mod pipeline;
mod roi;
mod segment;
mod tap;
mod tool;
mod workspace;
