//! Every built-in scene loads, builds and makes its desired image `I*`; the same seed makes the
//! same `I*` bit for bit (and the same ground truth), and `I*` differs from the initial image.
//! The two builds of a scene run on two threads. Scripts are cut to their first and last
//! actions here: the settling and those actions exercise every kind of initial sand and action
//! (a push+tap script taps first and pushes last), the property is the code's, and a whole
//! script adds up to a minute a build
//! (`tests/letter_scenes.rs` builds each letter with its whole script, `tests/look_realism.rs`
//! the C, `tap_2` and `pt_3`).

mod common;

use common::prepare_or_skip as prepare;
use sandservo::scenes::{Scene, Target, builtin};

/// Scripted actions kept at each end of a longer script.
const KEPT_ACTIONS_EACH_END: usize = 2;

#[test]
fn every_builtin_scene_makes_the_same_desired_image_from_the_same_seed() {
    let names: Vec<&str> = builtin().iter().map(|b| b.name).collect();
    assert!(!names.is_empty());
    for name in names {
        let mut scene = Scene::builtin(name).expect("built in");
        if let Target::Scripted { actions } = &mut scene.target
            && actions.len() > 2 * KEPT_ACTIONS_EACH_END
        {
            actions.drain(KEPT_ACTIONS_EACH_END..actions.len() - KEPT_ACTIONS_EACH_END);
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
