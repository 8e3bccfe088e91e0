//! The tap-controlled feature `Ĩ` and the tap target (paper Sect. 4.2 and 5.3, eq. 13).
//!
//! `Ĩ` is the grey image resampled to `⌊w / w_TCP⌋ x ⌊h / h_TCP⌋` cells (21 x 12 for a 640 x 480
//! image and the 30 x 40 px tool), each cell about the size of the tool's image when it touches
//! the sand. The default resampling is OpenCV `INTER_AREA`: a cell is the mean grey level of the
//! pixels it covers (a box filter, which is linear). `INTER_LINEAR` is available for
//! comparison; at a 30x reduction it interpolates only ~4 pixels per cell. Cell values are kept
//! as `f32`, so cells rarely tie by rounding.
//!
//! The tap goes to the cell where `|Ĩ_k - Ĩ*|` is largest, a random one among ties (within
//! `tap.tie_tolerance`), among the cells whose centre lies in the workspace. Eq. 13 writes the
//! pixel as `diag(w_TCP, h_TCP)` times the cell index, i.e. the cell's top-left corner; here the
//! target is the cell's centre, which is where the tool must land to cover the cell.

use image::GrayImage;
use opencv::core::{self, Mat, Size};
use opencv::imgproc;
use opencv::prelude::*;
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::cv;
use crate::error::{ControllerError, Result};
use crate::params::{Resample, TapParams};
use crate::vision::workspace::Workspace;

/// `Ĩ`: an image resampled to cells of the tool's footprint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TapImage {
    /// Number of cells along `u`.
    pub cols: usize,
    /// Number of cells along `v`.
    pub rows: usize,
    /// Width of one cell in the original image, px (`w / cols`, close to `w_TCP`).
    pub cell_width_px: f64,
    /// Height of one cell in the original image, px (`h / rows`, close to `h_TCP`).
    pub cell_height_px: f64,
    /// Mean grey level (0..=255) per cell, row-major.
    pub values: Vec<f32>,
    /// Cells the tool covers (its tip, shaft and arm; row-major; empty: none known). Their
    /// grey level is the tool's, not the sand's: the tool sits at the home pixel in `I_k` and
    /// `I*` only to within the servo's tolerance, so without this the largest `|Ĩ_k - Ĩ*|`
    /// can be the tool's own outline.
    #[serde(default)]
    pub covered: Vec<bool>,
    /// Cells with sand in them (row-major; empty: not known, every cell counts as sand). A
    /// tap to `z*` on bare floor touches nothing, so a cell bare in both images is no tap
    /// target (the tool's shadow and pose still make such cells differ).
    #[serde(default)]
    pub sand: Vec<bool>,
}

impl TapImage {
    /// The value of cell `(col, row)`, if it exists.
    pub fn at(&self, col: usize, row: usize) -> Option<f32> {
        (col < self.cols && row < self.rows)
            .then(|| self.values.get(row * self.cols + col).copied())
            .flatten()
    }

    /// Centre `[u, v]` of cell `(col, row)` in the original image, px.
    pub fn cell_center_px(&self, col: usize, row: usize) -> [f64; 2] {
        [
            (col as f64 + 0.5) * self.cell_width_px,
            (row as f64 + 0.5) * self.cell_height_px,
        ]
    }

    /// `|Ĩ_a - Ĩ_b|` at cell `i` (row-major), grey levels.
    pub fn difference_at(&self, other: &TapImage, i: usize) -> Option<f64> {
        Some(f64::from(
            (self.values.get(i)? - other.values.get(i)?).abs(),
        ))
    }

    /// Whether cell `i` (row-major) is covered by the tool here.
    pub fn is_covered(&self, i: usize) -> bool {
        self.covered.get(i).copied().unwrap_or(false)
    }

    /// Whether cell `i` (row-major) holds sand here (true when not known).
    pub fn has_sand(&self, i: usize) -> bool {
        self.sand.get(i).copied().unwrap_or(true)
    }

    /// `||Ĩ_a - Ĩ_b||` (Euclidean, grey levels) over the cells the tool covers in neither
    /// image: the tap term of the Discussion's automatic action selection.
    pub fn distance(&self, other: &TapImage) -> Result<f64> {
        self.check_same(other)?;
        Ok(self
            .values
            .iter()
            .zip(&other.values)
            .enumerate()
            .filter(|(i, _)| !self.is_covered(*i) && !other.is_covered(*i))
            .map(|(_, (a, b))| f64::from(a - b).powi(2))
            .sum::<f64>()
            .sqrt())
    }

    fn check_same(&self, other: &TapImage) -> Result<()> {
        if (self.cols, self.rows) != (other.cols, other.rows) {
            let s = |t: &TapImage| [t.cols as u32, t.rows as u32];
            return Err(ControllerError::SizeMismatch {
                what: "tap feature (cells)",
                current_px: s(self),
                desired_px: s(other),
            });
        }
        Ok(())
    }
}

/// Resamples a grey image to `Ĩ` (see the module doc).
pub fn resample_for_tap(grey: &GrayImage, params: &TapParams) -> Result<TapImage> {
    let mat = cv::gray_mat("tap feature", grey)?;
    resample_mat(&mat, params)
}

pub(crate) fn resample_mat(
    grey: &(impl MatTraitConst + core::ToInputArray),
    params: &TapParams,
) -> Result<TapImage> {
    let (w, h) = (grey.cols(), grey.rows());
    if w <= 0 || h <= 0 {
        return Err(ControllerError::EmptyImage {
            what: "tap feature",
        });
    }
    let fw = i32::try_from(params.footprint_width_px.max(1)).unwrap_or(i32::MAX);
    let fh = i32::try_from(params.footprint_height_px.max(1)).unwrap_or(i32::MAX);
    let cols = (w / fw).max(1);
    let rows = (h / fh).max(1);
    let mut f = Mat::default();
    grey.convert_to(&mut f, core::CV_32F, 1.0, 0.0)?;
    let interpolation = match params.resample {
        Resample::Area => imgproc::INTER_AREA,
        Resample::Linear => imgproc::INTER_LINEAR,
    };
    let mut small = Mat::default();
    imgproc::resize(
        &f,
        &mut small,
        Size::new(cols, rows),
        0.0,
        0.0,
        interpolation,
    )?;
    let values = small.data_typed::<f32>()?.to_vec();
    Ok(TapImage {
        cols: cols as usize,
        rows: rows as usize,
        cell_width_px: f64::from(w) / f64::from(cols),
        cell_height_px: f64::from(h) / f64::from(rows),
        values,
        covered: Vec::new(),
        sand: Vec::new(),
    })
}

/// Share of a cell the tool must cover to take it out of the tap feature (1 %: a few pixels of
/// the tool's outline already move its mean grey level by more than the sand's texture).
const COVERED_SHARE: f32 = 0.01;

/// Share of a cell the sand must fill for the cell to hold sand (1 %, as for the tool: a
/// strip of sand along the contour is what a tap there spreads).
const SAND_SHARE: f32 = 0.01;

/// Marks the cells of `tap` that `cover` (255 = covered, the image's size) touches.
pub(crate) fn mark_covered(tap: &mut TapImage, cover: &Mat) -> Result<()> {
    tap.covered = cells_over(tap, cover, COVERED_SHARE)?;
    Ok(())
}

/// Marks the cells of `tap` that hold sand in `sand` (255 = sand, the image's size).
pub(crate) fn mark_sand(tap: &mut TapImage, sand: &Mat) -> Result<()> {
    tap.sand = cells_over(tap, sand, SAND_SHARE)?;
    Ok(())
}

/// Whether more than `share` of each cell of `tap` is set in `mask` (255 = set).
fn cells_over(tap: &TapImage, mask: &Mat, share: f32) -> Result<Vec<bool>> {
    let mut f = Mat::default();
    mask.convert_to(&mut f, core::CV_32F, 1.0 / 255.0, 0.0)?;
    let mut small = Mat::default();
    imgproc::resize(
        &f,
        &mut small,
        Size::new(
            i32::try_from(tap.cols).unwrap_or(1),
            i32::try_from(tap.rows).unwrap_or(1),
        ),
        0.0,
        0.0,
        imgproc::INTER_AREA,
    )?;
    Ok(small
        .data_typed::<f32>()?
        .iter()
        .map(|v| *v > share)
        .collect())
}

/// Where to tap.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TapTarget {
    /// The chosen cell `[col, row]` of `Ĩ`.
    pub cell: [usize; 2],
    /// Its row-major index.
    #[serde(default)]
    pub index: usize,
    /// Centre `[u, v]` of that cell in the image, px: the tap pixel `T`.
    pub at_px: [f64; 2],
    /// `|Ĩ_k - Ĩ*|` at that cell, grey levels.
    pub difference: f64,
    /// How many cells tied for the largest difference (the choice among them is random).
    pub ties: usize,
}

/// The tap target (eq. 13): the cell of largest `|Ĩ_k - Ĩ*|` whose centre lies in the
/// workspace, that the tool covers in neither image and that holds sand in one of them, a
/// random one of the ties. Cells `i`
/// with `skip[i]` are left out (see [`crate::policy::TapMemory`]); `skip` may be shorter
/// than the cells (the rest are kept).
pub fn tap_target<R: Rng + ?Sized>(
    current: &TapImage,
    desired: &TapImage,
    workspace: &Workspace,
    tie_tolerance: f64,
    skip: &[bool],
    rng: &mut R,
) -> Result<TapTarget> {
    current.check_same(desired)?;
    let mut cells: Vec<(usize, usize, f64)> = Vec::new();
    let mut bare = false;
    for row in 0..current.rows {
        for col in 0..current.cols {
            let i = row * current.cols + col;
            if !workspace.contains(current.cell_center_px(col, row))
                || current.is_covered(i)
                || desired.is_covered(i)
                || skip.get(i).copied().unwrap_or(false)
            {
                continue;
            }
            if !(current.has_sand(i) || desired.has_sand(i)) {
                bare = true;
                continue;
            }
            let d = f64::from((current.values[i] - desired.values[i]).abs());
            cells.push((col, row, d));
        }
    }
    let max = cells.iter().map(|c| c.2).fold(f64::NEG_INFINITY, f64::max);
    if cells.is_empty() && bare {
        return Err(ControllerError::NoSand { what: "tap target" });
    }
    if cells.is_empty() || !max.is_finite() {
        return Err(ControllerError::OutsideWorkspace { what: "tap target" });
    }
    let tol = if tie_tolerance.is_finite() {
        tie_tolerance.max(0.0)
    } else {
        0.0
    };
    let ties: Vec<&(usize, usize, f64)> = cells.iter().filter(|c| c.2 >= max - tol).collect();
    let &(col, row, difference) = ties[rng.random_range(0..ties.len())];
    Ok(TapTarget {
        index: row * current.cols + col,
        cell: [col, row],
        at_px: current.cell_center_px(col, row),
        difference,
        ties: ties.len(),
    })
}
