//! On scripted error sequences, the strict rule fires at the first `k` with `e_k > e_{k-1}`,
//! the relaxed rule at the first increase above 0.005, the target when `e_k <= ē`, the budget
//! after `K` actions; the chosen rule stops the run unless `keep_going`, and every firing is
//! reported.
// Pixels, seeds and errors are compared exactly on purpose: determinism and known answers.
#![allow(clippy::float_cmp)]

use sandservo_controller::shaping::{StopRule, TerminationConfig, TerminationMonitor};
use sandservo_scenes::TerminationRule;

fn config(rule: TerminationRule, max_iterations: u32, keep_going: bool) -> TerminationConfig {
    TerminationConfig {
        rule,
        relaxed_max_increase: 0.005,
        target_error: 0.1,
        max_iterations,
        keep_going,
    }
}

/// Feeds errors until the monitor says stop: `(rule, k)` of the stop.
fn run(monitor: &mut TerminationMonitor, errors: &[f64]) -> Option<(StopRule, u32)> {
    errors
        .iter()
        .find_map(|&e| monitor.observe(e))
        .map(|f| (f.rule, f.k))
}

// e_1..e_7: small rise at k = 4 (+0.003), large rise at k = 6 (+0.02).
const SEQ: [f64; 7] = [0.60, 0.55, 0.50, 0.503, 0.45, 0.47, 0.40];

#[test]
fn strict_fires_at_the_first_increase() {
    let mut m = TerminationMonitor::new(config(TerminationRule::Strict, 20, false));
    assert_eq!(run(&mut m, &SEQ), Some((StopRule::Strict, 4)));
    let f = m.first(StopRule::Strict).expect("fired");
    assert_eq!(f.previous_error, Some(0.50));
    assert_eq!(m.errors(), &SEQ[..4]);
}

#[test]
fn relaxed_tolerates_small_increases() {
    let mut m = TerminationMonitor::new(config(TerminationRule::Relaxed, 20, false));
    assert_eq!(run(&mut m, &SEQ), Some((StopRule::Relaxed, 6)));
    // The strict rule's firings are reported too (where it would have stopped).
    assert_eq!(m.first(StopRule::Strict).map(|f| f.k), Some(4));
    let strict_ks: Vec<u32> = m
        .fired()
        .iter()
        .filter(|f| f.rule == StopRule::Strict)
        .map(|f| f.k)
        .collect();
    assert_eq!(strict_ks, [4, 6]);
}

#[test]
fn an_increase_below_the_relaxed_threshold_does_not_fire() {
    let mut m = TerminationMonitor::new(config(TerminationRule::Relaxed, 20, false));
    assert_eq!(run(&mut m, &[0.5, 0.5 + 0.004, 0.45]), None);
}

#[test]
fn keep_going_runs_to_the_budget() {
    let mut m = TerminationMonitor::new(config(TerminationRule::Strict, 5, true));
    // 5 actions: e_1..e_6 are observed, the stop comes at k = 6.
    assert_eq!(run(&mut m, &SEQ), Some((StopRule::MaxIterations, 6)));
    assert_eq!(m.first(StopRule::Strict).map(|f| f.k), Some(4));
}

#[test]
fn budget_only_and_target() {
    let mut m = TerminationMonitor::new(config(TerminationRule::Budget, 3, false));
    assert_eq!(run(&mut m, &SEQ), Some((StopRule::MaxIterations, 4)));
    let mut m = TerminationMonitor::new(config(TerminationRule::Strict, 20, false));
    assert_eq!(
        run(&mut m, &[0.5, 0.3, 0.1, 0.05]),
        Some((StopRule::Target, 3))
    );
    let mut m = TerminationMonitor::new(config(TerminationRule::Strict, 0, false));
    assert_eq!(run(&mut m, &[0.5]), Some((StopRule::MaxIterations, 1)));
}
