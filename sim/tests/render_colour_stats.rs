//! Rendered sand, floor and tool tip must have the colour statistics of the real RealSense
//! images (OpenCV HSV, H in 0..180), measured with the same masks on both.

mod render_support;

use render_support::{Class, check_ranges, class_stats, describe};

#[test]
fn real_images_meet_the_calibration_ranges() {
    let Some(dir) = sandservo_scenes::real_data::dir_or_skip("real_images_meet_the_calibration_ranges")
    else {
        return;
    };
    for name in ["ref.png", "refD2.png", "ref_C.png", "ref_exp2.png", "ref_tap2.png"] {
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
