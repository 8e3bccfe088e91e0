//! A scripted turn (`script::turn_to`) takes the shorter way round to the yaw it is given, at
//! the yaw rate it is given, stops the tool there, and refuses a yaw or a rate it cannot use.

// A turn in place leaves the position exactly as it was, and a stop zeroes the rate exactly:
// that is the contract under test.
#![allow(clippy::float_cmp)]

use sandservo_sim::script::turn_to;
use sandservo_sim::world::fixtures;
use std::f64::consts::{PI, TAU};

#[test]
fn a_turn_takes_the_shorter_way_round_and_stops_there() {
    let mut w = fixtures::small_bed([0.04, 0.0, 0.06], PI).expect("the bed builds");
    let t0 = w.time_s();
    // 2 pi - 0.3 rad is 0.3 rad clockwise: 0.3 s at 1 rad/s (plus the lag), not 5.98 s.
    turn_to(&mut w, TAU - 0.3, 1.0, 10.0).expect("turns");
    let took = w.time_s() - t0;
    let s = *w.tool_state();
    let off = ((s.yaw_rad - (TAU - 0.3)).rem_euclid(TAU) + PI).rem_euclid(TAU) - PI;
    assert!(off.abs() < 2e-3, "yaw {} rad, {off} rad off", s.yaw_rad);
    assert!(
        s.yaw_rad < 0.0,
        "clockwise, the shorter way: yaw {}",
        s.yaw_rad
    );
    assert!(
        (0.25..1.0).contains(&took),
        "0.3 rad at 1 rad/s took {took:.2} s"
    );
    assert!(
        s.yaw_rate_rad_per_s.abs() < 0.1,
        "still: {}",
        s.yaw_rate_rad_per_s
    );
    assert_eq!(s.position_m, [0.04, 0.0, 0.06], "it turns in place");
    // Already there: no step at all.
    let t1 = w.time_s();
    turn_to(&mut w, s.yaw_rad, 1.0, 10.0).expect("no turn");
    assert!(
        w.time_s() == t1,
        "a turn to where the tool is takes no step"
    );
}

#[test]
fn a_turn_refuses_a_yaw_or_rate_it_cannot_use() {
    let mut w = fixtures::small_bed([0.04, 0.0, 0.06], PI).expect("the bed builds");
    let steps = w.stats().physics_steps;
    for (yaw, rate, names) in [
        (f64::NAN, 1.0, "script yaw"),
        (0.5, 0.0, "script yaw rate"),
        (0.5, f64::INFINITY, "script yaw rate"),
    ] {
        let e = turn_to(&mut w, yaw, rate, 10.0).expect_err("refused");
        assert!(e.to_string().contains(names), "{e}");
    }
    assert_eq!(w.stats().physics_steps, steps, "nothing moved");
    // A rate too slow for the time allowed fails, and leaves the tool stopped.
    let e = turn_to(&mut w, 3.0, 0.1, 1.0).expect_err("too slow");
    assert!(e.to_string().contains("did not turn"), "{e}");
    assert_eq!(w.tool_state().yaw_rate_rad_per_s, 0.0, "stopped");
}
