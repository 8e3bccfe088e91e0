//! Waypoint plans (Sect. 7.3, Fig. 8): an action becomes a list of legs, each driving some of
//! `x, y` (by IBVS to a pixel), `z` (to a height) and the yaw.
//!
//! - Push: `H -> B` (`x, y`), lower at `B` (`z`), `B -> S -> E` (`x, y` at pushing height),
//!   lift to `U` (`z` only), `U -> H` (`x, y` and `z`). When `H` is at pushing height (the
//!   paper's set-up) the lowering leg is done at once.
//! - Tap: rise at `H` (`z`), to above `T` (`x, y`), lower onto `T` (`z`), rise (`z`), back to
//!   `H` (`x, y` and `z`).
//! - With [`ServoParams::servo_xy_while_lowering`], the two lowering legs also servo `x, y`
//!   to their pixel (perspective moves the tool's image as it descends).
//!
//! `B`, the approach waypoint, is on `S`'s row on the side away from the sand (Sect. 7.3).
//! Which side that is comes from the image `I_k` when the caller gives its sand mask
//! ([`free_side_u`]: the side of `S`'s row with less sand next to `S`), so that `B` never lies
//! inside the sand even when the near contour asks for a push outwards. Without a mask, a push
//! is assumed to go from the current contour into the sand, so "away from the sand" is against
//! the push: `u_B = u_S - sign(u_E - u_S) · approach_distance_px`; and when such a push runs
//! mostly along `v` (`|Δv| > |Δu|`), `B` is taken straight behind it,
//! `B = S - d · normalise(E - S)`. A push of zero length approaches from the side of `H`. `B`
//! is clipped into the workspace and the image, `servo.image_margin_px` inside its edges.

use std::fmt;

use serde::{Deserialize, Serialize};

use crate::params::ServoParams;
use crate::policy::{Action, clip_point_px, distance_px};
use crate::servo::ServoError;
use crate::vision::Workspace;

/// Which leg of a plan (the paper's waypoint letters in [`fmt::Display`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LegName {
    /// Waiting for a fresh camera frame at `H` (the loop's observation, not a motion).
    Observe,
    /// Bring the tool to `H` before the first observation.
    Home,
    /// Push: `H -> B`.
    ToApproach,
    /// Push: lower to pushing height at `B`.
    LowerAtApproach,
    /// Push: `B -> S`.
    ToStart,
    /// Push: `S -> E`, the push itself.
    Push,
    /// Push: lift from `E` to `U`.
    Lift,
    /// Push: `U -> H`.
    ReturnHome,
    /// Tap: rise at `H`.
    Rise,
    /// Tap: travel to above `T`.
    AboveTap,
    /// Tap: lower onto `T`.
    LowerToTap,
    /// Tap: rise from `T`.
    RiseFromTap,
    /// Tap: back to `H`.
    TapHome,
}

impl fmt::Display for LegName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            LegName::Observe => "observe at H",
            LegName::Home => "to H",
            LegName::ToApproach => "H -> B",
            LegName::LowerAtApproach => "lower at B",
            LegName::ToStart => "B -> S",
            LegName::Push => "S -> E",
            LegName::Lift => "E -> U",
            LegName::ReturnHome => "U -> H",
            LegName::Rise => "rise at H",
            LegName::AboveTap => "to above T",
            LegName::LowerToTap => "lower onto T",
            LegName::RiseFromTap => "rise from T",
            LegName::TapHome => "back to H",
        })
    }
}

/// The yaw goal of a leg.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum YawTarget {
    /// The yaw is not controlled (`ω_z = 0`).
    Free,
    /// `θ*` in the base frame, rad.
    Base {
        /// The target yaw, rad.
        yaw_rad: f64,
    },
    /// Back to the yaw the tool had when the plan started (so every `I_k` shows the tool alike).
    Initial,
}

/// One leg: drive the controlled axes to their goals; the others get zero velocity.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Leg {
    /// Which leg.
    pub name: LegName,
    /// Target pixel of the tool centroid (`x, y` by eq. 17), px; `None`: `v_x = v_y = 0`.
    pub to_px: Option<[f64; 2]>,
    /// Target height `z*` (eq. 18), m; `None`: `v_z = 0`.
    pub to_height_m: Option<f64>,
    /// Yaw goal.
    pub yaw: YawTarget,
}

/// An action as legs, executed in order by the [`Executor`](super::Executor).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// The legs.
    pub legs: Vec<Leg>,
    /// The approach waypoint `B` of a push, px.
    pub approach_px: Option<[f64; 2]>,
}

fn check_finite_px(what: &str, p: [f64; 2]) -> Result<(), ServoError> {
    if p.iter().all(|c| c.is_finite()) {
        Ok(())
    } else {
        Err(ServoError::InvalidPlan {
            reason: format!("{what} {p:?} is not finite"),
        })
    }
}

/// The single-leg plan that brings the tool to `H` at home height.
pub fn home_plan(params: &ServoParams) -> Plan {
    Plan {
        legs: vec![Leg {
            name: LegName::Home,
            to_px: Some(params.home_px),
            to_height_m: Some(params.home_height_m),
            yaw: YawTarget::Free,
        }],
        approach_px: None,
    }
}

/// The plan of an action (see the module doc). `size_px = [w, h]` is the image size, for
/// clipping `B`.
pub fn plan_action(
    params: &ServoParams,
    workspace: &Workspace,
    size_px: [u32; 2],
    action: &Action,
    sand_mask: Option<&image::GrayImage>,
) -> Result<Plan, ServoError> {
    match *action {
        Action::Push {
            start_px,
            end_px,
            theta_rad,
        } => {
            let free_side =
                sand_mask.and_then(|m| free_side_u(m, start_px, params.approach_distance_px));
            push_plan(
                params, workspace, size_px, start_px, end_px, theta_rad, free_side,
            )
        }
        Action::Tap { at_px } => tap_plan(params, at_px),
    }
}

/// The base-frame yaw `θ*` that points the tool along the image angle `theta_image_rad`
/// (`[sin θ, cos θ]` in `(u, v)`, as in [`Action::Push`]), through the mounting, plus
/// `yaw_offset_rad`.
pub fn base_yaw_rad(params: &ServoParams, theta_image_rad: f64) -> f64 {
    let (s, c) = theta_image_rad.sin_cos();
    let b = params.mounting.image_to_base([s, c]);
    b[1].atan2(b[0]) + params.yaw_offset_rad
}

/// The side (`-1`: towards smaller `u`, `+1`: larger `u`) of `S`'s row with less sand within
/// `reach_px` of `S` in `sand_mask` (non-zero = sand); `None` when both sides hold as much.
pub fn free_side_u(sand_mask: &image::GrayImage, start_px: [f64; 2], reach_px: f64) -> Option<f64> {
    let (w, h) = sand_mask.dimensions();
    if w == 0 || h == 0 || !start_px.iter().all(|v| v.is_finite()) {
        return None;
    }
    let v = (start_px[1].round().max(0.0) as u32).min(h - 1);
    let u0 = start_px[0].round();
    let count = |sign: f64| {
        (1..=reach_px.max(1.0) as i64)
            .map(|k| u0 + sign * k as f64)
            .filter(|u| *u >= 0.0 && *u < f64::from(w))
            .filter(|u| sand_mask.get_pixel(*u as u32, v)[0] > 0)
            .count()
    };
    let (left, right) = (count(-1.0), count(1.0));
    match left.cmp(&right) {
        std::cmp::Ordering::Less => Some(-1.0),
        std::cmp::Ordering::Greater => Some(1.0),
        std::cmp::Ordering::Equal => None,
    }
}

/// The approach waypoint `B` (module doc), before clipping; `free_side` is [`free_side_u`] of
/// the current image when known.
pub fn approach_px(
    params: &ServoParams,
    start_px: [f64; 2],
    end_px: [f64; 2],
    free_side: Option<f64>,
) -> [f64; 2] {
    let d = params.approach_distance_px;
    if let Some(side) = free_side {
        return [start_px[0] + side.signum() * d, start_px[1]];
    }
    let (du, dv) = (end_px[0] - start_px[0], end_px[1] - start_px[1]);
    let len = distance_px(start_px, end_px);
    if len > 0.0 && dv.abs() > du.abs() {
        return [start_px[0] - d * du / len, start_px[1] - d * dv / len];
    }
    let to_home_u = params.home_px[0] - start_px[0];
    let side = if du != 0.0 {
        -du.signum()
    } else if to_home_u != 0.0 {
        to_home_u.signum()
    } else {
        1.0
    };
    [start_px[0] + side * d, start_px[1]]
}

fn push_plan(
    params: &ServoParams,
    workspace: &Workspace,
    size_px: [u32; 2],
    start_px: [f64; 2],
    end_px: [f64; 2],
    theta_rad: Option<(f64, f64)>,
    free_side: Option<f64>,
) -> Result<Plan, ServoError> {
    check_finite_px("push start S", start_px)?;
    check_finite_px("push end E", end_px)?;
    let b = clip_point_px(
        approach_px(params, start_px, end_px, free_side),
        workspace,
        size_px,
        params.image_margin_px,
    );
    let (yaw_start, yaw_end) = match theta_rad {
        Some((a, e)) if a.is_finite() && e.is_finite() => (
            YawTarget::Base {
                yaw_rad: base_yaw_rad(params, a),
            },
            YawTarget::Base {
                yaw_rad: base_yaw_rad(params, e),
            },
        ),
        Some(t) => {
            return Err(ServoError::InvalidPlan {
                reason: format!("push orientation {t:?} is not finite"),
            });
        }
        None => (YawTarget::Free, YawTarget::Free),
    };
    let lower_xy = params.servo_xy_while_lowering.then_some(b);
    let restore = if theta_rad.is_some() {
        YawTarget::Initial
    } else {
        YawTarget::Free
    };
    let leg = |name, to_px, to_height_m, yaw| Leg {
        name,
        to_px,
        to_height_m,
        yaw,
    };
    Ok(Plan {
        legs: vec![
            leg(LegName::ToApproach, Some(b), None, yaw_start),
            leg(
                LegName::LowerAtApproach,
                lower_xy,
                Some(params.push_height_m),
                yaw_start,
            ),
            leg(LegName::ToStart, Some(start_px), None, yaw_start),
            leg(LegName::Push, Some(end_px), None, yaw_end),
            leg(
                LegName::Lift,
                None,
                Some(params.travel_height_m),
                YawTarget::Free,
            ),
            leg(
                LegName::ReturnHome,
                Some(params.home_px),
                Some(params.home_height_m),
                restore,
            ),
        ],
        approach_px: Some(b),
    })
}

fn tap_plan(params: &ServoParams, at_px: [f64; 2]) -> Result<Plan, ServoError> {
    check_finite_px("tap pixel T", at_px)?;
    let leg = |name, to_px, to_height_m| Leg {
        name,
        to_px,
        to_height_m,
        yaw: YawTarget::Free,
    };
    Ok(Plan {
        legs: vec![
            leg(LegName::Rise, None, Some(params.travel_height_m)),
            leg(LegName::AboveTap, Some(at_px), None),
            leg(
                LegName::LowerToTap,
                params.servo_xy_while_lowering.then_some(at_px),
                Some(params.tap_height_m),
            ),
            leg(LegName::RiseFromTap, None, Some(params.travel_height_m)),
            leg(
                LegName::TapHome,
                Some(params.home_px),
                Some(params.home_height_m),
            ),
        ],
        approach_px: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn approach_takes_the_side_of_the_row_without_sand() {
        let p = ServoParams::default();
        // Sand on the right of u = 200 on every row.
        let mask = image::GrayImage::from_fn(400, 300, |u, _| {
            image::Luma([if u > 200 { 255 } else { 0 }])
        });
        assert_eq!(free_side_u(&mask, [200.0, 150.0], 40.0), Some(-1.0));
        // Even for a push outwards (towards -u), B stays out of the sand.
        let b = approach_px(
            &p,
            [200.0, 150.0],
            [160.0, 150.0],
            free_side_u(&mask, [200.0, 150.0], 40.0),
        );
        assert!(b[0] < 200.0 && (b[1] - 150.0).abs() < 1e-12, "{b:?}");
        let empty = image::GrayImage::new(400, 300);
        assert_eq!(free_side_u(&empty, [200.0, 150.0], 40.0), None);
    }

    #[test]
    fn approach_is_on_the_start_row_away_from_the_push() {
        let p = ServoParams::default();
        // Sand on the left, push towards -u: B is to the right of S, on its row.
        let b = approach_px(&p, [200.0, 150.0], [160.0, 140.0], None);
        assert!((b[0] - 240.0).abs() < 1e-12 && (b[1] - 150.0).abs() < 1e-12);
        // Mostly along v: straight behind the push.
        let b = approach_px(&p, [200.0, 150.0], [200.0, 100.0], None);
        assert!((b[0] - 200.0).abs() < 1e-12 && (b[1] - 190.0).abs() < 1e-12);
    }

    #[test]
    fn push_plan_orders_the_papers_waypoints() {
        let p = ServoParams::default();
        let a = Action::Push {
            start_px: [200.0, 150.0],
            end_px: [160.0, 150.0],
            theta_rad: None,
        };
        let plan = plan_action(&p, &Workspace::whole_image(), [640, 480], &a, None).expect("plan");
        let names: Vec<LegName> = plan.legs.iter().map(|l| l.name).collect();
        assert_eq!(
            names,
            [
                LegName::ToApproach,
                LegName::LowerAtApproach,
                LegName::ToStart,
                LegName::Push,
                LegName::Lift,
                LegName::ReturnHome
            ]
        );
        // Only z on the lift, only x, y on the pushing legs.
        assert!(plan.legs[4].to_px.is_none() && plan.legs[4].to_height_m.is_some());
        assert!(plan.legs[3].to_height_m.is_none());
    }
}
