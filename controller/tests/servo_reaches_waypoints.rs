//! IBVS on a fake plant reaches every waypoint of a push and of a tap within the pixel and
//! height thresholds, in the paper's order, and leaves the tool still at `H`.
// Pixels, seeds and errors are compared exactly on purpose: determinism and known answers.
#![allow(clippy::float_cmp)]

mod loop_support;

use loop_support::{HOME_PX, params, sand_left, still_world};
use sandservo_controller::Params;
use sandservo_controller::plant::fake::{CommandSource, FakePlant, FakePlantConfig};
use sandservo_controller::plant::{Clock, VelocityCommand};
use sandservo_controller::policy::{Action, distance_px};
use sandservo_controller::servo::{
    ExecutionReport, Executor, LegName, Mounting, Plan, plan_action,
};
use sandservo_controller::vision::{Vision, Workspace};

fn executor(p: &Params) -> Executor {
    let vision = Vision::new(p.clone(), Workspace::whole_image()).expect("valid params");
    Executor::new(p.servo.clone(), vision)
}

fn plan(p: &Params, action: &Action) -> Plan {
    plan_action(
        &p.servo,
        &Workspace::whole_image(),
        [640, 480],
        action,
        None,
    )
    .expect("plan")
}

fn check_report(p: &Params, plan: &Plan, report: &ExecutionReport, plant: &FakePlant) {
    assert_eq!(report.legs.len(), plan.legs.len());
    for (leg, done) in plan.legs.iter().zip(&report.legs) {
        assert_eq!(leg.name, done.name);
        if let Some(e) = done.final_error_px {
            assert!(
                e <= p.servo.reach_threshold_px,
                "{}: ended {e:.2} px from its pixel",
                leg.name
            );
        }
        if let Some(z) = leg.to_height_m {
            assert!(
                (done.final_height_m - z).abs() <= p.servo.height_threshold_m,
                "{}: ended at {} m, want {z} m",
                leg.name,
                done.final_height_m
            );
        }
    }
    // The tool is back at H (true position, not only as detected) and still.
    let slack = p.servo.reach_threshold_px + 2.5;
    assert!(
        distance_px(plant.tool_px(), HOME_PX) <= slack,
        "tool at {:?}, H = {HOME_PX:?}",
        plant.tool_px()
    );
    assert!((plant.height_m() - p.servo.home_height_m).abs() <= p.servo.height_threshold_m);
    let last = plant.commands().last().expect("commands were sent");
    assert_eq!(last.command, VelocityCommand::ZERO);
    assert!(plant.commands().iter().all(|c| c.command.is_finite()));
}

#[test]
fn push_reaches_b_s_e_u_and_returns_home() {
    let p = params();
    let mut plant = still_world(sand_left(300));
    let action = Action::Push {
        start_px: [300.0, 200.0],
        end_px: [250.0, 210.0],
        theta_rad: None,
    };
    let plan = plan(&p, &action);
    let names: Vec<LegName> = plan.legs.iter().map(|l| l.name).collect();
    assert_eq!(
        names,
        [
            LegName::ToApproach,
            LegName::LowerAtApproach,
            LegName::ToStart,
            LegName::Push,
            LegName::Lift,
            LegName::ReturnHome
        ]
    );
    // B is on S's row, on the floor side (away from the sand on the left).
    let b = plan.approach_px.expect("push has B");
    assert!((b[1] - 200.0).abs() < 1e-9 && b[0] > 300.0);
    let report = executor(&p)
        .execute(&mut plant, &plan)
        .expect("push executes");
    check_report(&p, &plan, &report, &plant);
    // The push leg was driven at pushing height, and the lift only moved z.
    let push = &report.legs[3];
    assert!((push.final_height_m - p.servo.push_height_m).abs() <= p.servo.height_threshold_m);
    let lift = &report.legs[4];
    for c in plant
        .commands()
        .iter()
        .filter(|c| c.time_s >= lift.start_s && c.time_s < lift.end_s)
    {
        assert_eq!((c.command.vx_m_per_s, c.command.vy_m_per_s), (0.0, 0.0));
    }
}

#[test]
fn tap_rises_goes_above_t_lowers_and_returns_home() {
    let p = params();
    let mut plant = still_world(sand_left(300));
    let action = Action::Tap {
        at_px: [150.0, 120.0],
    };
    let plan = plan(&p, &action);
    let report = executor(&p)
        .execute(&mut plant, &plan)
        .expect("tap executes");
    check_report(&p, &plan, &report, &plant);
    let down = report
        .legs
        .iter()
        .find(|l| l.name == LegName::LowerToTap)
        .expect("tap goes down");
    assert!((down.final_height_m - p.servo.tap_height_m).abs() <= p.servo.height_threshold_m);
    assert!(down.final_error_px.expect("servoed onto T") <= p.servo.reach_threshold_px);
}

#[test]
fn a_rotated_mounting_and_saturated_speed_still_converge() {
    let mut p = params();
    p.servo.mounting = Mounting::from_yaws(0.6, 0.1);
    let mut c = FakePlantConfig::new(sand_left(300), HOME_PX);
    c.mounting = p.servo.mounting;
    c.max_speed_m_per_s = Some(0.025);
    let mut plant = FakePlant::new(c);
    let action = Action::Push {
        start_px: [300.0, 300.0],
        end_px: [260.0, 330.0],
        theta_rad: None,
    };
    let plan = plan(&p, &action);
    let report = executor(&p).execute(&mut plant, &plan).expect("executes");
    check_report(&p, &plan, &report, &plant);
}

#[test]
fn orientation_is_reached_with_the_yaw_law_and_restored_at_home() {
    let p = params();
    let mut plant = still_world(sand_left(300));
    // Pushing towards -u, +v: a heading of 45 degrees in the paper's base frame.
    let along = (-40.0f64).atan2(40.0);
    let action = Action::Push {
        start_px: [300.0, 200.0],
        end_px: [260.0, 240.0],
        theta_rad: Some((along, along)),
    };
    let plan = plan(&p, &action);
    let report = executor(&p).execute(&mut plant, &plan).expect("executes");
    check_report(&p, &plan, &report, &plant);
    let push = report
        .legs
        .iter()
        .find(|l| l.name == LegName::Push)
        .expect("push leg");
    let turned = plant
        .commands()
        .iter()
        .filter(|c| c.time_s <= push.end_s)
        .map(|c| c.command.wz_rad_per_s * 0.01)
        .sum::<f64>();
    assert!(
        (turned - std::f64::consts::FRAC_PI_4).abs() <= p.servo.yaw_threshold_rad + 0.01,
        "turned {turned} rad by the end of the push"
    );
    // Back at H the tool has its initial yaw again.
    assert!(plant.yaw_rad().abs() <= p.servo.yaw_threshold_rad + 0.01);
}

#[test]
fn homing_from_elsewhere_ends_still_at_h() {
    let p = params();
    let mut c = FakePlantConfig::new(sand_left(300), HOME_PX);
    c.start_px = [400.0, 100.0];
    c.start_height_m = 0.02;
    let mut plant = FakePlant::new(c);
    let plan = sandservo_controller::servo::home_plan(&p.servo);
    let report = executor(&p).execute(&mut plant, &plan).expect("homes");
    check_report(&p, &plan, &report, &plant);
    assert!(
        plant
            .commands()
            .iter()
            .all(|c| c.source == CommandSource::Sent)
    );
    assert!(plant.now_s() > 0.0);
}
