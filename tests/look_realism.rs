//! Rendered images look like the real ones: the look statistics (luminance autocorrelation,
//! high-pass and V std, contour roughness, floor noise) of the settled initial state and the
//! desired state on two packings of the C, `tap_1`, `tap_2` and `pt_3` fall inside the real images
//! ranges (every letter's, on seed 1, in `tests/letter_scenes.rs`), and the real images
//! themselves satisfy the contract (so it measures what the real camera shows). A tapped
//! square in loose sand shows smoother than the sand around it, on the real camera and on
//! tap_2's desired image. The image
//! error lives on the paper's scale: two frames of one state are closer than the initial and
//! the desired state, which lie as far apart as the paper's initial errors.

use sandservo::controller::metrics::{RegionTexture, region_texture};
use sandservo::realism::{self, LookContract};
use sandservo::scenes::{Scene, real_data};
use sandservo::sim::render::ENV_REQUIRE_ADAPTER;

/// The full-size scenes whose error scale is checked: the C (a build of a letter takes ~1 min,
/// and the three letters measure alike, README "The camera against the real one"), and of the
/// tapping and the push+tap experiments the one whose `e(I_1, I*)` lies nearest the scale's
/// lower bound (`tap_1` and `pt_3` 0.509 on seed 1; README "Tapping and push+tap"), and
/// `tap_2`, whose pressed square is checked against its loose sand.
fn full_size_scenes() -> Vec<Scene> {
    ["push_c", "tap_1", "tap_2", "pt_3"]
        .into_iter()
        .map(|n| Scene::builtin(n).expect("built in"))
        .collect()
}

fn renders_or_skip(test: &str, scene: &Scene) -> Option<realism::SceneRenders> {
    match realism::render_scene(scene, 1, 2) {
        Ok(r) => Some(r),
        Err(e) => {
            let no_adapter = format!("{e:#}").contains("no wgpu adapter");
            if no_adapter && !std::env::var(ENV_REQUIRE_ADAPTER).is_ok_and(|v| v == "1") {
                eprintln!("{test}: skipped: {e:#}");
                None
            } else {
                panic!("{test}: {}: {e:#}", scene.name)
            }
        }
    }
}

#[test]
fn real_images_satisfy_the_look_contract() {
    let test = "real_images_satisfy_the_look_contract";
    let Some(dir) = real_data::dir_or_skip(test) else {
        return;
    };
    let contract = LookContract::default();
    let real = realism::real_images(&dir).expect("real images");
    assert!(real.len() >= 5, "{test}: {} real images", real.len());
    for r in &real {
        let s = realism::look(&r.name, &r.rgb).expect("statistics");
        eprintln!("{test}: {}: {s:?}", r.name);
        let mut v = contract.violations(&s);
        // The tapped target's contour is the one real exception to the roughness bound
        // (pushed and settled sand only).
        if r.name == "ref_tap2.png" {
            v.retain(|f| !f.starts_with("contour roughness"));
        }
        assert!(v.is_empty(), "{test}: {}: {v:?}", r.name);
    }
}

/// `ref_tap2.png`'s pressed square (inside the square tap_2's script presses too: taps at
/// x -0.025..0.035 m, y 0.045..0.125 m, ~u 258-399, v 11-181 px on tap_2's camera), and the
/// loose sand left of it and below it, pixels `[u0, u1, v0, v1]`.
const PRESSED_SQUARE_PX: [u32; 4] = [285, 395, 25, 165];
const LOOSE_LEFT_PX: [u32; 4] = [150, 250, 25, 165];
const LOOSE_BELOW_PX: [u32; 4] = [285, 395, 230, 400];

/// The fine texture of the pressed square and the mean of the two loose rectangles'.
fn pressed_and_loose(img: &image::RgbImage) -> (RegionTexture, f64) {
    let at = |r: [u32; 4]| region_texture(img, r[0]..r[1], r[2]..r[3]).expect("region");
    let loose = 0.5 * (at(LOOSE_LEFT_PX).highpass_std_dn + at(LOOSE_BELOW_PX).highpass_std_dn);
    (at(PRESSED_SQUARE_PX), loose)
}

#[test]
fn the_real_pressed_square_is_smoother_than_the_loose_sand() {
    let test = "the_real_pressed_square_is_smoother_than_the_loose_sand";
    let Some(dir) = real_data::dir_or_skip(test) else {
        return;
    };
    let path = dir.join("images/ref_tap2.png");
    let img = image::open(&path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgb8();
    let (square, loose) = pressed_and_loose(&img);
    eprintln!("{test}: ref_tap2.png: square {square:?}, loose high-pass std {loose:.2} DN");
    assert!(loose > 2.0 * square.highpass_std_dn);
}

/// tap_2's desired images (two packings): the square its script taps (the grains under the
/// tool's face pressed) is smoother than the loose sand around it, as on the real camera
/// (`the_real_pressed_square_is_smoother_than_the_loose_sand`). Coarse grains and the
/// renderer's albedo range give a smaller ratio than the real one (about 1.2 against 3).
fn check_pressed_square(test: &str, r: &realism::SceneRenders) {
    for (what, img) in [
        ("desired", &r.desired),
        ("desired, other seed", &r.desired_other_seed),
    ] {
        let (square, loose) = pressed_and_loose(img);
        eprintln!("{test}: tap_2 {what}: square {square:?}, loose high-pass std {loose:.2} DN");
        assert!(
            loose > 1.1 * square.highpass_std_dn,
            "{test}: tap_2 {what}: loose {loose:.2} DN vs pressed square {:.2} DN",
            square.highpass_std_dn
        );
    }
}

#[test]
fn rendered_full_size_scenes_look_like_the_real_images() {
    let test = "rendered_full_size_scenes_look_like_the_real_images";
    let scenes = full_size_scenes();
    let contract = LookContract::default();
    for scene in &scenes {
        let Some(r) = renders_or_skip(test, scene) else {
            return;
        };
        for (what, img) in [
            ("initial", &r.initial),
            ("desired", &r.desired),
            ("desired, other seed", &r.desired_other_seed),
        ] {
            let s = realism::look(what, img).expect("statistics");
            eprintln!("{test}: {} {what}: {s:?}", scene.name);
            let v = contract.violations(&s);
            assert!(v.is_empty(), "{test}: {} {what}: {v:?}", scene.name);
        }
        if scene.name == "tap_2" {
            check_pressed_square(test, &r);
        }
        let e = r.error_scale().expect("errors");
        eprintln!("{test}: {}: {e:?}", scene.name);
        assert!(
            e.noise_only < 0.45,
            "{test}: {}: noise-only error {:.3} (target < 0.45)",
            scene.name,
            e.noise_only
        );
        assert!(
            (0.5..=0.8).contains(&e.initial_vs_desired),
            "{test}: {}: e(initial, desired) {:.3} (target 0.5-0.8)",
            scene.name,
            e.initial_vs_desired
        );
        assert!(
            e.noise_only < e.initial_vs_desired,
            "{test}: {}: {e:?}",
            scene.name
        );
        // The same script replayed a fraction of a pixel away makes the same shape: nearer
        // I* than another packing is, and above the noise floor (other grains moved).
        if let Some(replayed) = e.desired_replayed {
            assert!(
                e.noise_only < replayed && replayed < e.desired_two_seeds,
                "{test}: {}: replay {replayed:.3} outside (noise {:.3}, two seeds {:.3})",
                scene.name,
                e.noise_only,
                e.desired_two_seeds
            );
        }
    }
}
