//! Termination rules on the image error (Sect. 8.1, 8.3 and the problem statement, Sect. 5.1).
//!
//! After each observation `e_k` (`k = 1, 2, ...`; `e_1` from the initial image):
//! 1. **target**: `e_k <= ē` stops the run (the task is done);
//! 2. **strict** (Sect. 8.1): fires at `k` when `e_k > e_{k-1}`, the paper's "stop at `k + 1`
//!    such that `e_{k+1} > e_k`";
//! 3. **relaxed** (Sect. 8.3): fires at `k` when `e_k - e_{k-1} > 0.005`
//!    (`termination.relaxed_max_increase`);
//! 4. **max iterations**: stops once `K` actions have been made (`e_{K+1}` is the last error).
//!
//! Both the strict and the relaxed rules are evaluated at every `k` and every firing is
//! reported, so a relaxed run also says where the strict rule would have stopped it (as the
//! paper does for PT1 and PT2). The protocol's rule stops the run at its first firing, unless
//! `keep_going` (the paper's dashed curves: go on to the iteration budget).

use serde::{Deserialize, Serialize};

use sandservo_scenes::TerminationRule;

/// Why a run ended, or which rule fired.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopRule {
    /// `e_k <= ē`.
    Target,
    /// `e_k > e_{k-1}`.
    Strict,
    /// `e_k - e_{k-1} >` the relaxed increase.
    Relaxed,
    /// The iteration budget `K` was used.
    MaxIterations,
    /// The policy found nothing to push or tap.
    NothingToDo,
    /// The operator pressed stop.
    Operator,
    /// A failure (tool lost, camera stopped, leg timeout, vision error) stopped the run.
    Aborted,
    /// A stop was requested from outside (Ctrl-C, SIGTERM): the arm was stopped at once and
    /// the record holds the iterations done.
    Interrupted,
}

/// One firing of a rule.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RuleFiring {
    /// The rule.
    pub rule: StopRule,
    /// The iteration whose error fired it.
    pub k: u32,
    /// `e_{k-1}` (`None` for the target rule at `k = 1`).
    pub previous_error: Option<f64>,
    /// `e_k`.
    pub error: f64,
}

/// The termination settings of one run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TerminationConfig {
    /// The protocol's rule (strict, relaxed, or budget: only target and budget stop).
    pub rule: TerminationRule,
    /// The relaxed rule's largest tolerated increase (0.005 in the paper).
    pub relaxed_max_increase: f64,
    /// `ē`: the run stops once `e_k <= ē`.
    pub target_error: f64,
    /// `K`: the most actions in a run.
    pub max_iterations: u32,
    /// Keep going after the rule fires, to the budget (the paper's dashed curves).
    pub keep_going: bool,
}

/// Watches the error sequence and says when to stop (module doc).
#[derive(Debug, Clone)]
pub struct TerminationMonitor {
    config: TerminationConfig,
    errors: Vec<f64>,
    fired: Vec<RuleFiring>,
}

impl TerminationMonitor {
    /// A monitor with no error seen yet.
    pub fn new(config: TerminationConfig) -> Self {
        Self {
            config,
            errors: Vec::new(),
            fired: Vec::new(),
        }
    }

    /// The errors seen, `e_1, e_2, ...`.
    pub fn errors(&self) -> &[f64] {
        &self.errors
    }

    /// Every firing of the strict, relaxed and target rules so far, in order.
    pub fn fired(&self) -> &[RuleFiring] {
        &self.fired
    }

    /// Records `e_k` (the next error; `k` is the number seen so far) and says whether the run
    /// must stop now, before acting at `k`: the stopping firing, or `None` to go on.
    pub fn observe(&mut self, error: f64) -> Option<RuleFiring> {
        let previous_error = self.errors.last().copied();
        self.errors.push(error);
        let k = self.errors.len() as u32;
        let firing = |rule| RuleFiring {
            rule,
            k,
            previous_error,
            error,
        };
        let mut stop = None;
        if error <= self.config.target_error {
            self.fired.push(firing(StopRule::Target));
            stop = Some(firing(StopRule::Target));
        }
        if let Some(prev) = previous_error {
            let increase = error - prev;
            for (rule, fires, chosen) in [
                (
                    StopRule::Strict,
                    increase > 0.0,
                    self.config.rule == TerminationRule::Strict,
                ),
                (
                    StopRule::Relaxed,
                    increase > self.config.relaxed_max_increase,
                    self.config.rule == TerminationRule::Relaxed,
                ),
            ] {
                if fires {
                    self.fired.push(firing(rule));
                    if chosen && !self.config.keep_going && stop.is_none() {
                        stop = Some(firing(rule));
                    }
                }
            }
        }
        // `k - 1` actions have been made before `e_k`.
        if stop.is_none() && k > self.config.max_iterations {
            stop = Some(firing(StopRule::MaxIterations));
        }
        stop
    }

    /// The first firing of `rule`, if any.
    pub fn first(&self, rule: StopRule) -> Option<RuleFiring> {
        self.fired.iter().copied().find(|f| f.rule == rule)
    }
}
