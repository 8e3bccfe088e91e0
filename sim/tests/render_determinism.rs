//! The same state renders to the same image: twice in a row (cached sand layer), after the
//! layer is re-rendered, and on a second renderer; camera effects are a pure function of
//! (seed, frame index) and have the configured size.

mod render_support;

use render_support::{camera, realistic_bed, same_depth, small_camera};
use sandservo_scenes::CameraSpec;
use sandservo_sim::render::fixtures::{default_sandbox, scene_view, tool_at};
use sandservo_sim::render::{CameraEffects, RenderConfig, renderer_or_skip};

#[test]
fn same_state_renders_to_the_same_image() {
    let test = "same_state_renders_to_the_same_image";
    let cam = camera(&CameraSpec::default());
    // Without sensor noise: consecutive frames draw different noise by design.
    let config = RenderConfig {
        effects: CameraEffects::none(),
        ..RenderConfig::default()
    };
    let Some(mut a) = renderer_or_skip(test, &cam, config.clone()) else {
        return;
    };
    let Some(mut b) = renderer_or_skip(test, &cam, config) else {
        return;
    };
    let grains = realistic_bed(3);
    let view = scene_view(&grains, default_sandbox(), tool_at([0.12, 0.0, 0.03], 0.2));
    let first = a.render(&view).expect("render");
    assert!(a.last_stats().sand_rendered);
    let cached = a.render(&view).expect("render");
    assert!(
        !a.last_stats().sand_rendered,
        "an unchanged bed reuses the sand layer"
    );
    a.invalidate_sand();
    let rerendered = a.render(&view).expect("render");
    let other = b.render(&view).expect("render");
    for (name, f) in [
        ("cached", &cached),
        ("re-rendered", &rerendered),
        ("second renderer", &other),
    ] {
        assert!(f.rgb == first.rgb, "{test}: {name} colour differs");
        assert!(
            same_depth(&f.depth_m, &first.depth_m),
            "{test}: {name} depth differs"
        );
    }
}

#[test]
fn moving_the_tool_keeps_the_sand_and_moving_a_grain_does_not() {
    let test = "moving_the_tool_keeps_the_sand_and_moving_a_grain_does_not";
    let cam = camera(&CameraSpec::default());
    let Some(mut r) = renderer_or_skip(test, &cam, RenderConfig::default()) else {
        return;
    };
    let mut grains = realistic_bed(4);
    let base = r
        .render(&scene_view(
            &grains,
            default_sandbox(),
            tool_at([0.12, 0.0, 0.05], 0.0),
        ))
        .expect("render");
    let moved_tool = r
        .render(&scene_view(
            &grains,
            default_sandbox(),
            tool_at([0.10, 0.02, 0.05], 0.0),
        ))
        .expect("render");
    assert!(!r.last_stats().sand_rendered);
    assert!(base.rgb != moved_tool.rgb, "the tool moved in the image");
    // Lift the top grain nearest the image centre: the layer must be re-rendered.
    let k = (0..grains.centers_m.len())
        .max_by(|&i, &j| {
            let key = |c: [f32; 3]| c[2] - 0.01 * (c[0].hypot(c[1]));
            key(grains.centers_m[i]).total_cmp(&key(grains.centers_m[j]))
        })
        .expect("grains");
    grains.centers_m[k][2] += 0.003;
    let moved_grain = r
        .render(&scene_view(
            &grains,
            default_sandbox(),
            tool_at([0.10, 0.02, 0.05], 0.0),
        ))
        .expect("render");
    assert!(
        r.last_stats().sand_rendered,
        "a moved grain invalidates the sand layer"
    );
    assert!(moved_grain.rgb != moved_tool.rgb, "the lifted grain shows");
}

#[test]
fn camera_effects_depend_only_on_seed_and_frame() {
    let test = "camera_effects_depend_only_on_seed_and_frame";
    let cam = small_camera();
    let noisy = |seed| RenderConfig {
        effects: CameraEffects {
            seed,
            blur_sigma_px: 0.5,
            noise_std_dn: 3.0,
            exposure_jitter: 0.05,
            white_balance_jitter: 0.02,
        },
        ..RenderConfig::default()
    };
    let (Some(mut clean), Some(mut a), Some(mut b), Some(mut c)) = (
        renderer_or_skip(
            test,
            &cam,
            RenderConfig {
                effects: CameraEffects::none(),
                ..RenderConfig::default()
            },
        ),
        renderer_or_skip(test, &cam, noisy(7)),
        renderer_or_skip(test, &cam, noisy(7)),
        renderer_or_skip(test, &cam, noisy(8)),
    ) else {
        return;
    };
    // An empty box: a flat floor, so the noise shows alone.
    let grains = sandservo_sim::render::fixtures::GrainSet::new(0.0025);
    let view = scene_view(&grains, default_sandbox(), Vec::new());
    let reference = clean.render(&view).expect("render").rgb;
    let a0 = a.render(&view).expect("render").rgb;
    let a1 = a.render(&view).expect("render").rgb;
    let b0 = b.render(&view).expect("render").rgb;
    let c0 = c.render(&view).expect("render").rgb;
    assert!(a0 == b0, "same seed, same frame index: same image");
    assert!(a0 != a1, "the next frame draws new noise");
    assert!(a0 != c0, "another seed draws other noise");
    b.set_frame_index(1);
    assert!(
        b.render(&view).expect("render").rgb == a1,
        "frame 1 of seed 7 is reproducible"
    );
    // The noise has about the configured size (after removing the frame's gains).
    let (mut sum, mut sum2, mut n) = (0.0, 0.0, 0.0);
    for (p, q) in a0.pixels().zip(reference.pixels()) {
        let d = f64::from(p.0[2]) - f64::from(q.0[2]);
        sum += d;
        sum2 += d * d;
        n += 1.0;
    }
    let std = (sum2 / n - (sum / n).powi(2)).sqrt();
    assert!(
        (2.0..4.5).contains(&std),
        "{test}: noise std {std:.2} DN for 3.0 configured"
    );
}
