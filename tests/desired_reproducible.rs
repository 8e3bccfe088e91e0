//! Every built-in scene loads, builds and makes its desired image `I*`; the same seed makes the
//! same `I*` bit for bit (and the same ground truth), and `I*` differs from the initial image.
//! The two builds of a scene run on two threads. The C (the main job's scene) is built with its
//! whole script; the other letters' scripts are cut to their first pushes here (a whole script
//! takes ~1 min a build, the property is the code's, and `tests/letter_scenes.rs` builds each
//! letter with its whole script).

mod common;

use common::prepare_or_skip as prepare;
use sandservo::scenes::{Scene, Target, builtin};

/// Scripted pushes kept of a longer script (but the main job's).
const MAX_SCRIPTED_ACTIONS: usize = 3;

/// The scene built with its whole script.
const MAIN_JOB_SCENE: &str = "push_c";

#[test]
fn every_builtin_scene_makes_the_same_desired_image_from_the_same_seed() {
    let names: Vec<&str> = builtin().iter().map(|b| b.name).collect();
    assert!(!names.is_empty());
    for name in names {
        let mut scene = Scene::builtin(name).expect("built in");
        if let Target::Scripted { actions } = &mut scene.target
            && name != MAIN_JOB_SCENE
        {
            actions.truncate(MAX_SCRIPTED_ACTIONS);
        }
        let (a, b) = std::thread::scope(|s| {
            let other = s.spawn(|| prepare(&scene));
            (prepare(&scene), other.join().expect("the second build"))
        });
        let Some(mut a) = a else {
            return;
        };
        let b = b.expect("prepared once, prepared twice");
        assert!(
            a.desired.as_raw() == b.desired.as_raw(),
            "{name}: the same seed gives another I*"
        );
        assert_eq!(
            a.desired_heightmap.as_ref().map(|h| &h.height_m),
            b.desired_heightmap.as_ref().map(|h| &h.height_m),
            "{name}: the same seed gives another desired state"
        );
        let initial = a.renderer.render(&a.world.view()).expect("renders").rgb;
        let changed = initial
            .as_raw()
            .iter()
            .zip(a.desired.as_raw())
            .filter(|(x, y)| x.abs_diff(**y) > 30)
            .count();
        eprintln!("{name}: {changed} channel values differ by > 30 between I_1 and I*");
        assert!(changed > 1000, "{name}: I* looks like the initial image");
    }
}
