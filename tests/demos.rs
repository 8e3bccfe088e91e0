//! Synthetic demonstrations and the paper's triplet extraction, end to end on the simulator:
//! a recorded scripted push is recovered from its frames, and a retreat over the floor gives
//! no triplets.

use std::sync::Arc;

use image::RgbImage;
use sandservo::controller::Params;
use sandservo::controller::dataset::extract::extract;
use sandservo::controller::vision::{Vision, Workspace};
use sandservo::demos::{DemoConfig, record_scene};
use sandservo::scenes::Scene;

#[test]
fn extraction_recovers_a_recorded_push_and_finds_nothing_in_a_retreat() {
    let scene = Scene::builtin("push_small").expect("built-in scene");
    let config = DemoConfig {
        pushes: 1,
        ..DemoConfig::default()
    };
    let mut frames: Vec<Arc<RgbImage>> = Vec::new();
    let rec = record_scene(&scene, &config, &mut |i, f| {
        assert_eq!(i as usize, frames.len(), "frames arrive in order");
        frames.push(Arc::clone(&f.image));
        Ok(())
    })
    .expect("records");
    assert_eq!(rec.frames as usize, frames.len());
    let push = &rec.pushes[0];
    let images: Vec<RgbImage> = frames.iter().map(|f| (**f).clone()).collect();
    let vision = Vision::new(
        Params::default(),
        Workspace::polygon(scene.workspace_px.clone()).expect("workspace"),
    )
    .expect("vision");

    // The frames a person would label "pushing".
    let [a, b] = push.labelled_frames;
    let labelled = |i: usize| (a..=b).contains(&(i as u64));
    let found = extract(&vision, images.as_slice(), Some(&labelled)).expect("extracts");
    let t = &found.triplets;
    assert!(
        !t.actions.is_empty(),
        "no triplets from a push: {:?}",
        found.sets
    );
    // The longest extracted push spans the scripted one: start and end within a tool
    // half-width (the tip is 24 mm x 20 mm, ~40 x 33 px; its half-width is ~16 px).
    let longest = t
        .actions
        .iter()
        .max_by(|x, y| {
            let d = |p: &[f64; 4]| (p[2] - p[0]).hypot(p[3] - p[1]);
            d(x).total_cmp(&d(y))
        })
        .expect("one");
    let half_width_px = 16.0;
    let d = |p: [f64; 2], q: [f64; 2]| (p[0] - q[0]).hypot(p[1] - q[1]);
    let (s, e) = ([longest[0], longest[1]], [longest[2], longest[3]]);
    eprintln!(
        "scripted {:?} -> {:?}; extracted {s:?} -> {e:?}; {} triplets in {} sets",
        push.start_px,
        push.end_px,
        t.actions.len(),
        found.sets.len()
    );
    assert!(
        d(s, push.start_px) < half_width_px,
        "start {s:?} vs {:?}",
        push.start_px
    );
    assert!(
        d(e, push.end_px) < half_width_px,
        "end {e:?} vs {:?}",
        push.end_px
    );
    // Every triplet moves the tool by more than tau_u.
    let tau_u = vision.params().push.tool_motion_threshold_px;
    assert!(
        t.actions
            .iter()
            .all(|p| (p[2] - p[0]).hypot(p[3] - p[1]) > tau_u)
    );

    // A pure retreat: the tool travelling back over the floor and pausing, after it has left
    // the sand (the second half of the retreat), taken whole, unlabelled.
    let [r0, r1] = push.retreat_frames;
    let mid = r0 + (r1 - r0) / 2;
    let retreat: Vec<RgbImage> = images[mid as usize..=r1 as usize].to_vec();
    let none = extract(&vision, retreat.as_slice(), None).expect("extracts");
    assert!(none.track.len() > 10, "the tool is visible in the retreat");
    assert!(
        none.triplets.actions.is_empty(),
        "{} triplets in a retreat: {:?}",
        none.triplets.actions.len(),
        none.sets
    );
}
