//! Action-type selection (Hypothesis 3 and the Discussion's algorithm, Sect. 8.4): a schedule
//! from the scene, the automatic rule with its weight `α`, or an operator at the keyboard.

use serde::{Deserialize, Serialize};

use crate::error::{ControllerError, Result};
use crate::policy::operator::{Operator, OperatorPrompt};
use crate::vision::{Frame, Roi, Vision, pair_contours};
use sandservo_scenes::{ActionKind, Protocol, PushStrategy, Selection};

/// What to do at iteration `k`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "choice", content = "strategy", rename_all = "snake_case")]
pub enum Choice {
    /// Push with this strategy.
    Push(PushStrategy),
    /// Tap.
    Tap,
    /// End the experiment (the operator's decision).
    Stop,
}

/// The two sides of the automatic rule `||x^P_k - x^P*|| > α ||Ĩ_k - Ĩ*||`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AutoTerms {
    /// `||x^P_k - x^P*||`: the Euclidean norm of the `2N` differences between the contours of
    /// the whole workspace in both images, paired as configured (`push.matching`), px. 0 when
    /// either image has no sand/floor boundary.
    pub push_term_px: f64,
    /// `||Ĩ_k - Ĩ*||`, grey levels ([`crate::vision::TapImage::distance`]).
    pub tap_term: f64,
    /// `α`.
    pub alpha: f64,
    /// Whether the rule chose to push.
    pub push: bool,
}

/// What a selector sees at iteration `k`.
#[derive(Debug, Clone, Copy)]
pub struct SelectionContext<'a> {
    /// The iteration, 1-based.
    pub k: u32,
    /// `e_k`.
    pub error: f64,
    /// The vision pipeline.
    pub vision: &'a Vision,
    /// `I_k`'s frame.
    pub current: &'a Frame,
    /// `I*`'s frame.
    pub desired: &'a Frame,
    /// Whether the learned push strategy has a model.
    pub learned_available: bool,
}

/// A selector's decision, with the automatic rule's terms when it used them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Selected {
    /// The choice.
    pub choice: Choice,
    /// The automatic rule's terms.
    pub auto: Option<AutoTerms>,
}

/// Chooses the action type at each iteration.
pub trait ActionSelector {
    /// The choice for iteration `ctx.k`.
    fn select(&mut self, ctx: &SelectionContext<'_>) -> Result<Selected>;
    /// Which kind of selector (for the run's summary).
    fn kind(&self) -> Selection;
}

/// The scene's schedule (`Protocol::scheduled(k)`), pushing with the protocol's strategy.
#[derive(Debug, Clone)]
pub struct ScheduleSelector {
    protocol: Protocol,
}

impl ScheduleSelector {
    /// Follows `protocol.schedule` with `protocol.strategy`.
    pub fn new(protocol: Protocol) -> Self {
        Self { protocol }
    }
}

impl ActionSelector for ScheduleSelector {
    fn select(&mut self, ctx: &SelectionContext<'_>) -> Result<Selected> {
        let choice = match self.protocol.scheduled(ctx.k) {
            ActionKind::Push => Choice::Push(self.protocol.strategy),
            ActionKind::Tap => Choice::Tap,
        };
        Ok(Selected { choice, auto: None })
    }

    fn kind(&self) -> Selection {
        Selection::Schedule
    }
}

/// The Discussion's automatic rule: push (with `strategy`) when
/// `||x^P_k - x^P*|| > α ||Ĩ_k - Ĩ*||`, else tap.
#[derive(Debug, Clone)]
pub struct AutoSelector {
    alpha: f64,
    strategy: PushStrategy,
}

impl AutoSelector {
    /// The rule with weight `alpha` (finite, `> 0`).
    pub fn new(alpha: f64, strategy: PushStrategy) -> Result<Self> {
        if !(alpha.is_finite() && alpha > 0.0) {
            return Err(ControllerError::InvalidParam {
                name: "protocol.alpha",
                reason: format!("must be finite and > 0, got {alpha}"),
            });
        }
        Ok(Self { alpha, strategy })
    }
}

/// The two terms of the automatic rule on two frames, with weight `alpha` (see [`AutoTerms`]).
pub fn auto_terms(
    vision: &Vision,
    current: &Frame,
    desired: &Frame,
    alpha: f64,
) -> Result<AutoTerms> {
    let whole = Roi::whole(current.width_px(), current.height_px());
    let contour = |f: &Frame| match vision.push_feature(f, whole) {
        Ok(c) if !c.is_empty() => Ok(Some(c)),
        Ok(_) | Err(ControllerError::NoBoundary { .. } | ControllerError::NoSand { .. }) => {
            Ok(None)
        }
        Err(e) => Err(e),
    };
    let push_term_px = match (contour(current)?, contour(desired)?) {
        (Some(c), Some(d)) => {
            let d = pair_contours(&c, &d, vision.params().push.matching)?;
            c.points_px
                .iter()
                .zip(&d.points_px)
                .map(|(a, b)| (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2))
                .sum::<f64>()
                .sqrt()
        }
        _ => 0.0,
    };
    let tap_term = current.tap_image().distance(desired.tap_image())?;
    Ok(AutoTerms {
        push_term_px,
        tap_term,
        alpha,
        push: push_term_px > alpha * tap_term,
    })
}

impl ActionSelector for AutoSelector {
    fn select(&mut self, ctx: &SelectionContext<'_>) -> Result<Selected> {
        let terms = auto_terms(ctx.vision, ctx.current, ctx.desired, self.alpha)?;
        let choice = if terms.push {
            Choice::Push(self.strategy)
        } else {
            Choice::Tap
        };
        Ok(Selected {
            choice,
            auto: Some(terms),
        })
    }

    fn kind(&self) -> Selection {
        Selection::Auto
    }
}

/// An operator chooses at each iteration, as in the paper's experiments.
pub struct InteractiveSelector {
    operator: Box<dyn Operator>,
}

impl std::fmt::Debug for InteractiveSelector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("InteractiveSelector")
    }
}

impl InteractiveSelector {
    /// Asks `operator`.
    pub fn new(operator: Box<dyn Operator>) -> Self {
        Self { operator }
    }
}

impl ActionSelector for InteractiveSelector {
    fn select(&mut self, ctx: &SelectionContext<'_>) -> Result<Selected> {
        let choice = self.operator.choose(&OperatorPrompt {
            k: ctx.k,
            error: ctx.error,
            learned_available: ctx.learned_available,
        })?;
        Ok(Selected { choice, auto: None })
    }

    fn kind(&self) -> Selection {
        Selection::Interactive
    }
}
