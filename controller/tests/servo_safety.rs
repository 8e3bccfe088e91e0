//! When the tool disappears, the camera stops, or a measurement is NaN, the executor stops the
//! arm (the last command is zero), never sends a non-finite command, and says why.
// Pixels, seeds and errors are compared exactly on purpose: determinism and known answers.
#![allow(clippy::float_cmp)]

mod loop_support;

use loop_support::{HOME_PX, params, sand_left};
use sandservo_controller::Params;
use sandservo_controller::plant::fake::{CommandSource, FakePlant, FakePlantConfig};
use sandservo_controller::plant::{Clock, VelocityCommand};
use sandservo_controller::policy::Action;
use sandservo_controller::servo::{Executor, LegName, ServoError, plan_action};
use sandservo_controller::vision::{Vision, Workspace};

fn run_push(p: &Params, plant: &mut FakePlant) -> Result<(), ServoError> {
    let vision = Vision::new(p.clone(), Workspace::whole_image()).expect("valid");
    let action = Action::Push {
        start_px: [300.0, 200.0],
        end_px: [250.0, 200.0],
        theta_rad: None,
    };
    let plan = plan_action(
        &p.servo,
        &Workspace::whole_image(),
        [640, 480],
        &action,
        None,
    )?;
    Executor::new(p.servo.clone(), vision)
        .execute(plant, &plan)
        .map(|_| ())
}

fn assert_stopped(plant: &FakePlant) {
    let last = plant.commands().last().expect("commands");
    assert_eq!(last.command, VelocityCommand::ZERO);
    assert_eq!(last.source, CommandSource::Stop);
    assert!(
        plant
            .commands()
            .iter()
            .filter(|c| c.source == CommandSource::Sent)
            .all(|c| c.command.is_finite()),
        "a non-finite command was sent"
    );
}

#[test]
fn hidden_tool_stops_the_arm_and_says_why() {
    let p = params();
    let mut c = FakePlantConfig::new(sand_left(300), HOME_PX);
    c.hide_tool_after_s = Some(1.0);
    let mut plant = FakePlant::new(c);
    let err = run_push(&p, &mut plant).expect_err("must fail");
    match &err {
        ServoError::ToolLost { lost_s, reason, .. } => {
            assert!(*lost_s > p.servo.tool_lost_timeout_s);
            assert!(reason.contains("tool's colour"), "{reason}");
        }
        e => panic!("want ToolLost, got {e}"),
    }
    assert!(err.to_string().contains("tool not detected"));
    assert_stopped(&plant);
    // While lost (from the first frame without the tool, plus one control period), every
    // command was zero: the arm held still.
    // (The frame at t = 1 s itself may or may not show the tool, by rounding of the clock.)
    let hidden_frame_s = 1.0 + 1.0 / 30.0;
    for c in plant
        .commands()
        .iter()
        .filter(|c| c.time_s > hidden_frame_s + 0.011)
    {
        assert_eq!(
            c.command,
            VelocityCommand::ZERO,
            "moved while lost at {}",
            c.time_s
        );
    }
    // It failed within the lost timeout (plus a frame and a tick) of the tool disappearing.
    let t_fail = plant.commands().last().expect("stop").time_s;
    assert!(
        t_fail <= 1.0 + p.servo.tool_lost_timeout_s + 0.05,
        "failed at {t_fail}"
    );
}

#[test]
fn camera_stopping_stops_the_arm_with_an_error() {
    let p = params();
    let mut c = FakePlantConfig::new(sand_left(300), HOME_PX);
    c.camera_stops_after_s = Some(0.8);
    let mut plant = FakePlant::new(c);
    let err = run_push(&p, &mut plant).expect_err("must fail");
    assert!(
        matches!(err, ServoError::CameraStopped { silent_s, .. } if silent_s > p.servo.camera_timeout_s),
        "{err}"
    );
    assert!(err.to_string().contains("camera stopped"));
    assert_stopped(&plant);
}

#[test]
fn nan_height_never_becomes_a_command() {
    let p = params();
    let mut c = FakePlantConfig::new(sand_left(300), HOME_PX);
    // NaN while the tool is lowering at B (it is at travel height until then).
    c.nan_height_after_s = Some(0.5);
    let mut plant = FakePlant::new(c);
    let err = run_push(&p, &mut plant).expect_err("must fail");
    assert!(matches!(err, ServoError::InvalidCommand { .. }), "{err}");
    assert!(
        plant
            .commands()
            .iter()
            .all(|c| c.source != CommandSource::Refused),
        "the plant never saw the NaN command"
    );
    assert_stopped(&plant);
}

#[test]
fn unreachable_waypoint_times_out_and_stops() {
    let mut p = params();
    p.servo.leg_timeout_s = 0.5;
    // The plant moves the other way round: IBVS diverges, the leg times out.
    let mut c = FakePlantConfig::new(sand_left(300), HOME_PX);
    c.mounting = sandservo_controller::servo::Mounting {
        base_x_in_image: [1.0, 0.0],
        base_y_in_image: [0.0, -1.0],
    };
    let mut plant = FakePlant::new(c);
    let err = run_push(&p, &mut plant).expect_err("must fail");
    assert!(
        matches!(
            err,
            ServoError::LegTimeout {
                leg: LegName::ToApproach,
                ..
            }
        ),
        "{err}"
    );
    assert_stopped(&plant);
    assert!(plant.now_s() < 1.0);
}
