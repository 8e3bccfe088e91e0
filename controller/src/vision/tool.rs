//! Tool detection: the centroid of the largest blue blob (paper Sect. 5.4.1 step 2: "the
//! centroid of a blue blob, segmented in the HSV space").

use std::fmt;

use opencv::core;
use opencv::prelude::*;
use serde::{Deserialize, Serialize};

use crate::cv;
use crate::error::Result;
use crate::vision::roi::Roi;

/// The detected tool tip.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ToolBlob {
    /// Centroid `[u, v]` of the blob, px: the tool position `(u, v)` of the IBVS law.
    pub centroid_px: [f64; 2],
    /// Blob area, px.
    pub area_px: u32,
    /// Bounding box of the blob.
    pub bbox: Roi,
}

/// Why the tool was not found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "reason", rename_all = "snake_case")]
pub enum ToolNotVisible {
    /// No pixel has the tool's colour (occluded, out of view, or thresholds off).
    NoBluePixels,
    /// Blue pixels exist but the largest blob is below the area threshold (mostly occluded,
    /// or only specks of blue).
    TooSmall {
        /// Area of the largest blue blob, px.
        largest_area_px: u32,
        /// The threshold, px (`segmentation.min_tool_area_px`).
        min_area_px: u32,
    },
}

impl fmt::Display for ToolNotVisible {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ToolNotVisible::NoBluePixels => write!(f, "no pixel has the tool's colour"),
            ToolNotVisible::TooSmall {
                largest_area_px,
                min_area_px,
            } => write!(
                f,
                "largest blue blob has {largest_area_px} px, fewer than {min_area_px}"
            ),
        }
    }
}

/// The result of tool detection: the blob, or why there is none.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ToolDetection {
    /// The tool tip is visible.
    Visible(ToolBlob),
    /// It is not.
    NotVisible(ToolNotVisible),
}

impl ToolDetection {
    /// The tool centroid `[u, v]`, px, when visible.
    pub fn centroid_px(&self) -> Option<[f64; 2]> {
        match self {
            ToolDetection::Visible(b) => Some(b.centroid_px),
            ToolDetection::NotVisible(_) => None,
        }
    }

    /// The blob, when visible.
    pub fn blob(&self) -> Option<&ToolBlob> {
        match self {
            ToolDetection::Visible(b) => Some(b),
            ToolDetection::NotVisible(_) => None,
        }
    }
}

/// Tool detection on a tool mask (`Mat`, 8-bit, 255 = blue).
pub(crate) fn detect_in_mask(
    mask: &(impl MatTraitConst + core::ToInputArray),
    min_area_px: u32,
) -> Result<ToolDetection> {
    let Some(blob) = cv::largest_blob(mask)? else {
        return Ok(ToolDetection::NotVisible(ToolNotVisible::NoBluePixels));
    };
    let area_px = u32::try_from(blob.area_px).unwrap_or(0);
    if area_px < min_area_px {
        return Ok(ToolDetection::NotVisible(ToolNotVisible::TooSmall {
            largest_area_px: area_px,
            min_area_px,
        }));
    }
    let to_u32 = |x: i32| u32::try_from(x).unwrap_or(0);
    Ok(ToolDetection::Visible(ToolBlob {
        centroid_px: blob.centroid_px,
        area_px,
        bbox: Roi::new(
            to_u32(blob.u_px),
            to_u32(blob.v_px),
            to_u32(blob.width_px),
            to_u32(blob.height_px),
        ),
    }))
}
