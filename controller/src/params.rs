//! Every tunable number of the controller in one typed config, with the paper's values as
//! defaults and, on each field, where the value comes from.
//!
//! Section numbers refer to Cherubini et al., "Model-free vision-based shaping of deformable
//! plastic materials". Values the paper does not give (HSV thresholds, morphology kernels,
//! area thresholds) are the testbed's, chosen on the real reference images
//! (`shared/real/images`) and said so in their doc comment.
//!
//! All fields have serde defaults, so a config file only needs the fields it changes:
//! `{"push": {"mean_distance_px": 30.0}}` is a complete config.

use serde::{Deserialize, Serialize};

use crate::error::ControllerError;

/// The controller's configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// HSV segmentation of sand and tool.
    pub segmentation: SegmentationParams,
    /// The push-controlled feature `x^P` (the sampled outer contour).
    pub contour: ContourParams,
    /// ROI identification and clipping (paper Sect. 5.4.2, "From global to local shaping").
    pub roi: RoiParams,
    /// Push statistics of the human dataset and the triplet thresholds (Sect. 5.4.1).
    pub push: PushParams,
    /// The tap-controlled feature `Ĩ` (Sect. 4.2 and 5.3).
    pub tap: TapParams,
    /// The mutual-information image error `e_k` (Sect. 5.1).
    pub error: ErrorParams,
    /// Termination rules on `e_k` (Sect. 8.1 and 8.3).
    pub termination: TerminationParams,
}

impl Params {
    /// Checks that every number is usable (positive sizes, at least two contour samples,
    /// ordered HSV bounds, 2..=256 histogram bins).
    pub fn validate(&self) -> Result<(), ControllerError> {
        let bad = |name: &'static str, reason: String| {
            Err(ControllerError::InvalidParam { name, reason })
        };
        self.segmentation.sand.validate("segmentation.sand")?;
        self.segmentation.tool.validate("segmentation.tool")?;
        if self.contour.samples < 2 {
            return bad(
                "contour.samples",
                format!("need at least 2, got {}", self.contour.samples),
            );
        }
        if self.tap.footprint_width_px == 0 || self.tap.footprint_height_px == 0 {
            return bad(
                "tap.footprint_*_px",
                "the tool footprint must be at least 1 x 1 px".into(),
            );
        }
        if !(2..=256).contains(&self.error.bins) {
            return bad(
                "error.bins",
                format!("need 2..=256 bins, got {}", self.error.bins),
            );
        }
        if self.roi.clip_step_px == 0 {
            return bad("roi.clip_step_px", "must be at least 1".into());
        }
        for (name, value) in [
            ("push.mean_distance_px", self.push.mean_distance_px),
            ("push.mean_height_px", self.push.mean_height_px),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return bad(name, format!("must be finite and > 0, got {value}"));
            }
        }
        Ok(())
    }
}

/// An axis-aligned box in OpenCV's HSV space (8-bit images: `H` in `0..=180`, `S` and `V` in
/// `0..=255`); a pixel is inside when every channel lies within its closed range.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HsvRange {
    /// Lowest hue, OpenCV units (degrees / 2).
    pub h_min: u8,
    /// Highest hue, OpenCV units (degrees / 2).
    pub h_max: u8,
    /// Lowest saturation, `0..=255`.
    pub s_min: u8,
    /// Highest saturation, `0..=255`.
    pub s_max: u8,
    /// Lowest value (brightness), `0..=255`.
    pub v_min: u8,
    /// Highest value (brightness), `0..=255`.
    pub v_max: u8,
}

impl HsvRange {
    fn validate(&self, name: &'static str) -> Result<(), ControllerError> {
        if self.h_min > self.h_max
            || self.s_min > self.s_max
            || self.v_min > self.v_max
            || self.h_max > 180
        {
            return Err(ControllerError::InvalidParam {
                name,
                reason: format!("empty or out-of-range HSV box {self:?} (H is 0..=180)"),
            });
        }
        Ok(())
    }
}

/// HSV segmentation (the paper processes images "in the HSV space since it facilitates object
/// segmentation", Sect. 5.4.1). The thresholds are the testbed's: the paper gives none.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SegmentationParams {
    /// Kinetic sand: low saturation, bright. On the real images sand has S median 6-8 and
    /// V median 165-185 (std ~15), the floor S ~145, V ~52 (`shared/real/README.md`); the
    /// bounds sit between the two with room for the shaded sand along the contour.
    pub sand: HsvRange,
    /// The blue tool tip: H ~100, S ~255, V ~190 on the real images; the dark-blue floor
    /// (same hue, S ~145, V ~52) is kept out by the saturation and value bounds.
    pub tool: HsvRange,
    /// Side of the elliptic kernel of the morphological opening then closing of the sand mask,
    /// px (removes crumbs on the floor and fills the texture's dark cracks). 0 disables it.
    pub sand_kernel_px: u32,
    /// Side of the elliptic kernel of the opening of the tool mask, px. 0 disables it.
    pub tool_kernel_px: u32,
    /// Smallest blue blob accepted as the tool tip, px (the real tip covers ~1,900 px at home).
    pub min_tool_area_px: u32,
}

impl Default for SegmentationParams {
    fn default() -> Self {
        Self {
            sand: HsvRange {
                h_min: 0,
                h_max: 180,
                s_min: 0,
                s_max: 75,
                v_min: 105,
                v_max: 255,
            },
            tool: HsvRange {
                h_min: 90,
                h_max: 125,
                s_min: 170,
                s_max: 255,
                v_min: 100,
                v_max: 255,
            },
            sand_kernel_px: 5,
            tool_kernel_px: 3,
            min_tool_area_px: 200,
        }
    }
}

/// The push-controlled feature `x^P` (eq. 3): `N` pixels sampled along the sand's outer contour.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContourParams {
    /// `N`, the number of contour samples: 10 in the paper (Sect. 5.4.1 step 5 and Sect. 5.4.2
    /// step 4; the network input is 4N = 40 scalars, Sect. 5.4.3).
    pub samples: usize,
    /// Contour points closer than this to the ROI's (or image's) border are not part of the
    /// sand/floor boundary: `findContours` also follows the border where sand is cut by it.
    /// 1 drops exactly the border rows and columns. The testbed's choice.
    pub border_margin_px: u32,
}

impl Default for ContourParams {
    fn default() -> Self {
        Self {
            samples: 10,
            border_margin_px: 1,
        }
    }
}

/// ROI identification from `|I_k - I*|` (Sect. 5.4.2 step 1, same operations as Sect. 5.4.1
/// step 5) and ROI clipping (step 2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RoiParams {
    /// A pixel has "changed" when its grey-level difference exceeds this (0..=255). Sand and
    /// floor differ by ~120 grey levels on the real images, sand texture by less than ~50.
    /// The testbed's choice; the paper segments "the largest blob of gray pixels".
    pub diff_threshold: u8,
    /// Side of the elliptic kernel that opens the changed-pixel mask (drops texture speckle), px.
    pub open_kernel_px: u32,
    /// Side of the elliptic kernel that then closes it (merges the pieces of one pushed region), px.
    pub close_kernel_px: u32,
    /// Pixels within this distance of the tool, in either image, never count as changed: the
    /// tool parks at H in both, but a few pixels apart. px.
    pub tool_exclusion_px: u32,
    /// Smallest changed blob that defines a ROI, px; below it there is no ROI.
    pub min_area_px: u32,
    /// The blob's bounding box is grown by this on every side (within the image), px. The
    /// changed region ends exactly at the current and desired contours, so without a margin
    /// they would lie on the ROI's edge, where contour points are dropped. The testbed's choice.
    pub padding_px: u32,
    /// Offset between two consecutive clipped ROIs, px (1: "the set of all smaller rectangular
    /// ROIs" of the paper, Sect. 5.4.2 step 2).
    pub clip_step_px: u32,
}

impl Default for RoiParams {
    fn default() -> Self {
        Self {
            diff_threshold: 50,
            open_kernel_px: 5,
            close_kernel_px: 15,
            tool_exclusion_px: 8,
            min_area_px: 200,
            padding_px: 10,
            clip_step_px: 1,
        }
    }
}

/// Statistics of the 3,539 human push triplets and the thresholds that selected them
/// (Sect. 5.4.1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PushParams {
    /// `μ(d)`: mean matched distance between the contours of a triplet, 42 px (σ = 10 px). Above
    /// it the desired contour is scaled down to the near contour `x^P⋆` (eq. 12).
    pub mean_distance_px: f64,
    /// `μ(Δv)`: mean height of the bounding box of both contours of a triplet, 100 px
    /// (σ = 22 px). Taller ROIs are clipped to this height (Sect. 5.4.2 step 2).
    pub mean_height_px: f64,
    /// `τ_u`: a triplet needs the tool to move by more than this, 5 px (eq. 11).
    pub tool_motion_threshold_px: f64,
    /// `τ_x`: a triplet needs the contour to change by more than this, 3 px (eq. 11).
    pub contour_change_threshold_px: f64,
}

impl Default for PushParams {
    fn default() -> Self {
        Self {
            mean_distance_px: 42.0,
            mean_height_px: 100.0,
            tool_motion_threshold_px: 5.0,
            contour_change_threshold_px: 3.0,
        }
    }
}

/// How `I` is resampled to `Ĩ`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Resample {
    /// OpenCV `INTER_AREA`: each cell is the mean of the pixels it covers (a box filter, the
    /// linear resampling that gives cells "the size of the tool's image", Sect. 4.2).
    #[default]
    Area,
    /// OpenCV `INTER_LINEAR`: bilinear interpolation at the cell centres; at a 30x reduction it
    /// reads only ~4 pixels per cell, so it aliases sand texture. For comparison only.
    Linear,
}

/// The tap-controlled feature `Ĩ`: the image linearly resampled to cells of the tool's footprint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TapParams {
    /// `w_TCP`: width of the tool's image when it contacts the sand, 30 px (Sect. 8.2).
    pub footprint_width_px: u32,
    /// `h_TCP`: height of the tool's image when it contacts the sand, 40 px (Sect. 8.2).
    pub footprint_height_px: u32,
    /// Resampling method (the paper: "linearly sampling", Sect. 4.2).
    pub resample: Resample,
    /// Cells whose difference is within this of the largest (grey levels) tie with it; the
    /// paper picks one of several maxima at random (after eq. 13). 0: exact ties only.
    pub tie_tolerance: f64,
}

impl Default for TapParams {
    fn default() -> Self {
        Self {
            footprint_width_px: 30,
            footprint_height_px: 40,
            resample: Resample::Area,
            tie_tolerance: 0.0,
        }
    }
}

/// How mutual information is normalised so that identical images score 1 (Sect. 5.1 writes
/// `MI(I*, I*) = 1`, which plain MI, equal to the entropy `H(I*)`, is not).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Normalization {
    /// `MI(I_k, I*) / H(I*)`. The paper's `e_k = MI(I*, I*) - MI_k` divided by the constant
    /// `MI(I*, I*) = H(I*)`: `e_k = H(I* | I_k) / H(I*)`, affine in plain MI within an
    /// experiment, so every comparison of `e_k` the paper makes is unchanged. The default.
    #[default]
    Desired,
    /// `2 MI / (H(I_k) + H(I*))` (the symmetric uncertainty).
    Arithmetic,
    /// `MI / sqrt(H(I_k) H(I*))`.
    Geometric,
    /// `MI / H(I_k, I*)` (the joint entropy).
    Joint,
}

/// The mutual-information image error `e_k = 1 - NMI(I_k, I*)` (eqs. 4-5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ErrorParams {
    /// Bins per axis of the joint histogram of the 8-bit grey images: 256, one per grey level
    /// (`(i_k, i*) ∈ [0, 255] x [0, 255]`, Sect. 5.1).
    pub bins: usize,
    /// Normalisation of MI.
    pub normalization: Normalization,
}

impl Default for ErrorParams {
    fn default() -> Self {
        Self {
            bins: 256,
            normalization: Normalization::Desired,
        }
    }
}

/// Termination rules on the image error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TerminationParams {
    /// The relaxed rule stops when `e_{k+1} - e_k > 0.005` (Sect. 8.3; the strict rule of
    /// Sect. 8.1 is `e_{k+1} > e_k`).
    pub relaxed_max_increase: f64,
}

impl Default for TerminationParams {
    fn default() -> Self {
        Self {
            relaxed_max_increase: 0.005,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_papers_and_valid() {
        let p = Params::default();
        p.validate().expect("defaults are valid");
        assert_eq!(p.contour.samples, 10);
        assert_eq!(
            (p.tap.footprint_width_px, p.tap.footprint_height_px),
            (30, 40)
        );
        assert_eq!(p.error.bins, 256);
    }

    #[test]
    fn partial_json_keeps_defaults() {
        let p: Params =
            serde_json::from_str(r#"{"push": {"mean_distance_px": 30.0}}"#).expect("parses");
        assert!((p.push.mean_distance_px - 30.0).abs() < 1e-12);
        assert!((p.push.mean_height_px - 100.0).abs() < 1e-12);
        assert_eq!(p.contour.samples, 10);
    }
}
