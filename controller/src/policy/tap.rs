//! The tap policy (Sect. 6.3, eq. 13): tap the cell of `Ĩ` that differs most from `Ĩ*`,
//! among the cells the run's taps are not done with (`tap.retap`).

use rand::Rng;

use crate::error::Result;
use crate::params::Retap;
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

/// Which cells a run's taps are done with ([`Retap`], `tap.retap`): the cells to skip, each
/// with the difference `|Ĩ_k - Ĩ*|` it showed right after its last tap.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TapMemory {
    /// The last tap: its cell and the difference there before it.
    last: Option<(usize, f64)>,
    /// Skipped cells and the difference each showed right after its last tap.
    done: Vec<(usize, f64)>,
}

impl TapMemory {
    /// Updates the memory from the image after the last tap, and returns the cells to skip
    /// (empty when the rule is [`Retap::Always`]).
    fn skip(&mut self, vision: &Vision, current: &Frame, desired: &Frame) -> Vec<bool> {
        let p = &vision.params().tap;
        let (now, goal) = (current.tap_image(), desired.tap_image());
        let last = self.last.take();
        let readmit: fn(f64, f64, f64) -> bool = match p.retap {
            Retap::Always => return Vec::new(),
            Retap::UnlessGained { gain_grey } => {
                if let Some((cell, before)) = last
                    && let Some(after) = now.difference_at(goal, cell)
                    && after > before - gain_grey
                {
                    self.remember(cell, after);
                }
                |now, then, change| (now - then).abs() > change
            }
            Retap::UntilRisen => {
                if let Some((cell, _)) = last
                    && let Some(after) = now.difference_at(goal, cell)
                {
                    self.remember(cell, after);
                }
                |now, then, change| now - then > change
            }
        };
        self.done.retain(|(cell, then)| {
            now.difference_at(goal, *cell)
                .is_some_and(|d| !readmit(d, *then, p.readmit_change))
        });
        let mut skip = vec![false; now.values.len()];
        for (cell, _) in &self.done {
            if let Some(s) = skip.get_mut(*cell) {
                *s = true;
            }
        }
        skip
    }

    fn remember(&mut self, cell: usize, after: f64) {
        self.done.retain(|(c, _)| *c != cell);
        self.done.push((cell, after));
    }

    /// Forgets the last tap: another action came after it, so the next image does not show
    /// what that tap did alone.
    pub fn another_action(&mut self) {
        self.last = None;
    }
}

/// The tap target ([`Vision::tap_target`], a random one of tied cells) among the cells
/// `memory` does not skip (all cells when it would skip every one that differs), or nothing
/// when no cell differs.
pub fn decide_tap<R: Rng + ?Sized>(
    vision: &Vision,
    current: &Frame,
    desired: &Frame,
    memory: &mut TapMemory,
    rng: &mut R,
) -> Result<TapOutcome> {
    let skip = memory.skip(vision, current, desired);
    let mut target = vision.tap_target_skipping(current, desired, &skip, rng);
    if skip.iter().any(|s| *s) && target.as_ref().map_or(true, |t| t.difference <= 0.0) {
        // Every cell that differs is done with: fall back to eq. 13 over all of them.
        memory.done.clear();
        target = vision.tap_target(current, desired, rng);
    }
    let target = target?;
    memory.last = Some((target.index, target.difference));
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
