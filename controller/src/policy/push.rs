//! The push strategies (Sect. 6.4.3, eqs. 14-16) on the local features of Sect. 5.4.2, and the
//! tool orientation of the Discussion (Sect. 8.4).

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::error::{ControllerError, Result};
use crate::params::PolicyParams;
use crate::policy::action::{Action, distance_px};
use crate::vision::{Contour, Frame, PushFeatures, Vision};
use sandservo_scenes::PushStrategy;

/// How pushes orient the tool (the Discussion, Sect. 8.4). Orientations are image angles
/// `θ = atan2(Δu, Δv)` ([`Action::Push`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Orientation {
    /// The yaw is not controlled (the paper's experiments).
    #[default]
    None,
    /// `θ_k = θ⋆ = atan2(u⋆ - u_k, v⋆ - v_k)`: the tool along the push.
    AlongPush,
    /// From the contour normals: at the farthest pair for the maximum strategy, the mean of all
    /// `N` normals of each contour for the average strategy (a circular mean, so that angles
    /// around `±π` do not cancel). The learned strategy has no normals and uses the push
    /// direction.
    #[cfg_attr(feature = "clap", value(name = "normals"))]
    ContourNormals,
}

/// The learned strategy's network (eq. 16): current contour `x^P_k` and near contour `x^P⋆`
/// (sample `i` paired with sample `i`, `N` each) to `p = [u_S, v_S, u_E, v_E]`, px. The network
/// comes with the learning issue; anything implementing this trait can be plugged in.
pub trait PushModel {
    /// Predicts a push from the paired samples, px.
    fn predict(&self, current: &[[f64; 2]], near: &[[f64; 2]]) -> Result<[f64; 4]>;
}

/// The farthest matched pair (eq. 14).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FarthestPair {
    /// The pair's index `j`.
    pub index: usize,
    /// `(u_{j,k}, v_{j,k})`, the start pixel, px.
    pub start_px: [f64; 2],
    /// `(u_{j,⋆}, v_{j,⋆})`, the end pixel, px.
    pub end_px: [f64; 2],
    /// The pair's distance, px.
    pub distance_px: f64,
    /// How many pairs tied for the largest distance (the choice among them is random).
    pub ties: usize,
}

fn check_paired(current: &Contour, near: &Contour) -> Result<()> {
    for (what, c) in [("current contour", current), ("near contour", near)] {
        if c.is_empty() || c.points_px.iter().flatten().any(|x| !x.is_finite()) {
            return Err(ControllerError::BadContour { what });
        }
    }
    if current.len() != near.len() {
        return Err(ControllerError::ContourLengthMismatch {
            current: current.len(),
            desired: near.len(),
        });
    }
    Ok(())
}

/// The maximum strategy (eq. 14): the pair `j` of `x^P_k` and `x^P⋆` (paired by index) farthest
/// apart; pairs within `tie_tolerance_px` of the largest tie, and one of them is drawn from
/// `rng`.
pub fn farthest_pair<R: Rng + ?Sized>(
    current: &Contour,
    near: &Contour,
    tie_tolerance_px: f64,
    rng: &mut R,
) -> Result<FarthestPair> {
    check_paired(current, near)?;
    let d: Vec<f64> = current
        .points_px
        .iter()
        .zip(&near.points_px)
        .map(|(a, b)| distance_px(*a, *b))
        .collect();
    let max = d.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let tol = tie_tolerance_px.max(0.0);
    let ties: Vec<usize> = (0..d.len()).filter(|&i| d[i] >= max - tol).collect();
    let index = ties[rng.random_range(0..ties.len())];
    Ok(FarthestPair {
        index,
        start_px: current.points_px[index],
        end_px: near.points_px[index],
        distance_px: d[index],
        ties: ties.len(),
    })
}

/// The average strategy (eq. 15): from the centroid of `x^P_k` to the centroid of `x^P⋆`, px.
pub fn centroid_push(current: &Contour, near: &Contour) -> Result<([f64; 2], [f64; 2])> {
    check_paired(current, near)?;
    match (current.centroid_px(), near.centroid_px()) {
        (Some(s), Some(e)) => Ok((s, e)),
        _ => Err(ControllerError::BadContour {
            what: "push contours",
        }),
    }
}

/// The image angle `atan2(Δu, Δv)` of the direction from `from_px` to `to_px`, rad.
pub fn direction_rad(from_px: [f64; 2], to_px: [f64; 2]) -> f64 {
    (to_px[0] - from_px[0]).atan2(to_px[1] - from_px[1])
}

/// The unit normal of a contour at sample `i` (tangent from the neighbouring samples, one-sided
/// at the ends), oriented so that it points along `toward` (`[du, dv]`). `None` when the
/// tangent has no length.
pub fn contour_normal(contour: &Contour, i: usize, toward: [f64; 2]) -> Option<[f64; 2]> {
    let pts = &contour.points_px;
    if pts.len() < 2 || i >= pts.len() {
        return None;
    }
    let (a, b) = (pts[i.saturating_sub(1)], pts[(i + 1).min(pts.len() - 1)]);
    let t = [b[0] - a[0], b[1] - a[1]];
    let len = (t[0] * t[0] + t[1] * t[1]).sqrt();
    if !(len.is_finite() && len > 0.0) {
        return None;
    }
    let mut n = [-t[1] / len, t[0] / len];
    if n[0] * toward[0] + n[1] * toward[1] < 0.0 {
        n = [-n[0], -n[1]];
    }
    Some(n)
}

/// `n(u, v, x^P)` of the Discussion as an image angle `atan2(n_u, n_v)`, rad.
fn normal_rad(contour: &Contour, i: usize, toward: [f64; 2]) -> Option<f64> {
    contour_normal(contour, i, toward).map(|n| n[0].atan2(n[1]))
}

/// The circular mean of the normals of all samples, as an image angle, rad.
fn mean_normal_rad(contour: &Contour, toward: [f64; 2]) -> Option<f64> {
    let (mut su, mut sv) = (0.0, 0.0);
    for i in 0..contour.len() {
        let n = contour_normal(contour, i, toward)?;
        su += n[0];
        sv += n[1];
    }
    (su * su + sv * sv > 0.0).then(|| su.atan2(sv))
}

/// A push decided by a strategy, with what it was computed from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PushChoice {
    /// The push.
    pub action: Action,
    /// The strategy that made it.
    pub strategy: PushStrategy,
    /// The local features it was computed from (ROI, clipped ROI, `x^P_k`, `x^P⋆`).
    pub features: PushFeatures,
    /// The farthest pair, for the maximum strategy.
    pub farthest: Option<FarthestPair>,
    /// Clipped-ROI draws used (1 unless a draw had no usable boundary or a too-short push).
    pub draws: u32,
}

/// What the push policy found.
#[derive(Debug, Clone, PartialEq)]
pub enum PushOutcome {
    /// A push to make.
    Push(Box<PushChoice>),
    /// Nothing to push, and why.
    Nothing {
        /// Why.
        reason: String,
    },
}

/// The push policy: local features, then a strategy, then the orientation.
pub struct PushPolicy {
    params: PolicyParams,
    model: Option<Box<dyn PushModel>>,
}

impl std::fmt::Debug for PushPolicy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PushPolicy")
            .field("params", &self.params)
            .field("model", &self.model.as_ref().map(|_| "loaded"))
            .finish()
    }
}

impl PushPolicy {
    /// A policy with these parameters and no learned model.
    pub fn new(params: PolicyParams) -> Self {
        Self {
            params,
            model: None,
        }
    }

    /// Loads the learned strategy's network.
    pub fn with_model(mut self, model: Box<dyn PushModel>) -> Self {
        self.model = Some(model);
        self
    }

    /// Whether the learned strategy can run.
    pub fn has_model(&self) -> bool {
        self.model.is_some()
    }

    /// The parameters.
    pub fn params(&self) -> &PolicyParams {
        &self.params
    }

    /// Decides a push (Sect. 5.4.2 then the strategy): draws a clipped ROI, takes the contours
    /// and the near contour there, applies `strategy`, orients the tool. A draw without a
    /// sand/floor boundary in both images, or giving a push shorter than
    /// `policy.min_push_length_px`, is redrawn, up to `policy.roi_draws` times.
    /// [`PushStrategy::Learned`] without a model is [`ControllerError::NoPushModel`].
    pub fn decide<R: Rng + ?Sized>(
        &self,
        strategy: PushStrategy,
        vision: &Vision,
        current: &Frame,
        desired: &Frame,
        rng: &mut R,
    ) -> Result<PushOutcome> {
        if strategy == PushStrategy::Learned && self.model.is_none() {
            return Err(ControllerError::NoPushModel);
        }
        let mut last_reason = String::new();
        for draw in 1..=self.params.roi_draws {
            let features = match vision.push_features(current, desired, rng) {
                Ok(Some(f)) => f,
                Ok(None) => {
                    return Ok(PushOutcome::Nothing {
                        reason: "no region of |I_k - I*| is large enough (nothing changed)".into(),
                    });
                }
                Err(e @ (ControllerError::NoBoundary { .. } | ControllerError::NoSand { .. })) => {
                    last_reason = e.to_string();
                    continue;
                }
                Err(e) => return Err(e),
            };
            let choice = self.strategy_push(strategy, features, draw, rng)?;
            let length_px = choice.action.length_px();
            if length_px < self.params.min_push_length_px {
                last_reason = format!(
                    "push of {length_px:.2} px is shorter than policy.min_push_length_px = {}",
                    self.params.min_push_length_px
                );
                continue;
            }
            return Ok(PushOutcome::Push(Box::new(choice)));
        }
        Ok(PushOutcome::Nothing {
            reason: format!(
                "no usable clipped ROI in {} draws (last: {last_reason})",
                self.params.roi_draws
            ),
        })
    }

    /// Applies a strategy and the orientation option to given features (no ROI draw).
    pub fn strategy_push<R: Rng + ?Sized>(
        &self,
        strategy: PushStrategy,
        features: PushFeatures,
        draws: u32,
        rng: &mut R,
    ) -> Result<PushChoice> {
        let current = &features.current;
        let near = &features.near.near_px;
        let orientation = self.params.orientation;
        let (start_px, end_px, farthest, normals) = match strategy {
            PushStrategy::Max => {
                let f = farthest_pair(current, near, self.params.max_tie_tolerance_px, rng)?;
                let toward = [f.end_px[0] - f.start_px[0], f.end_px[1] - f.start_px[1]];
                let normals =
                    normal_rad(current, f.index, toward).zip(normal_rad(near, f.index, toward));
                (f.start_px, f.end_px, Some(f), normals)
            }
            PushStrategy::Average => {
                let (s, e) = centroid_push(current, near)?;
                let toward = [e[0] - s[0], e[1] - s[1]];
                let normals = mean_normal_rad(current, toward).zip(mean_normal_rad(near, toward));
                (s, e, None, normals)
            }
            PushStrategy::Learned => {
                let model = self.model.as_ref().ok_or(ControllerError::NoPushModel)?;
                check_paired(current, near)?;
                let p = model.predict(&current.points_px, &near.points_px)?;
                if !p.iter().all(|c| c.is_finite()) {
                    return Err(ControllerError::PushModel(format!(
                        "non-finite prediction {p:?}"
                    )));
                }
                ([p[0], p[1]], [p[2], p[3]], None, None)
            }
        };
        let along = direction_rad(start_px, end_px);
        let theta_rad = match orientation {
            Orientation::None => None,
            Orientation::AlongPush => Some((along, along)),
            Orientation::ContourNormals => Some(normals.unwrap_or((along, along))),
        };
        Ok(PushChoice {
            action: Action::Push {
                start_px,
                end_px,
                theta_rad,
            },
            strategy,
            features,
            farthest,
            draws,
        })
    }
}
