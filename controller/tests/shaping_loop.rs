//! The closed loop on a fake plant: push-max lowers `e_k` on a synthetic bay, the same seed
//! gives the same actions and the same `e_k`, a hidden tool ends the run safely with the
//! reason, the strict rule stops the loop at the right `k`, the operator drives it, and the
//! output folder holds the images, `events.jsonl` and a `summary.json` with the agreed keys.
// Pixels, seeds and errors are compared exactly on purpose: determinism and known answers.
#![allow(clippy::float_cmp)]

mod loop_support;

use std::io::Cursor;

use loop_support::{
    HOME_PX, SAND_EDGE_U, bulldozer, config, desired_bay, draw_tool, params, sand_left,
    still_world, temp_dir,
};
use sandservo_controller::plant::VelocityCommand;
use sandservo_controller::plant::fake::{FakePlant, FakePlantConfig};
use sandservo_controller::policy::{Action, TerminalOperator};
use sandservo_controller::shaping::{
    FolderRecorder, MemoryRecorder, NullRecorder, RunSummary, Shaper, StopRule,
};
use sandservo_controller::vision::Workspace;
use sandservo_scenes::{ActionKind, PushStrategy, TerminationRule};

fn push_run_on(plant: &mut FakePlant, seed: u64, iterations: u32) -> RunSummary {
    let mut shaper = Shaper::new(
        config(
            PushStrategy::Max,
            vec![ActionKind::Push],
            TerminationRule::Budget,
            iterations,
            seed,
        ),
        params(),
        Workspace::whole_image(),
    )
    .expect("shaper");
    shaper
        .run(plant, &desired_bay(50, 180, 300), &mut NullRecorder)
        .expect("run")
}

fn push_run(seed: u64, iterations: u32) -> (RunSummary, FakePlant) {
    let mut plant = bulldozer(sand_left(SAND_EDGE_U));
    let summary = push_run_on(&mut plant, seed, iterations);
    (summary, plant)
}

#[test]
fn push_max_lowers_the_error() {
    // The fake's tool only clears sand (it does not carry it), so only the first pushes into
    // the bay are meaningful here; the simulator's test runs more.
    let (s, plant) = push_run(3, 2);
    assert_eq!(
        s.termination.rule,
        StopRule::MaxIterations,
        "{:?}",
        s.termination
    );
    assert_eq!(s.errors.len(), 3);
    assert_eq!(s.actions.len(), 2);
    assert!(
        s.errors[1] < s.errors[0] && s.errors[2] < s.errors[1] - 0.01,
        "e_k = {:?}",
        s.errors
    );
    for a in &s.actions {
        let Action::Push {
            start_px, end_px, ..
        } = a.action
        else {
            panic!("pushes only");
        };
        // Pushes go from the current edge into the sand, inside the bay's rows (+ ROI padding).
        assert!(end_px[0] < start_px[0], "{a:?}");
        assert!((170.0..=310.0).contains(&start_px[1]), "{a:?}");
    }
    // Every iteration observed the tool at H, and the arm ends still.
    for it in &s.iterations {
        let t = it.tool_px.expect("tool visible at H");
        assert!(sandservo_controller::policy::distance_px(t, HOME_PX) < 6.0);
    }
    assert_eq!(
        plant.commands().last().expect("commands").command,
        VelocityCommand::ZERO
    );
    assert!(s.sim_secs > 0.0 && s.wall_secs > 0.0);
    // Wall-time split: the vision share is measured; a plant that is not a simulation reports
    // no physics or rendering time.
    let split = s.wall_split().expect("iterations with actions");
    assert_eq!(split.iterations, 2);
    assert!(
        split.vision_s > 0.0 && split.vision_s <= split.total_s,
        "{split:?}"
    );
    assert_eq!((split.physics_s, split.render_s), (None, None));
    for it in s.iterations.iter().filter(|it| it.execution.is_some()) {
        let w = &it.wall;
        assert!(w.vision_s > 0.0 && w.vision_s <= w.total_s(), "{w:?}");
        let legs = &it.execution.as_ref().expect("executed").legs;
        assert!(
            legs.iter()
                .all(|l| l.wall_s >= 0.0 && l.physics_s.is_none())
        );
        assert!(legs.iter().map(|l| l.wall_s).sum::<f64>() <= w.execute_s + 1e-9);
    }
}

#[test]
fn same_seed_same_actions_and_errors() {
    let (a, _) = push_run(11, 2);
    let (b, _) = push_run(11, 2);
    assert_eq!(a.errors, b.errors);
    assert_eq!(a.actions, b.actions);
    let rois = |s: &RunSummary| -> Vec<_> {
        s.iterations
            .iter()
            .map(|i| i.push.as_ref().map(|p| p.features.clipped_roi))
            .collect()
    };
    assert_eq!(rois(&a), rois(&b));
}

#[test]
fn a_plant_without_simulation_pauses_on_its_clock_before_each_observation() {
    // The same bulldozer run, once as a simulation (it settles for the fake's 0.2 s) and once
    // as hardware (the loop waits `servo.hardware_settle_s` = 0.5 s of the clock instead):
    // the same world, so the same actions and errors, and 0.3 s more per observation.
    let run = |simulated: bool| {
        let mut c = FakePlantConfig::new(sand_left(SAND_EDGE_U), HOME_PX);
        c.erase_below_m = Some(0.01);
        c.simulated = simulated;
        push_run_on(&mut FakePlant::new(c), 3, 2)
    };
    let sim = run(true);
    let hw = run(false);
    assert_eq!(params().servo.hardware_settle_s, 0.5);
    assert_eq!(sim.actions, hw.actions);
    assert_eq!(sim.errors, hw.errors);
    let observations = hw.errors.len() as f64;
    let extra_s = hw.sim_secs - sim.sim_secs;
    assert!(
        (extra_s - 0.3 * observations).abs() < 0.05,
        "{observations} observations, {extra_s} s more on the clock"
    );
}

#[test]
fn hidden_tool_aborts_the_loop_safely() {
    let mut shaper = Shaper::new(
        config(
            PushStrategy::Max,
            vec![ActionKind::Push],
            TerminationRule::Budget,
            3,
            1,
        ),
        params(),
        Workspace::whole_image(),
    )
    .expect("shaper");
    let mut c = FakePlantConfig::new(sand_left(SAND_EDGE_U), HOME_PX);
    c.hide_tool_after_s = Some(1.5);
    let mut plant = FakePlant::new(c);
    let mut rec = MemoryRecorder::default();
    let s = shaper
        .run(&mut plant, &desired_bay(50, 180, 300), &mut rec)
        .expect("the run ends, with a summary");
    assert_eq!(s.termination.rule, StopRule::Aborted);
    assert_eq!(s.termination.k, 1);
    assert!(
        s.termination.detail.contains("tool not detected"),
        "{}",
        s.termination.detail
    );
    assert_eq!(
        plant.commands().last().expect("commands").command,
        VelocityCommand::ZERO
    );
    assert!(rec.events.iter().any(|e| matches!(
        e.kind,
        sandservo_controller::shaping::EventKind::Aborted { .. }
    )));
    assert_eq!(rec.iterations.len(), 1);
    assert!(rec.iterations[0].note.is_some());
}

#[test]
fn strict_rule_stops_the_loop_at_the_first_increase() {
    // The world is scripted: I_k is the k-th background, whatever the tool does. The bay in
    // the desired image is 50 px deep; the backgrounds come at 50, 30 and 10 px of it, then
    // back at 40: e_k falls, falls, rises at k = 4.
    let bay = |depth: u32| {
        let mut img = sand_left(SAND_EDGE_U);
        loop_support::fill_rect(
            &mut img,
            SAND_EDGE_U - depth,
            180,
            SAND_EDGE_U,
            300,
            loop_support::FLOOR,
        );
        img
    };
    let mut c = FakePlantConfig::new(sand_left(SAND_EDGE_U), HOME_PX);
    c.settle_backgrounds = vec![bay(0), bay(20), bay(40), bay(10), bay(45)];
    let mut plant = FakePlant::new(c);
    let mut shaper = Shaper::new(
        config(
            PushStrategy::Max,
            vec![ActionKind::Tap],
            TerminationRule::Strict,
            10,
            5,
        ),
        params(),
        Workspace::whole_image(),
    )
    .expect("shaper");
    let s = shaper
        .run(&mut plant, &desired_bay(50, 180, 300), &mut NullRecorder)
        .expect("run");
    assert!(
        s.errors[0] > s.errors[1] && s.errors[1] > s.errors[2] && s.errors[3] > s.errors[2],
        "{:?}",
        s.errors
    );
    assert_eq!((s.termination.rule, s.termination.k), (StopRule::Strict, 4));
    assert_eq!(s.actions.len(), 3);
    assert!(
        s.actions
            .iter()
            .all(|a| matches!(a.action, Action::Tap { .. }))
    );
}

#[test]
fn operator_drives_the_loop() {
    let op = TerminalOperator::new(Cursor::new(b"a\ns\n".to_vec()), Vec::new());
    let mut shaper = Shaper::new(
        config(
            PushStrategy::Max,
            vec![ActionKind::Push],
            TerminationRule::Budget,
            10,
            2,
        ),
        params(),
        Workspace::whole_image(),
    )
    .expect("shaper")
    .with_operator(Box::new(op));
    let mut plant = bulldozer(sand_left(SAND_EDGE_U));
    let s = shaper
        .run(&mut plant, &desired_bay(50, 180, 300), &mut NullRecorder)
        .expect("run");
    assert_eq!(s.actions.len(), 1);
    assert_eq!(s.actions[0].strategy, Some(PushStrategy::Average));
    assert_eq!(
        (s.termination.rule, s.termination.k),
        (StopRule::Operator, 2)
    );
}

#[test]
fn learned_without_model_fails_before_moving() {
    let mut shaper = Shaper::new(
        config(
            PushStrategy::Learned,
            vec![ActionKind::Push],
            TerminationRule::Budget,
            2,
            0,
        ),
        params(),
        Workspace::whole_image(),
    )
    .expect("shaper");
    let mut plant = still_world(sand_left(SAND_EDGE_U));
    let err = shaper
        .run(&mut plant, &desired_bay(50, 180, 300), &mut NullRecorder)
        .expect_err("no model");
    assert!(err.to_string().contains("learned"), "{err}");
    assert!(plant.commands().is_empty());
}

#[test]
fn recorder_writes_the_output_folder() {
    let dir = temp_dir("recorder");
    let mut rec = FolderRecorder::create(&dir).expect("folder");
    let mut shaper = Shaper::new(
        config(
            PushStrategy::Max,
            vec![ActionKind::Push, ActionKind::Tap],
            TerminationRule::Budget,
            2,
            4,
        ),
        params(),
        Workspace::whole_image(),
    )
    .expect("shaper");
    let mut plant = bulldozer(sand_left(SAND_EDGE_U));
    let mut desired = desired_bay(50, 180, 300);
    draw_tool(&mut desired, HOME_PX);
    let s = shaper.run(&mut plant, &desired, &mut rec).expect("run");
    for name in [
        "desired.png",
        "iter_001.png",
        "iter_002.png",
        "iter_003.png",
    ] {
        assert!(dir.join(name).is_file(), "{name} missing");
    }
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary");
    let json: serde_json::Value = serde_json::from_str(&text).expect("parses");
    for key in [
        "scene",
        "strategy",
        "seed",
        "errors",
        "actions",
        "termination",
        "wall_secs",
        "sim_secs",
    ] {
        assert!(json.get(key).is_some(), "summary.json lacks {key}");
    }
    let errors = json["errors"].as_array().expect("errors list");
    assert_eq!(errors.len(), 3);
    assert!(errors.iter().all(serde_json::Value::is_number));
    let actions = json["actions"].as_array().expect("actions list");
    assert_eq!(actions[0]["type"], "push");
    assert!(actions[0]["start_px"].is_array() && actions[0]["end_px"].is_array());
    assert_eq!(actions[1]["type"], "tap");
    assert!(actions[1]["at_px"].is_array());
    assert_eq!(json["termination"]["rule"], "max_iterations");
    assert_eq!(json["termination"]["k"], 3);
    assert_eq!(json["seed"], 4);
    // The summary reads back into the type it was written from.
    let back: RunSummary = serde_json::from_str(&text).expect("round trip");
    assert_eq!(back.errors, s.errors);
    let events = std::fs::read_to_string(dir.join("events.jsonl")).expect("events");
    let kinds: Vec<String> = events
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).expect("a JSON line");
            v["event"].as_str().expect("named").to_owned()
        })
        .collect();
    assert_eq!(kinds.first().map(String::as_str), Some("started"));
    assert_eq!(kinds.last().map(String::as_str), Some("finished"));
    assert!(kinds.iter().any(|k| k == "leg"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn from_scene_takes_the_robot_protocol_and_overrides() {
    use sandservo_controller::shaping::RunOptions;
    let scene = sandservo_scenes::Scene::builtin("push_small").expect("built-in scene");
    let options = RunOptions {
        strategy: Some(PushStrategy::Average),
        seed: Some(99),
        max_iterations: Some(3),
        ..RunOptions::default()
    };
    let shaper = Shaper::from_scene(&scene, sandservo_controller::Params::default(), &options)
        .expect("shaper");
    let servo = &shaper.params().servo;
    assert_eq!(servo.home_px, scene.robot.home_px);
    assert!((servo.speed_xy_m_per_s - scene.robot.speed_xy_m_per_s).abs() < 1e-12);
    let paper = sandservo_controller::servo::Mounting::paper();
    for (a, b) in servo
        .mounting
        .base_x_in_image
        .iter()
        .chain(&servo.mounting.base_y_in_image)
        .zip(paper.base_x_in_image.iter().chain(&paper.base_y_in_image))
    {
        assert!((a - b).abs() < 1e-12, "{:?}", servo.mounting);
    }
    let c = shaper.config();
    assert_eq!(c.scene, "push_small");
    assert_eq!((c.strategy, c.seed), (PushStrategy::Average, 99));
    assert_eq!(c.termination.max_iterations, 3);
    assert_eq!(c.termination.rule, scene.protocol.termination);
}
