//! How far a predicted after-contour lands from the real one (issue 38's metric, exactly):
//! both polylines resampled every 2 px (broken where consecutive points are more than 60 px
//! apart), the prediction clipped to the real contours' bounding box grown by 10 px, both kept
//! within 40 px of the push segment extended 20 px ahead, and the two directed mean
//! nearest-point distances averaged (each side's kept points to the nearest of all the other
//! side's points). And the two baselines it is read against: identity
//! (nothing moves) and a swept footprint.

use super::cases::PushCase;

/// Resampling step, px.
pub const STEP_PX: f64 = 2.0;
/// A polyline is broken where consecutive points are farther apart than this, px.
pub const BREAK_PX: f64 = 60.0;
/// The prediction is clipped to the real contours' bounding box grown by this, px.
pub const CLIP_MARGIN_PX: f64 = 10.0;
/// Points farther than this from the (extended) push segment are not scored, px.
pub const NEAR_PUSH_PX: f64 = 40.0;
/// The push segment is extended this far beyond `end_px`, px.
pub const AHEAD_PX: f64 = 20.0;
/// The footprint baseline's tool width, px.
pub const FOOTPRINT_WIDTH_PX: f64 = 50.0;
/// The footprint baseline's face, ahead of the tip's centroid, px.
pub const FOOTPRINT_FACE_PX: f64 = 20.0;

/// `points` resampled every [`STEP_PX`] (at most): the polyline is split into pieces where
/// consecutive points are more than [`BREAK_PX`] apart; each segment of a piece, `d` px long,
/// is cut into `max(1, ceil(d / 2))` equal parts whose starts are kept, and each piece's last
/// point closes it. (This is the resampling the published baseline figures were made with;
/// walking the arc length 2 px at a time instead moves the footprint's p90 by 2 px.)
pub fn resample(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut out = Vec::new();
    let mut piece_start = 0;
    for i in 1..=points.len() {
        let broken = i == points.len() || dist(points[i - 1], points[i]) > BREAK_PX;
        if broken {
            let piece = &points[piece_start..i];
            for w in piece.windows(2) {
                let (a, b) = (w[0], w[1]);
                let parts = ((dist(a, b) / STEP_PX).ceil() as usize).max(1);
                for k in 0..parts {
                    let t = k as f64 / parts as f64;
                    out.push([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]);
                }
            }
            if let Some(last) = piece.last() {
                out.push(*last);
            }
            piece_start = i;
        }
    }
    out
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Distance from `p` to the segment `a`-`b`, px.
fn dist_to_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (du, dv) = (b[0] - a[0], b[1] - a[1]);
    let l2 = du * du + dv * dv;
    let t = if l2 > 0.0 {
        (((p[0] - a[0]) * du + (p[1] - a[1]) * dv) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    dist(p, [a[0] + t * du, a[1] + t * dv])
}

/// The push segment scored around: `start_px` to `end_px` extended [`AHEAD_PX`] ahead.
fn push_segment(case: &PushCase) -> ([f64; 2], [f64; 2]) {
    let d = case.direction();
    (
        case.start_px,
        [
            case.end_px[0] + AHEAD_PX * d[0],
            case.end_px[1] + AHEAD_PX * d[1],
        ],
    )
}

/// Mean over `from` of the distance to the nearest point of `to`, px.
fn directed_mean(from: &[[f64; 2]], to: &[[f64; 2]]) -> f64 {
    let sum: f64 = from
        .iter()
        .map(|p| {
            to.iter()
                .map(|q| dist(*p, *q))
                .fold(f64::INFINITY, f64::min)
        })
        .sum();
    sum / from.len() as f64
}

/// What the metric kept and found for one case.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Score {
    /// The error, px: the mean of the two directed means.
    pub error_px: f64,
    /// Real points scored.
    pub real_points: usize,
    /// Predicted points scored.
    pub predicted_points: usize,
    /// Mean distance from a real point to the nearest predicted one, px.
    pub real_to_predicted_px: f64,
    /// Mean distance from a predicted point to the nearest real one, px.
    pub predicted_to_real_px: f64,
}

/// The metric for one case: a simulated after-contour `simulated_px` (a polyline, px) against
/// the case's real one, clipped to the real contours' bounding box grown by
/// [`CLIP_MARGIN_PX`] first. `None` when the case has no after-contour or either side keeps
/// no point near the push (then the prediction says nothing about it).
pub fn score(case: &PushCase, simulated_px: &[[f64; 2]]) -> Option<Score> {
    score_with(case, simulated_px, true)
}

/// The metric for a baseline's prediction: as [`score`] but not clipped (the clip is for the
/// simulated edge, which runs on beyond the real contours; the published baseline figures are
/// unclipped: clipped, the footprint's p90 would read 24.5 px instead of 29.1).
pub fn score_baseline(case: &PushCase, predicted_px: &[[f64; 2]]) -> Option<Score> {
    score_with(case, predicted_px, false)
}

fn score_with(case: &PushCase, predicted_px: &[[f64; 2]], clip: bool) -> Option<Score> {
    let after = case.after_px.as_deref()?;
    let (a, b) = push_segment(case);
    let near = |p: &[f64; 2]| dist_to_segment(*p, a, b) <= NEAR_PUSH_PX;
    let mut bbox = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for p in case.before_px.iter().chain(after) {
        bbox = [
            bbox[0].min(p[0]),
            bbox[1].min(p[1]),
            bbox[2].max(p[0]),
            bbox[3].max(p[1]),
        ];
    }
    let m = CLIP_MARGIN_PX;
    let in_box = |p: &[f64; 2]| {
        p[0] >= bbox[0] - m && p[0] <= bbox[2] + m && p[1] >= bbox[1] - m && p[1] <= bbox[3] + m
    };
    let real = resample(after);
    let predicted: Vec<[f64; 2]> = resample(predicted_px)
        .into_iter()
        .filter(|p| !clip || in_box(p))
        .collect();
    // Each side's points near the push, measured to every point of the other side.
    let real_kept: Vec<[f64; 2]> = real.iter().copied().filter(near).collect();
    let predicted_kept: Vec<[f64; 2]> = predicted.iter().copied().filter(near).collect();
    if real_kept.is_empty() || predicted_kept.is_empty() {
        return None;
    }
    let real_to_predicted_px = directed_mean(&real_kept, &predicted);
    let predicted_to_real_px = directed_mean(&predicted_kept, &real);
    Some(Score {
        error_px: 0.5 * (real_to_predicted_px + predicted_to_real_px),
        real_points: real_kept.len(),
        predicted_points: predicted_kept.len(),
        real_to_predicted_px,
        predicted_to_real_px,
    })
}

/// The identity baseline: nothing moves (the after-contour is the before-contour).
pub fn identity(case: &PushCase) -> Vec<[f64; 2]> {
    case.before_px.clone()
}

/// The swept-footprint baseline: a tool [`FOOTPRINT_WIDTH_PX`] wide whose face runs
/// [`FOOTPRINT_FACE_PX`] ahead of the tip's centroid sweeps from `start_px` to `end_px`; every
/// point of the resampled before-contour inside the swept rectangle is moved along the push
/// onto the face at the end (its place across the push kept).
pub fn footprint(case: &PushCase) -> Vec<[f64; 2]> {
    let d = case.direction();
    let n = [-d[1], d[0]];
    let half = FOOTPRINT_WIDTH_PX / 2.0;
    let face_end = case.length_px() + FOOTPRINT_FACE_PX;
    resample(&case.before_px)
        .iter()
        .map(|p| {
            let rel = [p[0] - case.start_px[0], p[1] - case.start_px[1]];
            let along = rel[0] * d[0] + rel[1] * d[1];
            let across = rel[0] * n[0] + rel[1] * n[1];
            if across.abs() <= half && (0.0..=face_end).contains(&along) {
                [
                    case.start_px[0] + face_end * d[0] + across * n[0],
                    case.start_px[1] + face_end * d[1] + across * n[1],
                ]
            } else {
                *p
            }
        })
        .collect()
}

/// Mean, median and 90th percentile (linear interpolation between order statistics, as
/// NumPy's default) of `values`; `None` when empty.
pub fn summary(values: &[f64]) -> Option<Summary> {
    if values.is_empty() {
        return None;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let q = |p: f64| {
        let x = p * (v.len() - 1) as f64;
        let (i, f) = (x.floor() as usize, x - x.floor());
        let j = (i + 1).min(v.len() - 1);
        v[i] + f * (v[j] - v[i])
    };
    Some(Summary {
        n: v.len(),
        mean: v.iter().sum::<f64>() / v.len() as f64,
        median: q(0.5),
        p90: q(0.9),
    })
}

/// Mean, median, 90th percentile of a set of errors.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Summary {
    /// How many values.
    pub n: usize,
    /// Mean, px.
    pub mean: f64,
    /// Median, px.
    pub median: f64,
    /// 90th percentile, px.
    pub p90: f64,
}
