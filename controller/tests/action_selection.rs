//! The schedule follows the scene's protocol, the automatic rule pushes exactly when
//! `||x^P_k - x^P*|| > α ||Ĩ_k - Ĩ*||` (so it switches as `α` crosses their ratio), and the
//! terminal operator maps keys to choices, shows `e_k`, re-prompts and stops at end of input.
// Pixels, seeds and errors are compared exactly on purpose: determinism and known answers.
#![allow(clippy::float_cmp)]

mod loop_support;

use std::io::Cursor;

use loop_support::{HOME_PX, SAND_EDGE_U, desired_bay, draw_tool, params, sand_left};
use sandservo_controller::policy::{
    ActionSelector, AutoSelector, Choice, Operator, OperatorPrompt, ScheduleSelector,
    SelectionContext, TerminalOperator, auto_terms, parse_key,
};
use sandservo_controller::vision::{Vision, Workspace};
use sandservo_scenes::{ActionKind, Protocol, PushStrategy};

fn frames() -> (
    Vision,
    sandservo_controller::vision::Frame,
    sandservo_controller::vision::Frame,
) {
    let vision = Vision::new(params(), Workspace::whole_image()).expect("valid");
    let mut current = sand_left(SAND_EDGE_U);
    draw_tool(&mut current, HOME_PX);
    let cur = vision.frame(&current).expect("frame");
    let des = vision.frame(&desired_bay(50, 180, 300)).expect("frame");
    (vision, cur, des)
}

#[test]
fn schedule_follows_the_protocol() {
    let (vision, cur, des) = frames();
    let protocol = Protocol {
        strategy: PushStrategy::Average,
        schedule: vec![ActionKind::Push, ActionKind::Tap],
        ..Protocol::default()
    };
    let mut s = ScheduleSelector::new(protocol);
    let want = [
        Choice::Push(PushStrategy::Average),
        Choice::Tap,
        Choice::Tap,
        Choice::Tap,
    ];
    for (k, w) in (1..).zip(want) {
        let ctx = SelectionContext {
            k,
            error: 0.5,
            vision: &vision,
            current: &cur,
            desired: &des,
            learned_available: false,
        };
        assert_eq!(s.select(&ctx).expect("select").choice, w, "k = {k}");
    }
}

#[test]
fn automatic_selection_switches_with_alpha() {
    let (vision, cur, des) = frames();
    let terms = auto_terms(&vision, &cur, &des, 1.0).expect("terms");
    assert!(
        terms.push_term_px > 0.0 && terms.tap_term > 0.0,
        "{terms:?}"
    );
    let ratio = terms.push_term_px / terms.tap_term;
    let ctx = SelectionContext {
        k: 1,
        error: 0.5,
        vision: &vision,
        current: &cur,
        desired: &des,
        learned_available: false,
    };
    let mut low = AutoSelector::new(ratio * 0.5, PushStrategy::Max).expect("alpha");
    let picked = low.select(&ctx).expect("select");
    assert_eq!(picked.choice, Choice::Push(PushStrategy::Max));
    assert!(picked.auto.expect("terms").push);
    let mut high = AutoSelector::new(ratio * 2.0, PushStrategy::Max).expect("alpha");
    assert_eq!(high.select(&ctx).expect("select").choice, Choice::Tap);
    assert!(AutoSelector::new(0.0, PushStrategy::Max).is_err());
    assert!(AutoSelector::new(f64::NAN, PushStrategy::Max).is_err());
    // Identical images: no contour difference, always tap.
    let same = auto_terms(&vision, &des, &des, 1e-9).expect("terms");
    assert!(same.push_term_px.abs() < 1e-9 && !same.push);
}

#[test]
fn keys_parse() {
    assert_eq!(parse_key("t\n"), Some(Choice::Tap));
    assert_eq!(parse_key("  M"), Some(Choice::Push(PushStrategy::Max)));
    assert_eq!(parse_key("a"), Some(Choice::Push(PushStrategy::Average)));
    assert_eq!(parse_key("l"), Some(Choice::Push(PushStrategy::Learned)));
    assert_eq!(parse_key("s"), Some(Choice::Stop));
    assert_eq!(parse_key("x"), None);
    assert_eq!(parse_key(""), None);
}

#[test]
fn terminal_operator_prompts_with_e_k_and_reprompts() {
    let input = Cursor::new(b"?\nl\nm\n\na\n".to_vec());
    let mut op = TerminalOperator::new(input, Vec::new());
    let prompt = OperatorPrompt {
        k: 3,
        error: 0.4321,
        learned_available: false,
    };
    // "?" is unknown, "l" has no model: both re-prompt; then "m".
    assert_eq!(
        op.choose(&prompt).expect("key"),
        Choice::Push(PushStrategy::Max)
    );
    // An empty line re-prompts, then "a".
    assert_eq!(
        op.choose(&prompt).expect("key"),
        Choice::Push(PushStrategy::Average)
    );
    // End of input: stop.
    assert_eq!(op.choose(&prompt).expect("eof"), Choice::Stop);
    let (_, out) = op.into_parts();
    let text = String::from_utf8(out).expect("utf-8");
    assert!(text.contains("k = 3, e_k = 0.4321"), "{text}");
    assert!(text.contains("no learned model"), "{text}");
    assert!(text.contains("unknown key"), "{text}");
    assert!(!text.contains("[l] push-learned"), "{text}");
    let mut with_model = TerminalOperator::new(Cursor::new(b"L\n".to_vec()), Vec::new());
    let prompt = OperatorPrompt {
        learned_available: true,
        ..prompt
    };
    assert_eq!(
        with_model.choose(&prompt).expect("key"),
        Choice::Push(PushStrategy::Learned)
    );
}
