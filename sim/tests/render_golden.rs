//! A small fixed scene (sand with a mound, floor, walls, table, the tool tip) must keep
//! rendering like the stored golden image `tests/golden/small_scene.png`: mean absolute
//! difference at most 0.5 DN and 99th percentile at most 5 DN over all channels.
//!
//! Regenerate after an intended change of appearance with
//! `SANDSERVO_REGENERATE_GOLDEN=1 cargo test --release -p sandservo-sim --test render_golden`,
//! then look at the image before committing it.

mod render_support;

use render_support::small_camera;
use sandservo_sim::SandboxView;
use sandservo_sim::render::fixtures::{GrainSet, scene_view, tool_at};
use sandservo_sim::render::{AdapterChoice, RenderConfig, renderer_or_skip};
use std::path::PathBuf;

/// Environment variable that rewrites the golden image instead of comparing with it.
const ENV_REGENERATE: &str = "SANDSERVO_REGENERATE_GOLDEN";

/// The tolerance is bounded by lavapipe (Mesa llvmpipe, the CI's adapter), which made the
/// golden image and reproduces it bit for bit. The grains are splatted on the CPU, so only the
/// GPU's shading arithmetic (normalize, sqrt, bilinear filtering of the relief texture) can
/// differ on another adapter: a pixel here and there by a DN or two, inside these bounds,
/// while a change of appearance exceeds them (dropping the envelope from one ring of the
/// relief pass alone gave mean 0.38 DN, p99 6 DN).
const MAX_MEAN_ABS_DN: f64 = 0.5;
const MAX_P99_ABS_DN: u8 = 5;

fn golden_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden/small_scene.png")
}

#[test]
fn small_scene_matches_the_golden_image() {
    let test = "small_scene_matches_the_golden_image";
    let cam = small_camera();
    let config = RenderConfig {
        // The golden image is lavapipe's; any other adapter is compared within the tolerance.
        adapter: AdapterChoice::from_env(),
        ..RenderConfig::default()
    };
    let Some(mut r) = renderer_or_skip(test, &cam, config) else {
        return;
    };
    let sandbox = SandboxView {
        inner_size_m: [0.085, 0.06],
        wall_height_m: 0.03,
        wall_thickness_m: 0.008,
    };
    let grains = GrainSet::new(0.002).hex_fill([-0.0425, 0.012], [-0.03, 0.03], 0.3, 11, |x, y| {
        let mound =
            0.012 * (-((x + 0.02).powi(2) + (y - 0.008).powi(2)) / (2.0 * 0.012f32.powi(2))).exp();
        0.008 + mound
    });
    let view = scene_view(&grains, sandbox, tool_at([0.026, -0.006, 0.012], 0.4));
    let rgb = r.render(&view).expect("render").rgb;

    let path = golden_path();
    if std::env::var(ENV_REGENERATE).is_ok_and(|v| v == "1") {
        rgb.save(&path)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        eprintln!("{test}: wrote {} on {}", path.display(), r.adapter());
        return;
    }
    let golden = image::open(&path)
        .unwrap_or_else(|e| {
            panic!(
                "{}: {e} (regenerate with {ENV_REGENERATE}=1)",
                path.display()
            )
        })
        .to_rgb8();
    assert_eq!(
        golden.dimensions(),
        rgb.dimensions(),
        "{test}: golden image size"
    );
    let mut diffs: Vec<u8> = rgb
        .as_raw()
        .iter()
        .zip(golden.as_raw())
        .map(|(a, b)| a.abs_diff(*b))
        .collect();
    let mean = diffs.iter().map(|d| f64::from(*d)).sum::<f64>() / diffs.len() as f64;
    diffs.sort_unstable();
    let p99 = diffs[diffs.len() * 99 / 100];
    let max = diffs[diffs.len() - 1];
    eprintln!(
        "{test}: on {}: mean |diff| {mean:.3} DN, p99 {p99} DN, max {max} DN",
        r.adapter()
    );
    if mean > MAX_MEAN_ABS_DN || p99 > MAX_P99_ABS_DN {
        let out = std::env::temp_dir().join("small_scene_rendered.png");
        let _ = rgb.save(&out);
        panic!(
            "{test}: mean |diff| {mean:.3} DN (max {MAX_MEAN_ABS_DN}), p99 {p99} DN (max \
             {MAX_P99_ABS_DN}); rendered image written to {}",
            out.display()
        );
    }
}
