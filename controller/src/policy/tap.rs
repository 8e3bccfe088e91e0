//! The tap policy (Sect. 6.3, eq. 13): tap the cell of `Ĩ` that differs most from `Ĩ*`.

use rand::Rng;

use crate::error::Result;
use crate::policy::action::Action;
use crate::vision::{Frame, TapTarget, Vision};

/// What the tap policy found.
#[derive(Debug, Clone, PartialEq)]
pub enum TapOutcome {
    /// Tap here.
    Tap {
        /// The tap.
        action: Action,
        /// The cell it came from.
        target: TapTarget,
    },
    /// Nothing to tap (`Ĩ_k = Ĩ*` on every cell of the workspace).
    Nothing {
        /// Why.
        reason: String,
    },
}

/// The tap target ([`Vision::tap_target`], a random one of tied cells), or nothing when no
/// cell differs.
pub fn decide_tap<R: Rng + ?Sized>(
    vision: &Vision,
    current: &Frame,
    desired: &Frame,
    rng: &mut R,
) -> Result<TapOutcome> {
    let target = vision.tap_target(current, desired, rng)?;
    if target.difference > 0.0 {
        Ok(TapOutcome::Tap {
            action: Action::Tap {
                at_px: target.at_px,
            },
            target,
        })
    } else {
        Ok(TapOutcome::Nothing {
            reason: "no cell of |Ĩ_k - Ĩ*| differs in the workspace".into(),
        })
    }
}
