//! The push dataset's statistics (paper Sect. 5.4.1): the mean matched distance `d` between the
//! contours of a triplet and the mean height `Δv` of their bounding box, which set the push
//! policy's `μ(d)` (42 px) and `μ(Δv)` (100 px), and how far the stored pushes move the tool.

use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::params::ContourMatching;
use crate::vision::{
    Contour, joint_height_px, matched_distance_px, mean_pair_distance_px, pair_contours,
};

/// Mean and standard deviation (population) of a sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeanStd {
    /// Mean.
    pub mean: f64,
    /// Standard deviation.
    pub std: f64,
}

impl MeanStd {
    /// Of `xs` (`None` when empty).
    pub fn of(xs: &[f64]) -> Option<MeanStd> {
        if xs.is_empty() {
            return None;
        }
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        Some(MeanStd {
            mean,
            std: var.sqrt(),
        })
    }
}

/// What [`dataset_stats`] measures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetStats {
    /// Triplets.
    pub triplets: usize,
    /// `d` with the minimum-sum matching (the paper's text), px.
    pub d_matched_px: MeanStd,
    /// `d` with the samples paired by rank in `v` (what reproduces the paper's 42 px), px.
    pub d_by_v_px: MeanStd,
    /// `Δv`, the height of both contours' bounding box, px.
    pub dv_px: MeanStd,
    /// The shortest push `|E - S|`, px (`None` without actions).
    pub shortest_push_px: Option<f64>,
}

/// The statistics of `pairs` (contour before, after) and their `actions` (`[u_S, v_S, u_E,
/// v_E]`; may be empty). Errors on an empty dataset or contours of different sizes.
pub fn dataset_stats(pairs: &[(Contour, Contour)], actions: &[[f64; 4]]) -> Result<DatasetStats> {
    let mut d = Vec::with_capacity(pairs.len());
    let mut d_by_v = Vec::with_capacity(pairs.len());
    let mut dv = Vec::with_capacity(pairs.len());
    for (before, after) in pairs {
        d.push(matched_distance_px(before, after)?);
        let by_v = pair_contours(before, after, ContourMatching::ByV)?;
        d_by_v.push(mean_pair_distance_px(before, &by_v)?);
        dv.push(joint_height_px(before, after)?);
    }
    let empty = || crate::error::ControllerError::InvalidParam {
        name: "dataset",
        reason: "no triplets".into(),
    };
    Ok(DatasetStats {
        triplets: pairs.len(),
        d_matched_px: MeanStd::of(&d).ok_or_else(empty)?,
        d_by_v_px: MeanStd::of(&d_by_v).ok_or_else(empty)?,
        dv_px: MeanStd::of(&dv).ok_or_else(empty)?,
        shortest_push_px: actions
            .iter()
            .map(|a| (a[2] - a[0]).hypot(a[3] - a[1]))
            .reduce(f64::min),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shifted_contour_is_its_shift_away() {
        let before = Contour::new((0..10).map(|i| [100.0, f64::from(i) * 10.0]).collect());
        let after = Contour::new((0..10).map(|i| [70.0, f64::from(i) * 10.0]).collect());
        let s = dataset_stats(&[(before, after)], &[[0.0, 0.0, 3.0, 4.0]]).expect("stats");
        assert!((s.d_matched_px.mean - 30.0).abs() < 1e-9, "{s:?}");
        assert!((s.d_by_v_px.mean - 30.0).abs() < 1e-9);
        assert!((s.dv_px.mean - 90.0).abs() < 1e-9);
        assert_eq!(s.shortest_push_px, Some(5.0));
        assert!(dataset_stats(&[], &[]).is_err(), "empty dataset");
    }
}
