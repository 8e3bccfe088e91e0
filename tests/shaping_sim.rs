//! The paper's closed loop on the simulator: pushing with the maximum strategy lowers the image
//! error and brings the sand's ground-truth outline toward the desired one; tapping lowers the
//! sand; the same seed gives the same actions and error trajectory. The controller sees only
//! rendered images and the tool height; ground truth is read here for the checks alone.

mod common;

use sandservo::controller::Params;
use sandservo::controller::params::Retap;
use sandservo::controller::plant::sim::{SimPlant, SimPlantConfig};
use sandservo::controller::policy::Action;
use sandservo::controller::shaping::{MemoryRecorder, RunOptions, RunSummary, Shaper, StopRule};
use sandservo::scenes::{Scene, Target, TerminationRule};
use sandservo::sim::Heightmap;
use sandservo::sim::camera::Camera;
use sandservo::sim::scenario::TRUTH_CELL_M;
use sandservo::sim::tool::ToolShape;
use sandservo::truth::truth_probe;

use common::prepare_or_skip as prepare;

/// Runs `scene` on the simulator; also returns the plant (ground truth) and the initial
/// heightmap.
fn run(scene: &Scene, options: &RunOptions) -> Option<(RunSummary, SimPlant, Heightmap)> {
    let prepared = prepare(scene)?;
    let (mut plant, desired) =
        SimPlant::from_scenario(prepared, scene, SimPlantConfig::default()).expect("plant");
    let initial = plant.world().heightmap(TRUTH_CELL_M);
    let mut shaper = Shaper::from_scene(scene, Params::default(), options).expect("controller");
    let mut recorder = MemoryRecorder::default();
    let summary = shaper
        .run(&mut plant, &desired, &mut recorder)
        .expect("run");
    Some((summary, plant, initial))
}

#[test]
fn push_max_lowers_the_error_and_moves_the_contour_toward_the_desired_one() {
    let scene = Scene::builtin("push_small").expect("built in");
    // The paper's pushing protocol: up to 5 pushes, stopped by e_{k+1} > e_k.
    let options = RunOptions {
        max_iterations: Some(5),
        termination: Some(TerminationRule::Strict),
        ..RunOptions::default()
    };
    let Some(prepared) = prepare(&scene) else {
        return;
    };
    let desired_truth = prepared
        .desired_heightmap
        .clone()
        .expect("scripted target has ground truth");
    let (plant, desired) =
        SimPlant::from_scenario(prepared, &scene, SimPlantConfig::default()).expect("plant");
    let mut probe = truth_probe(plant, Some(desired_truth));
    let mut shaper = Shaper::from_scene(&scene, Params::default(), &options).expect("controller");
    let summary = shaper
        .run(&mut probe, &desired, &mut MemoryRecorder::default())
        .expect("run");
    let e = &summary.errors;
    eprintln!(
        "e_k = {e:?}, IoU_k = {:?}, {:?}",
        probe.hooks().iou_per_observation(),
        summary.termination
    );
    assert_ne!(
        summary.termination.rule,
        StopRule::Aborted,
        "{}",
        summary.termination.detail
    );
    assert!(e.len() >= 3, "at least two pushes ran: {e:?}");
    assert_eq!(
        probe.hooks().iou_per_observation().len(),
        e.len(),
        "one ground-truth measurement per observation"
    );
    let (best, e_best) = e
        .iter()
        .copied()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .expect("errors");
    assert!(e_best < e[0], "e_k decreases: {e:?}");
    assert!(
        probe.hooks().iou_per_observation()[best] > probe.hooks().iou_per_observation()[0],
        "where e_k is lowest the outline is nearer the desired one: IoU {:?}",
        probe.hooks().iou_per_observation()
    );
    assert_eq!(probe.inner().world().grains_accounting().lost, 0);
    // The simulated plant reports where each iteration's wall time went.
    let split = summary.wall_split().expect("iterations with actions");
    let (physics, render) = (
        split.physics_s.expect("physics time"),
        split.render_s.expect("render time"),
    );
    assert!(
        physics > 0.0 && render > 0.0 && split.vision_s > 0.0,
        "{split:?}"
    );
    for it in summary
        .iterations
        .iter()
        .filter(|it| it.execution.is_some())
    {
        let w = &it.wall;
        let parts = w.physics_s.unwrap_or(0.0) + w.render_s.unwrap_or(0.0) + w.vision_s;
        assert!(parts <= w.total_s() + 1e-6, "the parts are disjoint: {w:?}");
        let [frames, sand_frames] = w.frames.expect("frames counted");
        assert!(
            frames > 0 && sand_frames > 0 && sand_frames <= frames,
            "{:?}",
            it.wall
        );
    }
}

/// What a tap_small run gives a test: the summary, the ground-truth height error at each
/// image, the tap positions on the floor, and the initial and desired heightmaps.
type TapSmallRun = (RunSummary, Vec<f64>, Vec<[f64; 2]>, [Heightmap; 2]);

/// Runs tap_small for six taps with these parameters.
fn tap_small_run(params: Params) -> Option<TapSmallRun> {
    let scene = Scene::builtin("tap_small").expect("built in");
    let options = RunOptions {
        max_iterations: Some(6),
        termination: Some(TerminationRule::Budget),
        ..RunOptions::default()
    };
    let prepared = prepare(&scene)?;
    let desired_truth = prepared.desired_heightmap.clone().expect("scripted target");
    let initial_truth = prepared.world.heightmap(TRUTH_CELL_M);
    let (plant, desired) =
        SimPlant::from_scenario(prepared, &scene, SimPlantConfig::default()).expect("plant");
    let mut probe = truth_probe(plant, Some(desired_truth.clone()));
    let mut shaper = Shaper::from_scene(&scene, params, &options).expect("controller");
    let summary = shaper
        .run(&mut probe, &desired, &mut MemoryRecorder::default())
        .expect("run");
    let camera = Camera::from_spec(&scene.camera).expect("camera");
    let taps_m = summary
        .actions
        .iter()
        .filter_map(|a| match a.action {
            Action::Tap { at_px } => camera
                .unproject_to_plane(at_px[0], at_px[1], 0.0)
                .map(|p| [p[0], p[1]]),
            Action::Push { .. } => None,
        })
        .collect();
    assert_eq!(probe.inner().world().grains_accounting().lost, 0);
    Some((
        summary,
        probe.hooks().height_rms_mm_per_observation().to_vec(),
        taps_m,
        [initial_truth, desired_truth],
    ))
}

#[test]
fn tapping_flattens_the_pile_toward_the_desired_state() {
    let Some((summary, rms_mm, taps_m, truths)) = tap_small_run(Params::default()) else {
        return;
    };
    eprintln!(
        "e_k = {:?}, height RMS error {rms_mm:.2?} mm",
        summary.errors
    );
    assert_ne!(
        summary.termination.rule,
        StopRule::Aborted,
        "{}",
        summary.termination.detail
    );
    // The taps land where the scripted taps changed the sand (the initial and desired
    // heights differ by more than 2 mm within the tool's footprint, 24 x 20 mm, of the tap),
    // on more than one cell: a cell a tap could not improve is left for the next.
    let [initial, wanted] = &truths;
    // The tip's footprint in heightmap cells (its x along the world's x at yaw 0).
    let [hx, hy, _] = ToolShape::default().tip_half_extents_m;
    let reach = |half_m: f64| (half_m / TRUTH_CELL_M).round() as i32;
    let (nx, ny) = (reach(hx), reach(hy));
    let changed_under = |t: [f64; 2]| {
        (-nx..=nx).any(|i| {
            (-ny..=ny).any(|j| {
                let x = t[0] + TRUTH_CELL_M * f64::from(i);
                let y = t[1] + TRUTH_CELL_M * f64::from(j);
                (initial.at(x, y) - wanted.at(x, y)).abs() > 0.002
            })
        })
    };
    assert_eq!(taps_m.len(), 6, "six taps");
    for t in &taps_m {
        assert!(
            changed_under(*t),
            "tap at {t:?} m: the desired state differs from the initial one under it"
        );
    }
    let mut cells: Vec<[i64; 2]> = taps_m
        .iter()
        .map(|t| [(t[0] * 1e4).round() as i64, (t[1] * 1e4).round() as i64])
        .collect();
    cells.sort_unstable();
    cells.dedup();
    assert!(cells.len() >= 3, "the taps move on: {taps_m:?}");
    // Ground truth: the sand comes closer to the desired heights.
    let (first, last) = (rms_mm[0], *rms_mm.last().expect("errors"));
    assert!(
        last < 0.9 * first,
        "the height error falls by a tenth or more: {first:.2} -> {last:.2} mm"
    );
}

#[test]
fn eq_13_alone_taps_one_cell_for_ever_on_tap_small() {
    // Why `tap.retap` exists: with eq. 13 as the paper writes it, the cell darkened by the
    // pile's shade wins every time, and a tap to z* there changes nothing.
    let mut params = Params::default();
    params.tap.retap = Retap::Always;
    let Some((summary, rms_mm, taps_m, _)) = tap_small_run(params) else {
        return;
    };
    eprintln!("eq. 13 alone: taps {taps_m:.3?}, height RMS error {rms_mm:.2?} mm");
    assert_eq!(summary.actions.len(), 6);
    assert!(
        taps_m
            .iter()
            .all(|t| (t[0] - taps_m[0][0]).abs() < 1e-9 && (t[1] - taps_m[0][1]).abs() < 1e-9),
        "one cell: {taps_m:?}"
    );
}

#[test]
fn same_seed_gives_the_same_actions_and_errors() {
    let scene = Scene::builtin("push_small").expect("built in");
    let options = RunOptions {
        max_iterations: Some(2),
        termination: Some(TerminationRule::Budget),
        seed: Some(5),
        ..RunOptions::default()
    };
    let Some((a, _, _)) = run(&scene, &options) else {
        return;
    };
    let Some((b, _, _)) = run(&scene, &options) else {
        return;
    };
    assert_eq!(a.errors, b.errors);
    assert_eq!(
        serde_json::to_string(&a.actions).expect("json"),
        serde_json::to_string(&b.actions).expect("json")
    );
}

#[test]
fn the_learned_strategy_with_the_shipped_model_pushes_into_the_sand() {
    let scene = Scene::builtin("push_small").expect("built in");
    let options = RunOptions {
        strategy: Some(sandservo::scenes::PushStrategy::Learned),
        max_iterations: Some(2),
        termination: Some(TerminationRule::Budget),
        seed: Some(3),
        ..RunOptions::default()
    };
    let Some(prepared) = prepare(&scene) else {
        return;
    };
    let (mut plant, desired) =
        SimPlant::from_scenario(prepared, &scene, SimPlantConfig::default()).expect("plant");
    let model = sandservo::models::default_push_model().expect("the shipped model loads");
    let mut shaper = Shaper::from_scene(&scene, Params::default(), &options)
        .expect("controller")
        .with_push_model(Box::new(model));
    let mut recorder = MemoryRecorder::default();
    let summary = shaper
        .run(&mut plant, &desired, &mut recorder)
        .expect("run");
    assert_eq!(summary.actions.len(), 2, "{:?}", summary.termination);
    for a in &summary.actions {
        let &Action::Push {
            start_px, end_px, ..
        } = &a.action
        else {
            panic!("a tap from the push strategy: {a:?}");
        };
        // push_small's sand lies left of the floor where the tool waits: the model, trained
        // on demonstrations that push into the sand from the tool's side, pushes toward -u.
        assert!(
            end_px[0] < start_px[0] - 5.0,
            "push {start_px:?} -> {end_px:?} does not go into the sand"
        );
        assert!(start_px.iter().chain(&end_px).all(|x| x.is_finite()));
    }
}

/// A model that always starts its push at the image's right edge, on the contour's middle
/// row, and ends it 40 px inside the sand: the far starts the shipped model predicts on the
/// letters.
struct EdgeStartModel;

impl sandservo::controller::policy::PushModel for EdgeStartModel {
    fn predict(
        &self,
        current: &[[f64; 2]],
        _near: &[[f64; 2]],
    ) -> sandservo::controller::error::Result<[f64; 4]> {
        let mid = current[current.len() / 2];
        Ok([634.0, mid[1], mid[0] - 40.0, mid[1]])
    }
}

#[test]
fn a_learned_push_from_the_image_edge_keeps_the_tool_in_view() {
    // S at u = 634 puts the approach point B beyond the image's edge; clipped to the edge, the
    // tool was lost there (the tip's visible part lags inward and the servo drives it out).
    // Targets are kept servo.image_margin_px inside the image, so the push is made. push_c:
    // its sandbox and workspace reach the image's edge (its script cut to three pushes: the
    // desired shape does not matter here, and the whole script takes ~1 min).
    let mut scene = Scene::builtin("push_c").expect("built in");
    if let Target::Scripted { actions } = &mut scene.target {
        actions.truncate(3);
    }
    let options = RunOptions {
        strategy: Some(sandservo::scenes::PushStrategy::Learned),
        max_iterations: Some(1),
        termination: Some(TerminationRule::Budget),
        seed: Some(1),
        ..RunOptions::default()
    };
    let Some(prepared) = prepare(&scene) else {
        return;
    };
    let (mut plant, desired) =
        SimPlant::from_scenario(prepared, &scene, SimPlantConfig::default()).expect("plant");
    let params = Params::default();
    let margin = params.servo.image_margin_px;
    let mut shaper = Shaper::from_scene(&scene, params, &options)
        .expect("controller")
        .with_push_model(Box::new(EdgeStartModel));
    let mut recorder = MemoryRecorder::default();
    let summary = shaper
        .run(&mut plant, &desired, &mut recorder)
        .expect("run");
    assert_eq!(
        summary.actions.len(),
        1,
        "the push was not made: {:?}",
        summary.termination
    );
    assert_ne!(summary.termination.rule, StopRule::Aborted);
    let a = &summary.actions[0];
    let Action::Push { start_px, .. } = a.action else {
        panic!("not a push: {a:?}");
    };
    assert!(a.clipped, "the edge start is clipped: {a:?}");
    assert!(
        (start_px[0] - (639.0 - margin)).abs() < 1e-9,
        "start {start_px:?} is not kept {margin} px inside the image"
    );
}
