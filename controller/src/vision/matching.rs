//! Contour matching, the distance `d` and height `Δv` between contours, and the near contour
//! `x^P⋆` (paper Sect. 5.4.1 step 6, eqs. after 11, and eq. 12).
//!
//! Matching reorders the samples of one contour so that the sum of the distances between
//! matched pairs is minimal (Sect. 5.4.1: "we do this by reordering the points in `x^P_n`, so
//! that the sum of distances between matched pixel pairs is minimal"). That is the linear
//! assignment problem, solved exactly by the Hungarian method in `O(N^3)` (for `N = 10`, about
//! a thousand operations instead of the `10! = 3,628,800` orderings).

use serde::{Deserialize, Serialize};

use crate::error::{ControllerError, Result};
use crate::params::ContourMatching;
use crate::vision::contour::Contour;

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// The exact minimum-cost perfect assignment of a square cost matrix (row-major, `n x n`): the
/// column assigned to each row. Hungarian method with potentials (Kuhn-Munkres, `O(n^3)`).
///
/// Costs must be finite; ties are broken deterministically (lowest column index first).
pub fn assignment(cost: &[f64], n: usize) -> Result<Vec<usize>> {
    if cost.len() != n * n || cost.iter().any(|c| !c.is_finite()) {
        return Err(ControllerError::InvalidParam {
            name: "cost",
            reason: format!("need {n} x {n} finite costs, got {}", cost.len()),
        });
    }
    if n == 0 {
        return Ok(Vec::new());
    }
    // 1-based arrays; index 0 is the virtual column of the classic formulation.
    let mut u = vec![0.0; n + 1];
    let mut v = vec![0.0; n + 1];
    let mut p = vec![0usize; n + 1]; // p[j]: row matched to column j
    let mut way = vec![0usize; n + 1];
    for i in 1..=n {
        p[0] = i;
        let mut j0 = 0;
        let mut minv = vec![f64::INFINITY; n + 1];
        let mut used = vec![false; n + 1];
        loop {
            used[j0] = true;
            let i0 = p[j0];
            let mut delta = f64::INFINITY;
            let mut j1 = 0;
            for j in 1..=n {
                if used[j] {
                    continue;
                }
                let cur = cost[(i0 - 1) * n + (j - 1)] - u[i0] - v[j];
                if cur < minv[j] {
                    minv[j] = cur;
                    way[j] = j0;
                }
                if minv[j] < delta {
                    delta = minv[j];
                    j1 = j;
                }
            }
            for j in 0..=n {
                if used[j] {
                    u[p[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if p[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            p[j0] = p[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut row_to_col = vec![0usize; n];
    for j in 1..=n {
        if p[j] > 0 {
            row_to_col[p[j] - 1] = j - 1;
        }
    }
    Ok(row_to_col)
}

fn check_pair(reference: &Contour, other: &Contour) -> Result<()> {
    reference.check("reference contour")?;
    other.check("other contour")?;
    if reference.len() != other.len() {
        return Err(ControllerError::ContourLengthMismatch {
            current: reference.len(),
            desired: other.len(),
        });
    }
    Ok(())
}

/// `other`, reordered so that its sample `i` is matched to `reference`'s sample `i` and the sum
/// of the matched distances is minimal. The result does not depend on `other`'s order (up to
/// exact ties between orderings of equal cost).
pub fn match_contours(reference: &Contour, other: &Contour) -> Result<Contour> {
    check_pair(reference, other)?;
    let n = reference.len();
    let mut cost = Vec::with_capacity(n * n);
    for a in &reference.points_px {
        for b in &other.points_px {
            cost.push(dist(*a, *b));
        }
    }
    let cols = assignment(&cost, n)?;
    Ok(Contour::new(
        cols.iter().map(|&j| other.points_px[j]).collect(),
    ))
}

/// `other`, reordered so that its sample `i` is paired with `reference`'s sample `i`, by the
/// chosen method: [`match_contours`] for [`ContourMatching::Assignment`], rank in `v`
/// (ties by `u`) for [`ContourMatching::ByV`], or the nearest sample of `other` (the first of
/// equally near ones; a sample may be taken more than once) for [`ContourMatching::Nearest`].
pub fn pair_contours(
    reference: &Contour,
    other: &Contour,
    matching: ContourMatching,
) -> Result<Contour> {
    match matching {
        ContourMatching::Assignment => match_contours(reference, other),
        ContourMatching::ByV => {
            check_pair(reference, other)?;
            let by_v = |c: &Contour| {
                let mut idx: Vec<usize> = (0..c.len()).collect();
                idx.sort_by(|&i, &j| {
                    let (a, b) = (c.points_px[i], c.points_px[j]);
                    a[1].total_cmp(&b[1])
                        .then(a[0].total_cmp(&b[0]))
                        .then(i.cmp(&j))
                });
                idx
            };
            let (r, o) = (by_v(reference), by_v(other));
            let mut out = vec![[0.0; 2]; reference.len()];
            for (ri, oi) in r.into_iter().zip(o) {
                out[ri] = other.points_px[oi];
            }
            Ok(Contour::new(out))
        }
        ContourMatching::Nearest => {
            check_pair(reference, other)?;
            let nearest = |p: &[f64; 2]| {
                other
                    .points_px
                    .iter()
                    .copied()
                    .fold((f64::INFINITY, *p), |(best, q), o| {
                        let d = dist(*p, o);
                        if d < best { (d, o) } else { (best, q) }
                    })
                    .1
            };
            Ok(Contour::new(
                reference.points_px.iter().map(nearest).collect(),
            ))
        }
    }
}

/// `d(x_m, x_n)`: the mean distance between the samples of two contours paired by index
/// (Sect. 5.4.1, first metric), px. Match them first ([`match_contours`]) for the paper's `d`.
pub fn mean_pair_distance_px(a: &Contour, b: &Contour) -> Result<f64> {
    check_pair(a, b)?;
    let sum: f64 = a
        .points_px
        .iter()
        .zip(&b.points_px)
        .map(|(p, q)| dist(*p, *q))
        .sum();
    Ok(sum / a.len() as f64)
}

/// The paper's `d` between two contours in any order: the mean matched distance after
/// [`match_contours`], px.
pub fn matched_distance_px(a: &Contour, b: &Contour) -> Result<f64> {
    mean_pair_distance_px(a, &match_contours(a, b)?)
}

/// `Δv(x_m, x_n)`: the height of the smallest box enclosing both contours (Sect. 5.4.1,
/// second metric), px.
pub fn joint_height_px(a: &Contour, b: &Contour) -> Result<f64> {
    a.check("first contour")?;
    b.check("second contour")?;
    let vs = a.points_px.iter().chain(&b.points_px).map(|p| p[1]);
    let (lo, hi) = vs.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    Ok(hi - lo)
}

/// The near contour and what it was computed from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NearContour {
    /// `x^P*`, reordered so that sample `i` is matched to sample `i` of the current contour.
    pub desired_matched_px: Contour,
    /// `x^P⋆` (eq. 12), sample `i` paired with sample `i` of the current contour.
    pub near_px: Contour,
    /// `d(x^P_k, x^P*)` after matching, px.
    pub distance_px: f64,
    /// Whether the desired contour was scaled down (`d > μ(d)`).
    pub scaled: bool,
}

/// Contour interpolation (Sect. 5.4.2 step 5, eq. 12): pair `desired` with `current`
/// ([`pair_contours`]), then `x^P⋆ = x^P*` if `d <= μ(d)`, else
/// `x^P_k + μ(d)/d (x^P* - x^P_k)`, so that `d(x^P_k, x^P⋆) = min(d, μ(d))`.
/// `mean_distance_px` is `μ(d)`.
pub fn near_contour(
    current: &Contour,
    desired: &Contour,
    mean_distance_px: f64,
    matching: ContourMatching,
) -> Result<NearContour> {
    if !(mean_distance_px.is_finite() && mean_distance_px > 0.0) {
        return Err(ControllerError::InvalidParam {
            name: "push.mean_distance_px",
            reason: format!("must be finite and > 0, got {mean_distance_px}"),
        });
    }
    let matched = pair_contours(current, desired, matching)?;
    let d = mean_pair_distance_px(current, &matched)?;
    let (near, scaled) = if d <= mean_distance_px {
        (matched.clone(), false)
    } else {
        let s = mean_distance_px / d;
        let pts = current
            .points_px
            .iter()
            .zip(&matched.points_px)
            .map(|(k, t)| [k[0] + s * (t[0] - k[0]), k[1] + s * (t[1] - k[1])])
            .collect();
        (Contour::new(pts), true)
    };
    Ok(NearContour {
        desired_matched_px: matched,
        near_px: near,
        distance_px: d,
        scaled,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute(cost: &[f64], n: usize) -> f64 {
        fn rec(cost: &[f64], n: usize, row: usize, used: &mut Vec<bool>) -> f64 {
            if row == n {
                return 0.0;
            }
            let mut best = f64::INFINITY;
            for j in 0..n {
                if !used[j] {
                    used[j] = true;
                    best = best.min(cost[row * n + j] + rec(cost, n, row + 1, used));
                    used[j] = false;
                }
            }
            best
        }
        rec(cost, n, 0, &mut vec![false; n])
    }

    #[test]
    fn hungarian_is_optimal_on_small_random_matrices() {
        let mut state = 12345u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 33) as f64) / f64::from(u32::MAX)
        };
        for n in 1..=7 {
            for _ in 0..20 {
                let cost: Vec<f64> = (0..n * n).map(|_| (next() * 100.0).floor()).collect();
                let a = assignment(&cost, n).expect("square");
                let mut seen = vec![false; n];
                for &j in &a {
                    assert!(!seen[j], "a permutation");
                    seen[j] = true;
                }
                let total: f64 = a.iter().enumerate().map(|(i, &j)| cost[i * n + j]).sum();
                assert!((total - brute(&cost, n)).abs() < 1e-9);
            }
        }
    }
}
