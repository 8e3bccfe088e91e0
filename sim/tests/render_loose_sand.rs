//! Loose sand looks crumbly: the same bed drawn with half its grains loose shows, in that
//! half, a stronger fine texture (V's high-pass std, V minus its 9x9 box mean) and a darker
//! surface, as the loose sand around `ref_tap2.png`'s pressed square does (the root crate's
//! `tests/look_realism.rs` measures the real image and tap_2's), while the settled half is
//! drawn exactly as before.

mod render_support;

use image::RgbImage;
use render_support::{camera, realistic_bed};
use sandservo_scenes::CameraSpec;
use sandservo_sim::render::fixtures::{default_sandbox, scene_view, tool_at};
use sandservo_sim::render::{RenderConfig, renderer_or_skip};

/// HSV V (the largest channel) of every pixel.
fn value(img: &RgbImage) -> Vec<f64> {
    img.pixels()
        .map(|p| f64::from(*p.0.iter().max().unwrap_or(&0)))
        .collect()
}

/// V's high-pass std (V minus its 9x9 box mean) and mean V over the rectangle `u0..u1` x
/// `v0..v1` (which must lie 4 px inside the image).
fn texture(img: &RgbImage, [u0, u1, v0, v1]: [usize; 4]) -> (f64, f64) {
    let w = img.width() as usize;
    let v = value(img);
    let mut hp = Vec::new();
    let mut sum = 0.0;
    for y in v0..v1 {
        for x in u0..u1 {
            let mut b = 0.0;
            for dy in 0..9 {
                for dx in 0..9 {
                    b += v[(y + dy - 4) * w + x + dx - 4];
                }
            }
            hp.push(v[y * w + x] - b / 81.0);
            sum += v[y * w + x];
        }
    }
    let n = hp.len() as f64;
    let m = hp.iter().sum::<f64>() / n;
    let std = (hp.iter().map(|h| (h - m).powi(2)).sum::<f64>() / n).sqrt();
    (std, sum / n)
}

#[test]
fn loose_grains_render_crumbly_and_leave_settled_sand_as_it_was() {
    let test = "loose_grains_render_crumbly_and_leave_settled_sand_as_it_was";
    let cam = camera(&CameraSpec::default());
    // Two renderers, so that both images get the same camera noise (it follows the frame).
    let Some(mut r) = renderer_or_skip(test, &cam, RenderConfig::default()) else {
        return;
    };
    let Some(mut r2) = renderer_or_skip(test, &cam, RenderConfig::default()) else {
        return;
    };
    let home = cam.unproject_to_plane(493.0, 280.0, 0.07).expect("plane");
    let tool = tool_at([home[0] as f32, home[1] as f32, 0.07], 0.0);
    for seed in [1, 2] {
        let settled = realistic_bed(seed);
        // The grains of the upper half of the image (world y > 0) loose.
        let half_loose = settled.clone().loosen(|c| c[1] > 0.0);
        assert!(half_loose.loose.iter().any(|l| *l) && half_loose.loose.iter().any(|l| !*l));
        let a = r
            .render(&scene_view(&settled, default_sandbox(), tool.clone()))
            .expect("render")
            .rgb;
        let b = r2
            .render(&scene_view(&half_loose, default_sandbox(), tool.clone()))
            .expect("render")
            .rgb;
        // Well inside the sand, away from the halves' border (v = 240).
        let upper = [40, 320, 30, 200];
        let (hp_settled, v_settled) = texture(&a, upper);
        let (hp_loose, v_loose) = texture(&b, upper);
        eprintln!(
            "{test}: seed {seed}: upper half settled: high-pass std {hp_settled:.2} DN, V \
             {v_settled:.1}; loose: {hp_loose:.2} DN, V {v_loose:.1}"
        );
        assert!(
            hp_loose > 1.15 * hp_settled,
            "{test}: seed {seed}: loose texture {hp_loose:.2} vs settled {hp_settled:.2} DN"
        );
        assert!(
            v_loose < v_settled - 1.0 && v_loose > v_settled - 20.0,
            "{test}: seed {seed}: loose V {v_loose:.1} vs settled {v_settled:.1}"
        );
        // The settled half, beyond the surface filter's and the relief's reach of the
        // border, is bit for bit what it was.
        let w = a.width() as usize;
        let lower = 300 * w * 3..a.as_raw().len();
        assert!(
            a.as_raw()[lower.clone()] == b.as_raw()[lower],
            "{test}: seed {seed}: the settled half changed"
        );
    }
}
