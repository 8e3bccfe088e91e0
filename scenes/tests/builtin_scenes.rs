//! Every built-in scene parses and validates, and malformed scene files are rejected with an
//! error that names the file and the offending field.

use sandservo_scenes::{Scene, SceneError, builtin};
use std::path::Path;

#[test]
fn every_builtin_scene_parses_and_validates() {
    assert!(builtin().len() >= 3);
    for b in builtin() {
        let scene = Scene::builtin(b.name).unwrap_or_else(|e| panic!("{}: {e}", b.name));
        assert_eq!(scene.name, b.name, "file name and `name` field agree");
        assert!(
            !scene.description.is_empty(),
            "{} has a description",
            b.name
        );
    }
}

#[test]
fn builtin_names_are_unique() {
    let mut names: Vec<_> = builtin().iter().map(|b| b.name).collect();
    names.sort_unstable();
    names.dedup();
    assert_eq!(names.len(), builtin().len());
}

fn push_small_with(find: &str, replace: &str) -> String {
    let text = builtin()
        .iter()
        .find(|b| b.name == "push_small")
        .map(|b| b.toml)
        .expect("push_small is built in");
    assert!(text.contains(find), "fixture text `{find}` present");
    text.replacen(find, replace, 1)
}

#[test]
fn negative_radius_is_rejected_naming_file_and_field() {
    let text = push_small_with("grain_radius_m = 0.004", "grain_radius_m = -0.004");
    let err =
        Scene::from_toml_str(&text, Path::new("bad/radius.toml")).expect_err("must be rejected");
    let msg = err.to_string();
    assert!(matches!(err, SceneError::Invalid { .. }), "{msg}");
    assert!(msg.contains("bad/radius.toml"), "{msg}");
    assert!(msg.contains("material.grain_radius_m"), "{msg}");
}

#[test]
fn bed_outside_the_box_is_rejected() {
    let text = push_small_with("x_m = [-0.12, -0.02]", "x_m = [-0.30, -0.02]");
    let msg = Scene::from_toml_str(&text, Path::new("wide.toml"))
        .expect_err("must be rejected")
        .to_string();
    assert!(msg.contains("initial.region.x_m"), "{msg}");
    assert!(msg.contains("outside the sandbox"), "{msg}");
}

#[test]
fn malformed_toml_names_the_file_and_key() {
    let text = push_small_with("wall_height_m = 0.05", "wall_height_m = \"tall\"");
    let err = Scene::from_toml_str(&text, Path::new("typo.toml")).expect_err("must be rejected");
    let msg = err.to_string();
    assert!(matches!(err, SceneError::Parse { .. }), "{msg}");
    assert!(msg.contains("typo.toml"), "{msg}");
    assert!(msg.contains("wall_height_m"), "{msg}");
    let line = text
        .lines()
        .position(|l| l.starts_with("wall_height_m"))
        .expect("fixture line")
        + 1;
    assert!(msg.contains(&format!("line {line}")), "{msg}");
}

#[test]
fn unknown_fields_are_rejected() {
    let text = push_small_with("seed = 7", "seed = 7\ncolour = \"red\"");
    let msg = Scene::from_toml_str(&text, Path::new("extra.toml"))
        .expect_err("must be rejected")
        .to_string();
    assert!(msg.contains("colour"), "{msg}");
}

#[test]
fn unknown_scene_lists_the_builtins() {
    let msg = Scene::load("no_such_scene")
        .expect_err("must be rejected")
        .to_string();
    assert!(msg.contains("push_small"), "{msg}");
}

#[test]
fn schedule_repeats_its_last_entry() {
    let scene = Scene::builtin("push_small").expect("built in");
    let p = &scene.protocol;
    assert_eq!(p.scheduled(1), p.schedule[0]);
    assert_eq!(p.scheduled(100), *p.schedule.last().expect("non-empty"));
}

#[test]
fn the_initial_surface_is_the_kinds_unless_the_scene_names_one() {
    use sandservo_scenes::SandSurface;
    // A flat bed is settled; a loose bed loose (tap_2); either can be named.
    let bed = Scene::builtin("push_small").expect("built in");
    assert_eq!(bed.initial.surface(), SandSurface::Settled);
    assert_eq!(
        Scene::builtin("tap_2").expect("built in").initial.surface(),
        SandSurface::Loose
    );
    let text = push_small_with(
        "kind = \"flat_bed\"",
        "kind = \"flat_bed\"\nsurface = \"loose\"",
    );
    let scene = Scene::from_toml_str(&text, Path::new("loose_bed.toml")).expect("valid");
    assert!(scene.initial.is_loose());
    // A surface the sand cannot have is refused, naming it.
    let text = push_small_with(
        "kind = \"flat_bed\"",
        "kind = \"flat_bed\"\nsurface = \"wet\"",
    );
    let msg = Scene::from_toml_str(&text, Path::new("wet.toml"))
        .expect_err("must be rejected")
        .to_string();
    assert!(msg.contains("wet.toml"), "{msg}");
    assert!(msg.contains("unknown variant `wet`"), "{msg}");
}

const FLAT_BED: &str =
    "kind = \"flat_bed\"\nregion = { x_m = [-0.12, -0.02], y_m = [-0.07, 0.07] }\nheight_m = 0.016";

#[test]
fn contour_and_image_beds_parse_from_toml() {
    use sandservo_scenes::InitialSand;
    let text = push_small_with(
        FLAT_BED,
        "kind = \"contour\"\nregion = { x_m = [-0.12, 0.0], y_m = [-0.07, 0.07] }\n\
         height_m = 0.016\ncontour_px = [[300.0, 100.0], [310.0, 240.0], [300.0, 380.0]]\n\
         sand_px = [200.0, 240.0]",
    );
    let scene = Scene::from_toml_str(&text, Path::new("contour.toml")).expect("valid");
    let InitialSand::Contour {
        contour_px,
        sand_px,
        ..
    } = &scene.initial
    else {
        panic!("a contour bed: {:?}", scene.initial);
    };
    assert_eq!(contour_px.len(), 3);
    assert!((sand_px[0] - 200.0).abs() < 1e-12 && (sand_px[1] - 240.0).abs() < 1e-12);
    assert!((scene.initial.top_height_m() - 0.016).abs() < 1e-12);

    // An image bed's path is relative to the scene file.
    let text = push_small_with(
        FLAT_BED,
        "kind = \"image\"\nregion = { x_m = [-0.12, 0.0], y_m = [-0.07, 0.07] }\n\
         height_m = 0.016\npath = \"photos/ref.png\"",
    );
    let scene = Scene::from_toml_str(&text, Path::new("exp/from_photo.toml")).expect("valid");
    let InitialSand::Image { path, .. } = &scene.initial else {
        panic!("an image bed: {:?}", scene.initial);
    };
    assert_eq!(path, Path::new("exp/photos/ref.png"));
}

#[test]
fn bad_contour_beds_are_refused_naming_the_field() {
    let contour = |pts: &str, sand: &str| {
        push_small_with(
            FLAT_BED,
            &format!(
                "kind = \"contour\"\nregion = {{ x_m = [-0.12, 0.0], y_m = [-0.07, 0.07] }}\n\
                 height_m = 0.016\ncontour_px = {pts}\nsand_px = {sand}"
            ),
        )
    };
    for (what, text, field) in [
        (
            "one point",
            contour("[[300.0, 100.0]]", "[200.0, 240.0]"),
            "initial.contour_px",
        ),
        (
            "outside the image",
            contour("[[300.0, 100.0], [900.0, 240.0]]", "[200.0, 240.0]"),
            "initial.contour_px",
        ),
        (
            "all one point",
            contour("[[300.0, 100.0], [300.0, 100.0]]", "[200.0, 240.0]"),
            "initial.contour_px",
        ),
        (
            "sand pixel outside",
            contour("[[300.0, 100.0], [310.0, 240.0]]", "[-5.0, 240.0]"),
            "initial.sand_px",
        ),
    ] {
        let msg = Scene::from_toml_str(&text, Path::new("bad.toml"))
            .expect_err(what)
            .to_string();
        assert!(msg.contains(field), "{what}: {msg}");
    }
    let text = push_small_with(
        FLAT_BED,
        "kind = \"outline\"\nregion = { x_m = [-0.12, 0.0], y_m = [-0.07, 0.07] }\n\
         height_m = 0.016\npolygons_px = [[[1.0, 1.0], [2.0, 2.0]]]",
    );
    let msg = Scene::from_toml_str(&text, Path::new("bad.toml"))
        .expect_err("a two-point polygon")
        .to_string();
    assert!(msg.contains("initial.polygons_px[0]"), "{msg}");
}
