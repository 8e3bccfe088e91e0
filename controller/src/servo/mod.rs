//! Image-based visual servoing of the tool (paper Sect. 7.3 and the Discussion, Sect. 8.4):
//! the control laws, the waypoint plans of a push and a tap, and the executor that runs a plan
//! on a [`Plant`](crate::plant::Plant).
//!
//! The tool is driven in the image: `[v_x, v_y] = v̄_xy · normalise([-(u* - u), v* - v])`
//! (eq. 17, the sign convention is the camera/robot [`Mounting`]), `v_z = v̄_z sign(z* - z)`
//! (eq. 18) on the measured height, and, when a push carries an orientation,
//! `ω_z = ω̄_z sign(θ* - θ)`. Constant speeds, no asymptotic convergence: a waypoint is reached
//! within a threshold ([`ServoParams`](crate::params::ServoParams)). A push runs
//! `H -> B -> S -> E -> U -> H`, a tap `H -> up -> above T -> T -> up -> H` ([`plan`]); the
//! [`Executor`] sends one command per control period from the latest tool detection and
//! stops the arm on any failure ([`ServoError`]).

pub use executor::{ExecutionReport, Executor, LegReport, ServoError};
pub use law::{Mounting, xy_velocity, yaw_error_rad, yaw_rate, z_velocity};
pub use plan::{Leg, LegName, Plan, YawTarget, approach_px, base_yaw_rad, home_plan, plan_action};

mod executor;
mod law;
pub mod plan;
