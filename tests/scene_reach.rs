//! A built-in scene's desired state is made with taps the controller can make (Hypothesis 2:
//! the desired shape is feasible by the robot). The loop servos the tool until its contact
//! with the sand is imaged at the tap pixel `T`, and `T` is clipped into the workspace and
//! `servo.image_margin_px` inside the image (`Action::clipped`): a scripted tap whose point,
//! imaged at the robot's `z*`, lies outside that region presses sand the loop cannot reach, and
//! the run is judged against a state it cannot make.

use sandservo::controller::Params;
use sandservo::controller::policy::clip_point_px;
use sandservo::controller::vision::Workspace;
use sandservo::scenes::{Scene, ScriptedAction, Target, builtin};
use sandservo::sim::camera::Camera;

/// Where the tap at `at_m` is imaged at height `z_m`, px.
fn imaged_px(camera: &Camera, at_m: [f64; 2], z_m: f64) -> [f64; 2] {
    let p = camera
        .project([at_m[0], at_m[1], z_m])
        .expect("a tap below the camera is imaged");
    [p.u_px, p.v_px]
}

/// The scripted taps of `scene` the controller cannot make, each with its pixel and where the
/// controller's clipping moves it.
fn unreachable_taps(scene: &Scene) -> Vec<([f64; 2], [f64; 2], [f64; 2])> {
    let Target::Scripted { actions } = &scene.target else {
        return Vec::new();
    };
    let camera = Camera::from_spec(&scene.camera).expect("the scene's camera");
    let size = [camera.width_px(), camera.height_px()];
    let workspace = Workspace::polygon(scene.workspace_px.clone()).expect("the scene's workspace");
    let margin = Params::default().servo.image_margin_px;
    actions
        .iter()
        .filter_map(|a| match *a {
            ScriptedAction::Tap { at_m, bottom_z_m } => {
                let z = bottom_z_m.unwrap_or(scene.robot.tap_height_m);
                let px = imaged_px(&camera, at_m, z);
                let clipped = clip_point_px(px, &workspace, size, margin);
                let moved = (clipped[0] - px[0]).hypot(clipped[1] - px[1]);
                (moved > 0.5).then_some((at_m, px, clipped))
            }
            ScriptedAction::Push { .. } => None,
        })
        .collect()
}

#[test]
fn every_scripted_tap_of_a_builtin_scene_is_one_the_controller_can_make() {
    let mut out_of_reach = Vec::new();
    for b in builtin() {
        let scene = Scene::builtin(b.name).expect("built in");
        for (at_m, px, clipped) in unreachable_taps(&scene) {
            out_of_reach.push(format!(
                "{}: tap at ({:.3}, {:.3}) m is imaged at ({:.0}, {:.0}) px, the loop can reach \
                 ({:.0}, {:.0})",
                b.name, at_m[0], at_m[1], px[0], px[1], clipped[0], clipped[1]
            ));
        }
    }
    assert!(
        out_of_reach.is_empty(),
        "desired states made by taps out of the controller's reach:\n{}",
        out_of_reach.join("\n")
    );
}

#[test]
fn a_tap_beyond_the_image_margin_or_the_workspace_is_found() {
    // The check itself: tap_1 moved 2 cm up puts its top taps above the margin, and one
    // tap left of the workspace's edge (u = 150 px) is out of the arm's reach.
    let mut scene = Scene::builtin("tap_1").expect("built in");
    assert!(unreachable_taps(&scene).is_empty());
    let Target::Scripted { actions } = &mut scene.target else {
        panic!("tap_1 is scripted");
    };
    for a in actions.iter_mut() {
        if let ScriptedAction::Tap { at_m, .. } = a {
            at_m[1] += 0.03;
        }
    }
    actions.push(ScriptedAction::Tap {
        at_m: [-0.12, 0.0],
        bottom_z_m: None,
    });
    let found = unreachable_taps(&scene);
    assert!(found.iter().any(|(_, px, _)| px[1] < 24.0), "{found:?}");
    assert!(found.iter().any(|(_, px, _)| px[0] < 150.0), "{found:?}");
}
