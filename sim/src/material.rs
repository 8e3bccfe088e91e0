//! Kinetic sand as coarse-grained cohesive spheres, and the solver settings that keep
//! millimetre grains stiff.
//!
//! Kinetic sand is 98% sand and 2% silicone oil: grains stick to each other through liquid
//! bridges and to nothing else, so the material keeps whatever shape it is pushed into
//! (plastic), holds near-vertical walls a few centimetres high and is flattened by tapping.
//! Each simulated grain stands for many real ones. Three ingredients give that behaviour:
//! - Coulomb friction between grains, with rotations locked (rolling resistance: free spheres
//!   roll away from any slope steeper than a few degrees; angular damping does not stop them);
//! - cohesion between grains only, of fixed strength while touching, fading to zero at a small
//!   gap, re-formed on every new contact (bridges break and re-form, which makes the flow ductile);
//! - stiff contacts (`length_unit` about the grain diameter and a contact natural frequency of
//!   480 Hz) so that cohesion does not sink grains into each other;
//! - a fresh bed consolidated under damping, so that its bridges form without flinging grains.

use crate::error::{SimError, invalid};
use sandservo_scenes::MaterialSpec;

/// Standard gravity, m/s^2.
pub const GRAVITY_M_PER_S2: f64 = 9.81;

/// Grain-level material of the kinetic sand, validated.
#[derive(Debug, Clone, PartialEq)]
pub struct SandMaterial {
    /// Grain radius `r`, metres.
    pub grain_radius_m: f64,
    /// Grain density, kg/m^3.
    pub grain_density_kg_per_m3: f64,
    /// Coulomb friction coefficient (grain-grain, grain-box, grain-tool).
    pub friction: f64,
    /// Granular Bond number `Bo = F_c / (m g)` (default 16, see `MaterialSpec::bond_number`).
    pub bond_number: f64,
    /// Bridge rupture gap as a fraction of `r` (cohesion fades linearly to zero at this gap).
    pub cohesion_gap_ratio: f64,
    /// Cohesion on or off.
    pub cohesion: bool,
}

impl SandMaterial {
    /// Validates a scene's material section.
    pub fn from_spec(spec: &MaterialSpec) -> Result<Self, SimError> {
        let m = SandMaterial {
            grain_radius_m: spec.grain_radius_m,
            grain_density_kg_per_m3: spec.grain_density_kg_per_m3,
            friction: spec.friction,
            bond_number: spec.bond_number,
            cohesion_gap_ratio: spec.cohesion_gap_ratio,
            cohesion: spec.cohesion,
        };
        m.validate()?;
        Ok(m)
    }

    /// Checks every field's domain.
    pub fn validate(&self) -> Result<(), SimError> {
        let pos = |f: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(invalid(f, format!("must be finite and > 0, got {v}")))
            }
        };
        let nonneg = |f: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(invalid(f, format!("must be finite and >= 0, got {v}")))
            }
        };
        pos("material.grain_radius_m", self.grain_radius_m)?;
        pos(
            "material.grain_density_kg_per_m3",
            self.grain_density_kg_per_m3,
        )?;
        nonneg("material.friction", self.friction)?;
        nonneg("material.bond_number", self.bond_number)?;
        nonneg("material.cohesion_gap_ratio", self.cohesion_gap_ratio)?;
        Ok(())
    }

    /// Mass of one grain, kg.
    pub fn grain_mass_kg(&self) -> f64 {
        4.0 / 3.0
            * std::f64::consts::PI
            * self.grain_radius_m.powi(3)
            * self.grain_density_kg_per_m3
    }

    /// Cohesive force between two touching grains, newtons (`Bo m g`; 0 when cohesion is off).
    pub fn cohesion_force_n(&self) -> f64 {
        if self.cohesion {
            self.bond_number * self.grain_mass_kg() * GRAVITY_M_PER_S2
        } else {
            0.0
        }
    }

    /// Surface gap at which a bridge breaks, metres.
    pub fn cohesion_gap_m(&self) -> f64 {
        self.cohesion_gap_ratio * self.grain_radius_m
    }
}

/// Solver and speed settings of the simulator (not material properties).
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    /// Physics time step, seconds. 1/120 s: the tool command runs at 100 Hz and is held
    /// (zero-order) across steps; stiff mm contacts need the short step.
    pub dt_s: f64,
    /// Solver iterations per step. 6: resting overlaps are held by the contact stiffness
    /// ([`SimConfig::contact_natural_frequency_hz`]); with the Bond-16 cohesion, 6 holds the
    /// pushed strips between adjacent pushes (`sand_physics`), and each iteration adds to the
    /// constraint solver's work.
    pub solver_iterations: usize,
    /// Contact natural frequency, Hz (Rapier's default 30 Hz is far too soft for mm grains).
    /// 480 Hz keeps the resting overlaps under cohesion of 16 grain weights below the wake
    /// threshold ([`SimConfig::wake_overlap_ratio`]), so the activity window does not wake
    /// the whole bed: the overlap grows with the load (1 + Bo) and falls with the square of
    /// the frequency, and 8 grain weights needed 360 Hz (360 Hz x sqrt(17 / 9) is 495 Hz).
    pub contact_natural_frequency_hz: f64,
    /// Contact damping ratio.
    pub contact_damping_ratio: f64,
    /// Rapier's `length_unit` as a multiple of the grain diameter (the default of 1 m makes
    /// contact-pair counts explode for mm grains).
    pub length_unit_diameters: f64,
    /// Activity window: grains within this distance of the tool (ahead of and beside it) are
    /// simulated, metres. 6 cm: the cohesive sand carries a push's compression front further
    /// than 4 cm, and the window-vs-all-dynamic test's mean heightmaps differ by less than
    /// 2 mm RMS from 6 cm on (README "The simulator in numbers"); with the shallow reach
    /// below and behind the tool ([`SimConfig::activity_margin_below_m`],
    /// [`SimConfig::activity_margin_trailing_m`]) that keeps the loop's speed target.
    pub activity_margin_m: f64,
    /// How far the activity window reaches below the tool, metres. The tool comes down on
    /// sand at most at its vertical speed (1.2 mm per step at 0.1 m/s), so 1.5 cm wakes the
    /// grains under it a dozen steps before contact, and a tool travelling above the sand
    /// wakes nothing.
    pub activity_margin_below_m: f64,
    /// How far the activity window reaches behind the tool (beyond its back face, against its
    /// horizontal travel) and around it while it rises or stands still, metres. The tool can
    /// reach nothing there within a step (0.4 mm at 5 cm/s); sand that slides into its wake
    /// moves, stays dynamic by its speed and wakes its neighbours. Ahead and beside a
    /// travelling, turning or descending tool the full [`SimConfig::activity_margin_m`]
    /// applies (the compression front of a push, the sand a tap displaces).
    pub activity_margin_trailing_m: f64,
    /// A dynamic grain slower than this may be frozen once outside the window, m/s.
    pub freeze_speed_m_per_s: f64,
    /// A grain faster than this wakes its frozen neighbours (propagates slides), m/s.
    pub wake_speed_m_per_s: f64,
    /// A frozen grain that a dynamic grain overlaps by more than this fraction of the
    /// diameter is being pushed, and wakes (resting overlaps under weight and cohesion are
    /// ~0.015).
    pub wake_overlap_ratio: f64,
    /// The sand counts as settled when no dynamic grain is faster than this, m/s.
    pub settle_speed_m_per_s: f64,
    /// Turn the activity window off (every grain always dynamic): the reference for tests and
    /// the all-dynamic benchmark.
    pub all_dynamic: bool,
    /// Seconds the sand is left to settle after the initial sand is built.
    pub settle_time_s: f64,
    /// Linear damping of every grain while a fresh cohesive bed consolidates, 1/s (0: off).
    /// 100/s: the bed is rained from a loose lattice whose grains
    /// lie inside each other's bridge reach, so cohesion snaps them together at tens of g;
    /// undamped, a strong cohesion (Bond 16) flings grains over the sandbox wall. Damped,
    /// they creep together and the bed consolidates with its bridges formed. Dry sand is never
    /// damped (it would come to rest jammed: a dry cut wall then slumps 3 mm, not 15 mm).
    pub consolidation_damping_per_s: f64,
    /// How long a fresh bed consolidates under that damping before its first settling,
    /// simulated seconds (once per world; a restored snapshot counts as consolidated).
    pub consolidation_s: f64,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            dt_s: 1.0 / 120.0,
            solver_iterations: 6,
            contact_natural_frequency_hz: 480.0,
            contact_damping_ratio: 10.0,
            length_unit_diameters: 1.0,
            activity_margin_m: 0.06,
            activity_margin_below_m: 0.015,
            activity_margin_trailing_m: 0.015,
            freeze_speed_m_per_s: 0.002,
            wake_speed_m_per_s: 0.02,
            wake_overlap_ratio: 0.03,
            settle_speed_m_per_s: 0.005,
            all_dynamic: false,
            settle_time_s: 1.0,
            consolidation_damping_per_s: 100.0,
            consolidation_s: 1.5,
        }
    }
}

impl SimConfig {
    /// Checks every field's domain.
    pub fn validate(&self) -> Result<(), SimError> {
        let pos = |f: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(invalid(f, format!("must be finite and > 0, got {v}")))
            }
        };
        pos("sim.dt_s", self.dt_s)?;
        if self.dt_s > 0.02 {
            return Err(invalid(
                "sim.dt_s",
                format!("{} s is too coarse (max 0.02 s)", self.dt_s),
            ));
        }
        if self.solver_iterations == 0 {
            return Err(invalid("sim.solver_iterations", "must be >= 1"));
        }
        pos(
            "sim.contact_natural_frequency_hz",
            self.contact_natural_frequency_hz,
        )?;
        pos("sim.contact_damping_ratio", self.contact_damping_ratio)?;
        pos("sim.length_unit_diameters", self.length_unit_diameters)?;
        pos("sim.activity_margin_m", self.activity_margin_m)?;
        pos("sim.activity_margin_below_m", self.activity_margin_below_m)?;
        pos(
            "sim.activity_margin_trailing_m",
            self.activity_margin_trailing_m,
        )?;
        pos("sim.freeze_speed_m_per_s", self.freeze_speed_m_per_s)?;
        pos("sim.wake_speed_m_per_s", self.wake_speed_m_per_s)?;
        pos("sim.wake_overlap_ratio", self.wake_overlap_ratio)?;
        pos("sim.settle_speed_m_per_s", self.settle_speed_m_per_s)?;
        if !(self.settle_time_s.is_finite() && self.settle_time_s >= 0.0) {
            return Err(invalid("sim.settle_time_s", "must be finite and >= 0"));
        }
        for (f, v) in [
            (
                "sim.consolidation_damping_per_s",
                self.consolidation_damping_per_s,
            ),
            ("sim.consolidation_s", self.consolidation_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(invalid(f, format!("must be finite and >= 0, got {v}")));
            }
        }
        if self.consolidation_s > 60.0 {
            return Err(invalid(
                "sim.consolidation_s",
                format!("{} s is too long (max 60 s)", self.consolidation_s),
            ));
        }
        Ok(())
    }
}
