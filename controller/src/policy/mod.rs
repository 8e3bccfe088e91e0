//! Deciding the action of iteration `k` from `I_k` and `I*` (paper Sect. 6, and the
//! Discussion, Sect. 8.4).
//!
//! - [`Action`]: a push `p = [u_S v_S u_E v_E]` (optionally with the tool orientations
//!   `θ_k, θ⋆`) or a tap `t = [u_T v_T]`, in pixels, clipped into the workspace.
//! - Tapping ([`decide_tap`]): the cell of largest `|Ĩ_k - Ĩ*|` (eq. 13).
//! - Pushing ([`PushPolicy`]): the local strategy of Sect. 5.4.2 (ROI, clipping, random
//!   choice, contours, near contour `x^P⋆`) then a strategy: maximum (the farthest matched
//!   pair, eq. 14), average (the centroids, eq. 15) or learned (a [`PushModel`], eq. 16); and
//!   the tool [`Orientation`] of the Discussion.
//! - Action-type selection ([`ActionSelector`]): the scene's schedule, the automatic rule
//!   `||x^P_k - x^P*|| > α ||Ĩ_k - Ĩ*||`, or an [`Operator`] at the keyboard.

pub use action::{Action, clip_point_px, distance_px};
pub use operator::{Operator, OperatorPrompt, TerminalOperator, parse_key};
pub use push::{
    FarthestPair, Orientation, PushChoice, PushModel, PushOutcome, PushPolicy, centroid_push,
    contour_normal, direction_rad, farthest_pair,
};
pub use select::{
    ActionSelector, AutoSelector, AutoTerms, Choice, InteractiveSelector, ScheduleSelector,
    Selected, SelectionContext, auto_terms,
};
pub use tap::{TapMemory, TapOutcome, decide_tap};

mod action;
mod operator;
mod push;
mod select;
mod tap;
