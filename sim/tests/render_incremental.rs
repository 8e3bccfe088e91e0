//! Re-rendering only the part of the sand layer that moved grains can change gives, bit for
//! bit, the image and depth of a whole re-render: over a sequence like a push (a cluster of
//! grains shoved along, piling up near a mound whose shadow falls across it), at the image
//! border, for an albedo change, for loose grains and one of them pressed, and for grains the
//! camera does not see.

mod render_support;

use render_support::{camera, realistic_bed, same_depth};
use sandservo_scenes::CameraSpec;
use sandservo_sim::render::fixtures::{GrainSet, default_sandbox, scene_view, tool_at};
use sandservo_sim::render::{Frame, RenderConfig, Renderer, renderer_or_skip};

fn same(a: &Frame, b: &Frame) -> bool {
    a.rgb == b.rgb && same_depth(&a.depth_m, &b.depth_m)
}

fn differing_pixels(a: &Frame, b: &Frame) -> usize {
    a.rgb
        .pixels()
        .zip(b.rgb.pixels())
        .filter(|(p, q)| p != q)
        .count()
}

/// Renders `grains` with `incremental` (which has seen the previous states) and with a fresh
/// whole re-render on `whole`; asserts they agree and returns the pixels re-lit.
fn check(
    test: &str,
    step: &str,
    incremental: &mut Renderer,
    whole: &mut Renderer,
    grains: &GrainSet,
    tool_x_m: f32,
) -> usize {
    let view = scene_view(
        grains,
        default_sandbox(),
        tool_at([tool_x_m, 0.0, 0.03], 0.0),
    );
    let a = incremental.render(&view).expect("render");
    let pixels = incremental.last_stats().sand_pixels;
    whole.invalidate_sand();
    let b = whole.render(&view).expect("render");
    assert!(
        same(&a, &b),
        "{test}: {step}: incremental and whole re-render differ in {} pixels",
        differing_pixels(&a, &b)
    );
    pixels
}

/// A push seen by the camera: for `frames` frames, the grains in a band `band_m[0]` long and
/// `2 * band_m[1]` wide ahead of a tool moving along -x are shoved 2 mm per frame (and raised
/// by up to `lift_m`); every frame is checked. Returns how many were re-rendered in part.
fn push_sequence(
    test: &str,
    incremental: &mut Renderer,
    whole: &mut Renderer,
    grains: &mut GrainSet,
    frames: usize,
    band_m: [f32; 2],
    lift_m: f32,
) -> usize {
    let full = incremental.camera().width_px() * incremental.camera().height_px();
    let mut partial = 0;
    for k in 0..frames {
        let tool_x = -0.002 * (k + 1) as f32;
        for c in &mut grains.centers_m {
            if c[0] < tool_x && c[0] > tool_x - band_m[0] && c[1].abs() < band_m[1] {
                c[0] -= 0.002;
                c[2] += lift_m * (1.0 + (c[1] * 300.0).sin());
            }
        }
        let px = check(test, &format!("push {k}"), incremental, whole, grains, 0.12);
        eprintln!("{test}: push {k}: {px} of {full} px re-lit");
        assert!(px > 0, "{test}: push {k} changed the sand");
        if px < full as usize {
            partial += 1;
        }
    }
    partial
}

#[test]
fn incremental_sand_updates_match_a_whole_re_render() {
    let test = "incremental_sand_updates_match_a_whole_re_render";
    let cam = camera(&CameraSpec::default());
    let Some(mut inc) = renderer_or_skip(test, &cam, RenderConfig::default()) else {
        return;
    };
    let whole_config = RenderConfig {
        incremental_sand: false,
        ..RenderConfig::default()
    };
    let Some(mut whole) = renderer_or_skip(test, &cam, whole_config) else {
        return;
    };
    let full = (cam.width_px() * cam.height_px()) as usize;
    let mut grains = realistic_bed(7);
    check(test, "initial", &mut inc, &mut whole, &grains, 0.12);
    assert_eq!(inc.last_stats().sand_pixels, full, "first frame is whole");

    // A push: the grains in a 2.4 cm band in front of a tool moving along -x are shoved 2 mm
    // per frame and piled up a little (near the mound, whose shadow reaches the band).
    let partial = push_sequence(
        test,
        &mut inc,
        &mut whole,
        &mut grains,
        8,
        [0.02, 0.012],
        0.0004,
    );
    assert!(
        partial >= 6,
        "{test}: only {partial} of 8 push frames were re-rendered in part"
    );

    // A tall tower of grains (its shadow falls some 50 px away, beyond the relief taps'
    // reach) is raised, then shifted: the shadow march must be followed.
    let spot = [-0.12f32, -0.06f32];
    let mut near: Vec<usize> = (0..grains.centers_m.len()).collect();
    let d2 = |c: [f32; 3]| (c[0] - spot[0]).powi(2) + (c[1] - spot[1]).powi(2);
    near.sort_by(|&i, &j| d2(grains.centers_m[i]).total_cmp(&d2(grains.centers_m[j])));
    let r = grains.radius_m;
    for (level, &i) in near.iter().take(16).enumerate() {
        grains.centers_m[i] = [spot[0], spot[1], 0.02 + 2.0 * r * level as f32];
    }
    check(test, "tower raised", &mut inc, &mut whole, &grains, 0.12);
    for &i in near.iter().take(16) {
        grains.centers_m[i][0] += 0.003;
    }
    let px = check(test, "tower shifted", &mut inc, &mut whole, &grains, 0.12);
    assert!(px > 0 && px < full, "{test}: tower shift re-lit {px} px");

    // One grain at the image's left border, then one grain's albedo.
    let left = (0..grains.centers_m.len())
        .min_by(|&i, &j| grains.centers_m[i][0].total_cmp(&grains.centers_m[j][0]))
        .expect("grains");
    grains.centers_m[left][2] += 0.001;
    let px = check(test, "border grain", &mut inc, &mut whole, &grains, 0.12);
    assert!(px > 0 && px < full, "{test}: border grain re-lit {px} px");
    let mid = grains.centers_m.len() / 2;
    grains.albedo[mid] *= 0.5;
    let px = check(test, "albedo", &mut inc, &mut whole, &grains, 0.12);
    assert!(px > 0 && px < full, "{test}: albedo change re-lit {px} px");

    // Loose sand in one corner, then one loose grain pressed (what a tap does).
    grains = grains.loosen(|c| c[0] < -0.12 && c[1] > 0.06);
    let loose: Vec<usize> = (0..grains.loose.len())
        .filter(|&i| grains.loose[i])
        .collect();
    assert!(!loose.is_empty(), "{test}: no loose grain");
    check(test, "loose corner", &mut inc, &mut whole, &grains, 0.12);
    grains.loose[loose[loose.len() / 2]] = false;
    let px = check(test, "grain pressed", &mut inc, &mut whole, &grains, 0.12);
    assert!(
        px > 0 && px < full,
        "{test}: a pressed grain re-lit {px} px"
    );

    // A grain far outside the view moves: nothing to re-light, and still the same image.
    grains.centers_m.push([5.0, 5.0, 0.01]);
    grains.albedo.push(1.0);
    grains.loose.push(false);
    // (Adding a grain changes the set: a whole re-render.)
    check(test, "added grain", &mut inc, &mut whole, &grains, 0.12);
    let last = grains.centers_m.len() - 1;
    grains.centers_m[last][0] += 0.01;
    let px = check(test, "unseen grain", &mut inc, &mut whole, &grains, 0.12);
    assert_eq!(px, 0, "{test}: an unseen grain re-lit {px} px");

    // The tool alone moving still reuses the layer.
    check(test, "tool only", &mut inc, &mut whole, &grains, 0.10);
    assert!(!inc.last_stats().sand_rendered);
}

#[test]
fn colour_only_renders_match_the_full_frame() {
    let test = "colour_only_renders_match_the_full_frame";
    let cam = camera(&CameraSpec::default());
    let Some(mut a) = renderer_or_skip(test, &cam, RenderConfig::default()) else {
        return;
    };
    let Some(mut b) = renderer_or_skip(test, &cam, RenderConfig::default()) else {
        return;
    };
    let mut grains = realistic_bed(2);
    for step in 0..3 {
        let view = scene_view(&grains, default_sandbox(), tool_at([0.1, 0.0, 0.03], 0.0));
        let rgb = a.render_colour(&view).expect("render");
        let frame = b.render(&view).expect("render");
        assert!(rgb == frame.rgb, "{test}: step {step} colour differs");
        grains.centers_m[step * 100][2] += 0.002;
    }
}

#[test]
fn incremental_updates_match_on_a_small_camera_with_camera_effects() {
    let test = "incremental_updates_match_on_a_small_camera_with_camera_effects";
    // Quarter-size: on the 160 x 120 camera the surface filter's and the relief's reach
    // cover the whole image, so every update is whole and the partial path goes untested.
    let cam = camera(&CameraSpec {
        width_px: 320,
        height_px: 240,
        cx_px: 160.0,
        cy_px: 120.0,
        ..CameraSpec::default()
    });
    let effects = sandservo_sim::render::CameraEffects {
        noise_std_dn: 2.0,
        exposure_jitter: 0.02,
        white_balance_jitter: 0.01,
        blur_sigma_px: 0.5,
        seed: 5,
    };
    let config = RenderConfig {
        effects,
        ..RenderConfig::default()
    };
    let Some(mut inc) = renderer_or_skip(test, &cam, config.clone()) else {
        return;
    };
    let whole_config = RenderConfig {
        incremental_sand: false,
        ..config
    };
    let Some(mut whole) = renderer_or_skip(test, &cam, whole_config) else {
        return;
    };
    let mut grains = realistic_bed(9);
    check(test, "initial", &mut inc, &mut whole, &grains, 0.12);
    let partial = push_sequence(
        test,
        &mut inc,
        &mut whole,
        &mut grains,
        6,
        [0.006, 0.004],
        0.0,
    );
    assert!(
        partial >= 4,
        "{test}: {partial} of 6 frames re-rendered in part"
    );
}
