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
use crate::policy::Orientation;
use crate::servo::Mounting;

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
    /// Visual servoing: speeds, waypoint heights, thresholds and timeouts (Sect. 7.3).
    pub servo: ServoParams,
    /// The action policies: ROI redraws, tie-breaks, tool orientation (Sect. 6.4, 8.4).
    pub policy: PolicyParams,
}

impl Params {
    /// Refuses a params file (or override) that sets a field the scene owns
    /// ([`ServoParams::SCENE_FIELDS`]), naming the scene field to set instead. `value` is the
    /// file's JSON (only the keys it names count, not the defaults).
    pub fn refuse_scene_fields(value: &serde_json::Value) -> Result<(), ControllerError> {
        for (field, scene_field) in ServoParams::SCENE_FIELDS {
            let key = field.trim_start_matches("servo.");
            if value.get("servo").and_then(|s| s.get(key)).is_some() {
                return Err(ControllerError::InvalidParam {
                    name: field,
                    reason: format!(
                        "the scene sets this for every run (its `{scene_field}`): set it in the \
                         scene file, or in a sweep as `scene.{}`",
                        scene_field.split(' ').next().unwrap_or(scene_field)
                    ),
                });
            }
        }
        Ok(())
    }

    /// Reads a params file's JSON (any subset of `Params`), refusing unknown fields and the
    /// fields the scene owns, and validates it.
    pub fn from_json(text: &str) -> Result<Self, ControllerError> {
        let value: serde_json::Value =
            serde_json::from_str(text).map_err(|e| ControllerError::InvalidParam {
                name: "params",
                reason: format!("not JSON: {e}"),
            })?;
        Self::refuse_scene_fields(&value)?;
        let params: Self =
            serde_json::from_value(value).map_err(|e| ControllerError::InvalidParam {
                name: "params",
                reason: e.to_string(),
            })?;
        params.validate()?;
        Ok(params)
    }

    /// Checks that every number is usable (positive sizes, at least two contour samples,
    /// ordered HSV bounds, 2..=256 histogram bins).
    pub fn validate(&self) -> Result<(), ControllerError> {
        let bad = |name: &'static str, reason: String| {
            Err(ControllerError::InvalidParam { name, reason })
        };
        self.segmentation.sand.validate("segmentation.sand")?;
        self.segmentation.tool.validate("segmentation.tool")?;
        self.segmentation.floor.validate("segmentation.floor")?;
        if !(2..=MAX_CONTOUR_SAMPLES).contains(&self.contour.samples) {
            return bad(
                "contour.samples",
                format!(
                    "need 2..={MAX_CONTOUR_SAMPLES}, got {}",
                    self.contour.samples
                ),
            );
        }
        for (name, side) in [
            (
                "segmentation.sand_kernel_px",
                self.segmentation.sand_kernel_px,
            ),
            (
                "segmentation.tool_kernel_px",
                self.segmentation.tool_kernel_px,
            ),
        ] {
            if side > MAX_KERNEL_PX {
                return bad(name, format!("need 0..={MAX_KERNEL_PX} px, got {side}"));
            }
        }
        if self.tap.footprint_width_px == 0 || self.tap.footprint_height_px == 0 {
            return bad(
                "tap.footprint_*_px",
                "the tool footprint must be at least 1 x 1 px".into(),
            );
        }
        if self.tap.footprint_width_px > MAX_FOOTPRINT_PX
            || self.tap.footprint_height_px > MAX_FOOTPRINT_PX
        {
            return bad(
                "tap.footprint_*_px",
                format!("each side must be at most {MAX_FOOTPRINT_PX} px"),
            );
        }
        check_positive("tap.tie_tolerance", self.tap.tie_tolerance, true)?;
        if let Retap::UnlessGained { gain_grey } = self.tap.retap {
            check_positive("tap.retap.gain_grey", gain_grey, true)?;
        }
        check_positive("tap.readmit_change", self.tap.readmit_change, true)?;
        check_positive(
            "push.tool_motion_threshold_px",
            self.push.tool_motion_threshold_px,
            true,
        )?;
        check_positive(
            "push.contour_change_threshold_px",
            self.push.contour_change_threshold_px,
            true,
        )?;
        check_positive(
            "push.stopped_speed_px_per_image",
            self.push.stopped_speed_px_per_image,
            true,
        )?;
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
        self.termination.validate()?;
        self.servo.validate()?;
        self.policy.validate()?;
        Ok(())
    }
}

/// Most contour samples `N` (the paper's 10; a contour of a 640 x 480 image has at most a few
/// thousand pixels, so more samples only repeat points and cost memory).
pub const MAX_CONTOUR_SAMPLES: usize = 4096;

/// Largest morphology kernel side, px (the defaults are 3-5 px; a kernel the size of the image
/// erases everything and costs seconds per frame).
pub const MAX_KERNEL_PX: u32 = 101;

/// Largest side of the tap footprint, px (the paper's 30 x 40 px; the image is 640 x 480).
pub const MAX_FOOTPRINT_PX: u32 = 480;

/// `Err(InvalidParam)` unless `value` is finite and `> 0` (or `>= 0` when `zero_ok`).
fn check_positive(name: &'static str, value: f64, zero_ok: bool) -> Result<(), ControllerError> {
    let ok = value.is_finite() && (value > 0.0 || (zero_ok && value == 0.0));
    if ok {
        Ok(())
    } else {
        let want = if zero_ok { ">= 0" } else { "> 0" };
        Err(ControllerError::InvalidParam {
            name,
            reason: format!("must be finite and {want}, got {value}"),
        })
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
    /// V median 165-185 (std ~15), the floor S ~145, V ~52 (`shared/real/README.md`). Their
    /// joint histogram has an empty band at S 48-64; sand in the dim image corners and shaded
    /// along the contour goes down to V ~80, hence S <= 55 and V >= 70.
    pub sand: HsvRange,
    /// The blue tool tip: H ~100, S ~255, V ~190 on the real images; the dark-blue floor
    /// (same hue, S ~145, V ~52) is kept out by the saturation and value bounds.
    pub tool: HsvRange,
    /// The sandbox floor and walls (dark blue: H ~99, S ~145, V ~52 on the real images). Only
    /// the triplet extraction uses it: what is neither sand nor floor (the tool, the arm, a
    /// glove) covers the sand, and contour points along it are dropped.
    pub floor: HsvRange,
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
                s_max: 55,
                v_min: 70,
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
            floor: HsvRange {
                h_min: 80,
                h_max: 120,
                s_min: 60,
                s_max: 255,
                v_min: 0,
                v_max: 120,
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
    /// In recordings with the tool in view (triplet extraction), contour points within this
    /// many pixels of what covers the sand (the tool, its shaft; `segmentation.floor`) are
    /// dropped: there the mask's edge is the cover's outline. The testbed's choice.
    pub cover_margin_px: u32,
}

impl Default for ContourParams {
    fn default() -> Self {
        Self {
            samples: 10,
            border_margin_px: 1,
            cover_margin_px: 4,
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
    /// Side of the square kernel that opens the changed-pixel mask (drops texture speckle), px.
    pub open_kernel_px: u32,
    /// Side of the square kernel that then closes it (merges the pieces of one pushed region), px.
    pub close_kernel_px: u32,
    /// Pixels in the tool's bounding box, in either image, grown by this margin, never count as
    /// changed: the tool parks at H in both, but a few pixels apart. px.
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
    /// Triplet extraction: the tool has stopped below this smoothed speed, 1 px per image
    /// (Sect. 5.4.1 step 4); such images are breakpoints and are dropped.
    pub stopped_speed_px_per_image: f64,
    /// How the samples of two contours are paired before `d`, interpolation and the push
    /// strategies.
    pub matching: ContourMatching,
}

/// How the samples of two contours are paired.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ContourMatching {
    /// Reorder one contour to minimise the sum of matched distances (the paper's text,
    /// Sect. 5.4.1 step 6), solved exactly (Hungarian method). The default.
    #[default]
    Assignment,
    /// Pair the samples by rank in `v` (both contours sorted by `v`). On the human triplets this
    /// pairing, not the minimum-sum one, reproduces the paper's `μ(d) = 42 px, σ = 10 px`
    /// (~41 px; the minimum-sum matching gives ~27 px): see `tests/human_triplets_statistics.rs`.
    ByV,
    /// Pair each sample of the reference (current) contour with the nearest sample of the
    /// other, samples of the other may be used more than once (not the paper's). A permutation
    /// must give every desired sample a partner: where a fresh notch lengthens the current
    /// contour, the minimum-sum assignment pairs a notch wall with a desired point far along
    /// it, and the maximum strategy (eq. 14) then pushes along the contour (README "The
    /// paper's letters"). Nearest pairs stay local.
    Nearest,
}

impl Default for PushParams {
    fn default() -> Self {
        Self {
            mean_distance_px: 42.0,
            mean_height_px: 100.0,
            tool_motion_threshold_px: 5.0,
            contour_change_threshold_px: 3.0,
            stopped_speed_px_per_image: 1.0,
            matching: ContourMatching::Assignment,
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
    /// The testbed's addition to eq. 13 (not in the paper): which cells a run's taps have
    /// done with. A tap to the fixed `z*` leaves the sand under the tool at `z*`, so tapping
    /// the same cell again changes nothing until sand comes back onto it; without a memory, a
    /// cell darkened by the shade of a neighbouring heap (which only tapping the heap removes)
    /// is tapped for ever (README "Tapping").
    pub retap: Retap,
    /// A skipped cell is tapped again once its `|Ĩ_k - Ĩ*|` has moved (rule `unless_gained`)
    /// or risen (rule `until_risen`) by more than this many grey levels since its last tap
    /// (a neighbouring tap spread sand onto it).
    pub readmit_change: f64,
}

impl Default for TapParams {
    fn default() -> Self {
        Self {
            footprint_width_px: 30,
            footprint_height_px: 40,
            resample: Resample::Area,
            tie_tolerance: 0.0,
            retap: Retap::UntilRisen,
            readmit_change: 3.0,
        }
    }
}

/// When a tapped cell of `Ĩ` may be tapped again ([`TapParams::retap`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "rule", rename_all = "snake_case", deny_unknown_fields)]
pub enum Retap {
    /// Eq. 13 as the paper writes it: any cell, as often as it differs most.
    Always,
    /// A cell whose last tap did not lower its `|Ĩ_k - Ĩ*|` by `gain_grey` grey levels is
    /// skipped while its difference stays within `readmit_change` of what that tap left. On
    /// `tap_1` it taps 8 distinct cells in 20 taps: a tap that deepens the shade of the walls
    /// around the pressed cell still counts as a gain once a neighbour's tap lightens it.
    UnlessGained {
        /// The least drop of the cell's difference that counts as a gain, grey levels.
        gain_grey: f64,
    },
    /// Every tapped cell is skipped until its `|Ĩ_k - Ĩ*|` has risen by more than
    /// `readmit_change` above what the image right after its last tap showed: the tap left
    /// its sand at `z*`, and only sand brought back (which makes it differ more) gives a
    /// second tap something to press. A difference that falls (a neighbour's tap removed the
    /// shade over it) does not bring it back. The default.
    #[default]
    UntilRisen,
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

impl TerminationParams {
    fn validate(&self) -> Result<(), ControllerError> {
        check_positive(
            "termination.relaxed_max_increase",
            self.relaxed_max_increase,
            true,
        )
    }
}

/// Image-based visual servoing of the tool (Sect. 7.3): the constant speeds of eqs. 17-18 and
/// of the Discussion's yaw law, the waypoint heights and pixels, and when a leg is done or has
/// failed. The paper gives no number here; the defaults are the testbed's, and
/// `Shaper::from_scene` replaces the robot's (speeds, heights, home pixel, mounting) with the
/// scene's `robot` and `camera` sections.
///
/// A leg is reached when the last detected tool centroid is within `reach_threshold_px` of its
/// pixel: keep it above half the distance the tool's image moves between two camera frames
/// (`v̄_xy / 30 Hz` times the pixels per metre, ~1 px at 0.04 m/s and ~1,500 px/m), or the
/// tool hops over the target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServoParams {
    /// `v̄_xy`, the constant norm of the translational velocity of eq. 17, m/s.
    pub speed_xy_m_per_s: f64,
    /// `v̄_z`, the constant vertical speed of eq. 18, m/s.
    pub speed_z_m_per_s: f64,
    /// `ω̄_z`, the constant yaw rate of the Discussion's `ω_z = ω̄_z sign(θ* - θ)`, rad/s.
    pub yaw_rate_rad_per_s: f64,
    /// A pixel waypoint is reached within this distance of the tool centroid, px.
    pub reach_threshold_px: f64,
    /// A height waypoint is reached within this distance of `z*`, m.
    pub height_threshold_m: f64,
    /// A yaw target is reached within this angle of `θ*`, rad.
    pub yaw_threshold_rad: f64,
    /// A leg that has not reached its waypoint after this long fails, s (plant clock).
    pub leg_timeout_s: f64,
    /// The tool not detected for this long stops the arm and fails the action, s. While it is
    /// lost for less, the arm is held still (zero velocity).
    pub tool_lost_timeout_s: f64,
    /// No new camera frame for this long stops the arm and fails the action, s.
    pub camera_timeout_s: f64,
    /// On a plant without a [`crate::plant::Simulation`] (the arm), the pause before each
    /// observation, with the arm stopped, s (plant clock). The paper does not give one; ours:
    /// kinetic sand does not flow once the tool has left it, so the pause only has to outlast
    /// the arm's own oscillation after a stop and the camera's exposure (~0.1 s).
    pub hardware_settle_s: f64,
    /// Home pixel `H` (Fig. 8): where every `I_k` is taken, far from the sand, px.
    pub home_px: [f64; 2],
    /// Tool height at `H`, m above the floor (the scene's `travel_height_m`; the paper's tool
    /// rests at pushing height at `H`).
    pub home_height_m: f64,
    /// Height of the lifts: `U` after a push, and the tap's rise and travel above `T`, m.
    pub travel_height_m: f64,
    /// Tool height on the pushing legs `B -> S -> E`, m.
    pub push_height_m: f64,
    /// Fixed bottom `z*` of a tap (Sect. 7.2), m.
    pub tap_height_m: f64,
    /// Distance from `S` to the approach waypoint `B`, on `S`'s row, on the side away from the
    /// sand, px (at least half the tool's image plus a margin: the 30 x 40 px tool).
    pub approach_distance_px: f64,
    /// Every pixel target (`S`, `E`, `B`, `T`) is kept this far inside the image, px: the tip
    /// must stay wholly in view to be tracked. 24 px is half the diagonal of the tip's image
    /// at pushing height (~37 x 31 px). A learned push starting at `u` ~ 620 put `B` on the
    /// image's edge, and the tool was lost there (issue 13's self-learning runs).
    pub image_margin_px: f64,
    /// Also servo `x, y` to the leg's pixel while lowering (at `B` before a push, onto `T`):
    /// the tool's image at travel height is magnified by perspective, so the pixel reached up
    /// there is off by up to ~20% of its distance to the principal point once the tool is down.
    /// `false`: only `z`, as the paper's lifts.
    pub servo_xy_while_lowering: bool,
    /// Image directions of the robot base axes (the sign convention of eq. 17).
    pub mounting: Mounting,
    /// Base yaw of the tool when it is aligned with base `+x`, rad: `θ*` in the base frame is
    /// the push heading (through the mounting) plus this.
    pub yaw_offset_rad: f64,
    /// The tool looks the same after a half turn (the paper's poker): yaw errors wrap to
    /// `(-π/2, π/2]`.
    pub half_turn_symmetric_tool: bool,
}

impl Default for ServoParams {
    fn default() -> Self {
        Self {
            speed_xy_m_per_s: 0.04,
            speed_z_m_per_s: 0.04,
            yaw_rate_rad_per_s: 0.5,
            reach_threshold_px: 3.0,
            height_threshold_m: 0.001,
            yaw_threshold_rad: 0.05,
            leg_timeout_s: 20.0,
            tool_lost_timeout_s: 0.5,
            camera_timeout_s: 0.5,
            hardware_settle_s: 0.5,
            home_px: [493.0, 280.0],
            home_height_m: 0.07,
            travel_height_m: 0.07,
            push_height_m: 0.002,
            tap_height_m: 0.008,
            approach_distance_px: 40.0,
            image_margin_px: 24.0,
            servo_xy_while_lowering: true,
            mounting: Mounting::paper(),
            yaw_offset_rad: 0.0,
            half_turn_symmetric_tool: true,
        }
    }
}

impl ServoParams {
    /// The fields the scene owns (`params` field, the scene field that sets it): every run
    /// takes them from the scene ([`Self::apply_scene`]), so a params file that sets one is
    /// refused ([`Params::refuse_scene_fields`]) rather than silently overwritten.
    pub const SCENE_FIELDS: [(&'static str, &'static str); 9] = [
        ("servo.speed_xy_m_per_s", "robot.speed_xy_m_per_s"),
        ("servo.speed_z_m_per_s", "robot.speed_z_m_per_s"),
        ("servo.yaw_rate_rad_per_s", "robot.yaw_rate_rad_per_s"),
        ("servo.home_px", "robot.home_px"),
        ("servo.home_height_m", "robot.travel_height_m"),
        ("servo.travel_height_m", "robot.travel_height_m"),
        ("servo.push_height_m", "robot.push_height_m"),
        ("servo.tap_height_m", "robot.tap_height_m"),
        ("servo.mounting", "robot.base_yaw_rad and camera.yaw_rad"),
    ];

    /// Takes the robot's numbers from a scene: speeds, heights and home pixel from `robot`,
    /// and the mounting from the base and camera yaws ([`Mounting::from_yaws`]).
    pub fn apply_scene(
        &mut self,
        robot: &sandservo_scenes::RobotSpec,
        camera: &sandservo_scenes::CameraSpec,
    ) {
        self.speed_xy_m_per_s = robot.speed_xy_m_per_s;
        self.speed_z_m_per_s = robot.speed_z_m_per_s;
        self.yaw_rate_rad_per_s = robot.yaw_rate_rad_per_s;
        self.home_px = robot.home_px;
        self.home_height_m = robot.travel_height_m;
        self.travel_height_m = robot.travel_height_m;
        self.push_height_m = robot.push_height_m;
        self.tap_height_m = robot.tap_height_m;
        self.mounting = Mounting::from_yaws(robot.base_yaw_rad, camera.yaw_rad);
    }

    fn validate(&self) -> Result<(), ControllerError> {
        for (name, value) in [
            ("servo.speed_xy_m_per_s", self.speed_xy_m_per_s),
            ("servo.speed_z_m_per_s", self.speed_z_m_per_s),
            ("servo.yaw_rate_rad_per_s", self.yaw_rate_rad_per_s),
            ("servo.reach_threshold_px", self.reach_threshold_px),
            ("servo.height_threshold_m", self.height_threshold_m),
            ("servo.yaw_threshold_rad", self.yaw_threshold_rad),
            ("servo.leg_timeout_s", self.leg_timeout_s),
            ("servo.tool_lost_timeout_s", self.tool_lost_timeout_s),
            ("servo.camera_timeout_s", self.camera_timeout_s),
        ] {
            check_positive(name, value, false)?;
        }
        for (name, value) in [
            ("servo.hardware_settle_s", self.hardware_settle_s),
            ("servo.home_height_m", self.home_height_m),
            ("servo.travel_height_m", self.travel_height_m),
            ("servo.push_height_m", self.push_height_m),
            ("servo.tap_height_m", self.tap_height_m),
            ("servo.approach_distance_px", self.approach_distance_px),
            ("servo.image_margin_px", self.image_margin_px),
        ] {
            check_positive(name, value, true)?;
        }
        if !(self.home_px.iter().all(|c| c.is_finite()) && self.yaw_offset_rad.is_finite()) {
            return Err(ControllerError::InvalidParam {
                name: "servo.home_px",
                reason: format!(
                    "home pixel and yaw offset must be finite, got {:?} and {}",
                    self.home_px, self.yaw_offset_rad
                ),
            });
        }
        self.mounting.validate()
    }
}

/// The action policies (Sect. 6.3-6.4 and the Discussion, Sect. 8.4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PolicyParams {
    /// How many random clipped ROIs to try before a push is given up, when a draw has no
    /// sand/floor boundary in both images or gives a push shorter than `min_push_length_px`
    /// (Sect. 5.4.2 step 3 is one draw; retrying is the testbed's).
    pub roi_draws: u32,
    /// Matched pairs whose distance is within this of the largest tie for the maximum strategy
    /// (eq. 14: "if it has multiple maxima, we randomly choose one"), px. 0: exact ties.
    pub max_tie_tolerance_px: f64,
    /// A push shorter than this does nothing useful and is not made, px.
    pub min_push_length_px: f64,
    /// Tool orientation of pushes (the Discussion, Sect. 8.4); none in the paper's experiments.
    pub orientation: Orientation,
}

impl Default for PolicyParams {
    fn default() -> Self {
        Self {
            roi_draws: 10,
            max_tie_tolerance_px: 0.0,
            min_push_length_px: 1.0,
            orientation: Orientation::None,
        }
    }
}

impl PolicyParams {
    fn validate(&self) -> Result<(), ControllerError> {
        if self.roi_draws == 0 {
            return Err(ControllerError::InvalidParam {
                name: "policy.roi_draws",
                reason: "must be at least 1".into(),
            });
        }
        check_positive(
            "policy.max_tie_tolerance_px",
            self.max_tie_tolerance_px,
            true,
        )?;
        check_positive("policy.min_push_length_px", self.min_push_length_px, true)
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
