//! Rendered sand, floor and tool tip must have the colour statistics of the real RealSense
//! images (OpenCV HSV, H in 0..180): sand S median <= 30, V median 150-200, V std 8-25;
//! floor H 95-105, S 110-180, V 35-70; tip H 95-110, S >= 200, V >= 150. The same masks and
//! ranges are checked on the real images, so the ranges are shown to hold for both.

mod render_support;

use render_support::{Class, camera, check_ranges, class_stats, describe, realistic_bed};
use sandservo_scenes::CameraSpec;
use sandservo_sim::render::fixtures::{default_sandbox, scene_view, tool_at};
use sandservo_sim::render::{RenderConfig, renderer_or_skip};

#[test]
fn real_images_meet_the_calibration_ranges() {
    let Some(dir) =
        sandservo_scenes::real_data::dir_or_skip("real_images_meet_the_calibration_ranges")
    else {
        return;
    };
    for name in [
        "ref.png",
        "refD2.png",
        "ref_C.png",
        "ref_exp2.png",
        "ref_tap2.png",
    ] {
        let path = dir.join("images").join(name);
        let img = image::open(&path)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
            .to_rgb8();
        let sand = class_stats(&img, Class::Sand, |_, _| true);
        let floor = class_stats(&img, Class::Floor, |_, _| true);
        let tip = class_stats(&img, Class::Tip, |_, _| true);
        eprintln!("{}", describe(name, &sand, &floor, &tip));
        check_ranges(name, &sand, &floor, Some(&tip));
    }
}

#[test]
fn rendered_bed_meets_the_calibration_ranges() {
    let test = "rendered_bed_meets_the_calibration_ranges";
    let cam = camera(&CameraSpec::default());
    let Some(mut r) = renderer_or_skip(test, &cam, RenderConfig::default()) else {
        return;
    };
    let home = cam.unproject_to_plane(493.0, 280.0, 0.07).expect("plane");
    for seed in [1, 2] {
        let grains = realistic_bed(seed);
        let tool = tool_at([home[0] as f32, home[1] as f32, 0.07], 0.0);
        let frame = r
            .render(&scene_view(&grains, default_sandbox(), tool))
            .expect("render");
        if std::env::var_os("SANDSERVO_RENDER_DUMP").is_some() {
            frame
                .rgb
                .save(format!("/tmp/{test}_{seed}.png"))
                .expect("dump");
        }
        let sand = class_stats(&frame.rgb, Class::Sand, |_, _| true);
        let floor = class_stats(&frame.rgb, Class::Floor, |_, _| true);
        let tip = class_stats(&frame.rgb, Class::Tip, |_, _| true);
        let name = format!(
            "rendered bed (seed {seed}, {} grains)",
            grains.centers_m.len()
        );
        eprintln!("{}", describe(&name, &sand, &floor, &tip));
        assert!(
            sand.fraction > 0.4,
            "{name}: sand covers {:.2}",
            sand.fraction
        );
        assert!(tip.count > 1000, "{name}: tip of {} px", tip.count);
        check_ranges(&name, &sand, &floor, Some(&tip));
    }
}
