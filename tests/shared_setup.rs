//! A benchmark's runs of one scene and seed share its set-up (`scenario::prepare_from`): the
//! world made from the shared set-up is the one a fresh `prepare` makes, bit for bit, and it
//! goes on alike (same image, same grains after the same push), and whole runs made through
//! `bench-policies` with a shared set-up equal runs made alone.

mod common;

use sandservo::scenes::{Scene, ScriptedAction};
use sandservo::sim::SimConfig;
use sandservo::sim::render::RenderConfig;
use sandservo::sim::scenario::{self, Scenario};
use sandservo::sim::script::{ScriptParams, run_action};

fn with_setup(scene: &Scene) -> Option<(Scenario, scenario::SceneSetup)> {
    common::or_skip(
        &scene.name,
        scenario::prepare_with_setup(scene, SimConfig::default(), RenderConfig::default()),
    )
}

fn step_and_look(s: &mut Scenario, scene: &Scene) -> (Vec<u8>, Vec<[f32; 3]>) {
    let push = ScriptedAction::Push {
        from_m: [0.03, 0.0],
        to_m: [-0.06, 0.0],
        yaw_rad: 0.0,
    };
    run_action(&mut s.world, &push, &ScriptParams::from_robot(&scene.robot)).expect("push");
    let img = s.renderer.render(&s.world.view()).expect("renders").rgb;
    (img.into_raw(), s.world.grain_centers_m().to_vec())
}

#[test]
fn a_world_from_a_shared_setup_is_the_freshly_prepared_one() {
    let scene = Scene::builtin("push_small").expect("built in");
    let Some((mut fresh, setup)) = with_setup(&scene) else {
        return;
    };
    let mut shared = scenario::prepare_from(
        &scene,
        SimConfig::default(),
        RenderConfig::default(),
        &setup,
    )
    .expect("from the set-up");
    assert_eq!(fresh.desired.as_raw(), shared.desired.as_raw());
    assert_eq!(
        fresh.world.grain_centers_m(),
        shared.world.grain_centers_m()
    );
    let first = |s: &mut Scenario| s.renderer.render(&s.world.view()).expect("renders").rgb;
    assert_eq!(
        first(&mut fresh).as_raw(),
        first(&mut shared).as_raw(),
        "I_1"
    );
    let (img_a, grains_a) = step_and_look(&mut fresh, &scene);
    let (img_b, grains_b) = step_and_look(&mut shared, &scene);
    assert_eq!(grains_a, grains_b, "the same push moves the same grains");
    assert!(img_a == img_b, "and the camera sees the same");
    // A set-up of another scene is refused, not silently used.
    let other = Scene::builtin("tap_small").expect("built in");
    assert!(
        scenario::prepare_from(
            &other,
            SimConfig::default(),
            RenderConfig::default(),
            &setup
        )
        .is_err()
    );
}
