//! The two control laws of the paper (Sect. 7.3, eqs. 17-18) and the Discussion's yaw law, as
//! pure functions of the measured and desired values, and the camera/robot [`Mounting`] that
//! turns an image-space error into a base-frame velocity.

use serde::{Deserialize, Serialize};

use crate::error::{ControllerError, Result};

/// How the robot base frame sits in the image: the image directions (unit `[u, v]` vectors) of
/// the base `+x` and `+y` axes. The camera looks straight down, so the image plane is parallel
/// to the base `xy` plane and a base-frame velocity `[v_x, v_y]` moves the tool's image along
/// `v_x base_x_in_image + v_y base_y_in_image` (times the pixels-per-metre scale, which eq. 17
/// folds into the constant speed).
///
/// The paper's mounting (Fig. 7, eq. 17: `v_x = -(u* - u)`, `v_y = v* - v`) is base `x` along
/// image `-u` and base `y` along image `+v`: [`Mounting::paper`], the default.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mounting {
    /// Image direction `[u, v]` of the base `+x` axis (unit vector).
    pub base_x_in_image: [f64; 2],
    /// Image direction `[u, v]` of the base `+y` axis (unit vector).
    pub base_y_in_image: [f64; 2],
}

impl Default for Mounting {
    fn default() -> Self {
        Self::paper()
    }
}

impl Mounting {
    /// The paper's mounting: base `x` along image `-u`, base `y` along image `+v` (eq. 17).
    pub const fn paper() -> Self {
        Self {
            base_x_in_image: [-1.0, 0.0],
            base_y_in_image: [0.0, 1.0],
        }
    }

    /// The mounting of a base of world yaw `base_yaw_rad` seen by a top-down camera of world
    /// yaw `camera_yaw_rad`, with the scene conventions (`sandservo_scenes::RobotSpec` and
    /// `CameraSpec`): base `x` along world `(cos β, sin β)`; image `u` along world
    /// `(cos γ, sin γ)` and `v` along `(sin γ, -cos γ)` (yaw 0: `u = +x`, `v = -y`). With
    /// `δ = β - γ`, base `x` is image `[cos δ, -sin δ]` and base `y` is `[-sin δ, -cos δ]`;
    /// `β = π, γ = 0` gives [`Mounting::paper`].
    pub fn from_yaws(base_yaw_rad: f64, camera_yaw_rad: f64) -> Self {
        let (s, c) = (base_yaw_rad - camera_yaw_rad).sin_cos();
        Self {
            base_x_in_image: [c, -s],
            base_y_in_image: [-s, -c],
        }
    }

    /// Checks that both axes are finite, of unit length (within 1e-6) and orthogonal.
    pub fn validate(&self) -> Result<()> {
        let [x, y] = [self.base_x_in_image, self.base_y_in_image];
        let norm = |a: [f64; 2]| (a[0] * a[0] + a[1] * a[1]).sqrt();
        let ok = x.iter().chain(&y).all(|c| c.is_finite())
            && (norm(x) - 1.0).abs() < MOUNTING_TOLERANCE
            && (norm(y) - 1.0).abs() < MOUNTING_TOLERANCE
            && (x[0] * y[0] + x[1] * y[1]).abs() < MOUNTING_TOLERANCE;
        if ok {
            Ok(())
        } else {
            Err(ControllerError::InvalidParam {
                name: "servo.mounting",
                reason: format!("base axes must be orthonormal image directions, got {self:?}"),
            })
        }
    }

    /// An image-space vector `[du, dv]` expressed in the base frame `[x, y]` (same length).
    pub fn image_to_base(&self, image: [f64; 2]) -> [f64; 2] {
        let [x, y] = [self.base_x_in_image, self.base_y_in_image];
        [
            image[0] * x[0] + image[1] * x[1],
            image[0] * y[0] + image[1] * y[1],
        ]
    }

    /// A base-frame vector `[x, y]` expressed in the image `[du, dv]` (same length).
    pub fn base_to_image(&self, base: [f64; 2]) -> [f64; 2] {
        let [x, y] = [self.base_x_in_image, self.base_y_in_image];
        [
            base[0] * x[0] + base[1] * y[0],
            base[0] * x[1] + base[1] * y[1],
        ]
    }
}

/// Tolerance on the unit length and orthogonality of a [`Mounting`]'s axes.
const MOUNTING_TOLERANCE: f64 = 1e-6;

/// Eq. 17: `[v_x, v_y] = v̄_xy · normalise(M [u* - u, v* - v])`, m/s, where `M` is the
/// [`Mounting`] (the paper's gives `[-(u* - u), v* - v]`). Zero when the tool is already at the
/// target pixel; `None` when an input is not finite.
pub fn xy_velocity(
    tool_px: [f64; 2],
    target_px: [f64; 2],
    speed_m_per_s: f64,
    mounting: &Mounting,
) -> Option<[f64; 2]> {
    let error_px = [target_px[0] - tool_px[0], target_px[1] - tool_px[1]];
    let base = mounting.image_to_base(error_px);
    let norm = (base[0] * base[0] + base[1] * base[1]).sqrt();
    if !(norm.is_finite() && speed_m_per_s.is_finite()) {
        return None;
    }
    if norm == 0.0 {
        return Some([0.0, 0.0]);
    }
    Some([
        speed_m_per_s * base[0] / norm,
        speed_m_per_s * base[1] / norm,
    ])
}

/// Eq. 18: `v_z = v̄_z sign(z* - z)`, m/s (zero when `z = z*`); `None` when not finite.
pub fn z_velocity(height_m: f64, target_height_m: f64, speed_m_per_s: f64) -> Option<f64> {
    let v = speed_m_per_s * sign(target_height_m - height_m);
    v.is_finite().then_some(v)
}

/// The Discussion's yaw law `ω_z = ω̄_z sign(θ* - θ)`, rad/s, with the angle error wrapped to
/// `(-π, π]` (or to `(-π/2, π/2]` when the tool is symmetric under a half turn, so it never
/// turns more than a quarter turn). `None` when not finite.
pub fn yaw_rate(
    yaw_rad: f64,
    target_yaw_rad: f64,
    rate_rad_per_s: f64,
    half_turn_symmetric: bool,
) -> Option<f64> {
    let w = rate_rad_per_s * sign(yaw_error_rad(yaw_rad, target_yaw_rad, half_turn_symmetric));
    w.is_finite().then_some(w)
}

/// `θ* - θ` wrapped to `(-π, π]`, or to `(-π/2, π/2]` for a half-turn-symmetric tool.
pub fn yaw_error_rad(yaw_rad: f64, target_yaw_rad: f64, half_turn_symmetric: bool) -> f64 {
    let period = if half_turn_symmetric {
        std::f64::consts::PI
    } else {
        std::f64::consts::TAU
    };
    let half = period / 2.0;
    let mut e = (target_yaw_rad - yaw_rad).rem_euclid(period);
    if e > half {
        e -= period;
    }
    e
}

/// `sign(x)` with `sign(0) = 0` (NaN stays NaN).
fn sign(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        x * 0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_mounting_is_eq_17() {
        let m = Mounting::paper();
        let v = xy_velocity([100.0, 100.0], [130.0, 140.0], 0.05, &m).expect("finite");
        // [-(u* - u), v* - v] = [-30, 40], normalised and scaled.
        assert!((v[0] + 0.03).abs() < 1e-12 && (v[1] - 0.04).abs() < 1e-12);
        let from_yaws = Mounting::from_yaws(std::f64::consts::PI, 0.0);
        for (a, b) in from_yaws
            .base_x_in_image
            .iter()
            .chain(&from_yaws.base_y_in_image)
            .zip(m.base_x_in_image.iter().chain(&m.base_y_in_image))
        {
            assert!((a - b).abs() < 1e-12);
        }
        from_yaws.validate().expect("orthonormal");
    }

    #[test]
    fn base_and_image_are_inverse() {
        let m = Mounting::from_yaws(0.7, -0.2);
        let b = m.image_to_base(m.base_to_image([0.3, -1.2]));
        assert!((b[0] - 0.3).abs() < 1e-12 && (b[1] + 1.2).abs() < 1e-12);
    }

    #[test]
    fn sign_laws() {
        assert_eq!(z_velocity(0.01, 0.05, 0.02), Some(0.02));
        assert_eq!(z_velocity(0.06, 0.05, 0.02), Some(-0.02));
        assert_eq!(z_velocity(f64::NAN, 0.05, 0.02), None);
        let half = std::f64::consts::FRAC_PI_2;
        // 170 degrees away: the short way round for a symmetric tool is -10 degrees.
        let e = yaw_error_rad(0.0, 170f64.to_radians(), true);
        assert!((e + 10f64.to_radians()).abs() < 1e-12);
        assert!(yaw_error_rad(0.0, 170f64.to_radians(), false) > half);
        assert_eq!(yaw_rate(0.0, 0.3, 1.0, true), Some(1.0));
    }
}
