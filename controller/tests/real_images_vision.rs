//! On every real reference image (`shared/real/images`) the default vision pipeline finds the
//! tool within 5 px of the annotated centroid, the sand fraction within 0.05 of the annotated
//! one, and a contour whose every sample lies on the sand/floor boundary.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use image::RgbImage;
use rand::SeedableRng;
use sandservo_controller::Params;
use sandservo_controller::vision::{Roi, Vision, Workspace};
use sandservo_scenes::real_data;
use serde::Deserialize;

#[derive(Debug, Deserialize)]
struct Annotation {
    tool_centroid: [f64; 2],
    sand_fraction: f64,
}

fn load(dir: &Path) -> Vec<(String, RgbImage, Annotation)> {
    let images = dir.join("images");
    let text = std::fs::read_to_string(images.join("annotations.json"))
        .unwrap_or_else(|e| panic!("reading {}: {e}", images.join("annotations.json").display()));
    let notes: BTreeMap<String, Annotation> =
        serde_json::from_str(&text).expect("annotations.json parses");
    let mut pngs: Vec<PathBuf> = std::fs::read_dir(&images)
        .expect("images/ is readable")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "png"))
        .collect();
    pngs.sort();
    assert!(!pngs.is_empty(), "no PNG in {}", images.display());
    pngs.into_iter()
        .map(|p| {
            let name = p
                .file_name()
                .and_then(|n| n.to_str())
                .expect("utf-8 name")
                .to_string();
            let img = image::open(&p)
                .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
                .to_rgb8();
            let note = notes
                .get(&name)
                .map(|n| Annotation {
                    tool_centroid: n.tool_centroid,
                    sand_fraction: n.sand_fraction,
                })
                .unwrap_or_else(|| panic!("{name} has no annotation"));
            (name, img, note)
        })
        .collect()
}

#[test]
fn tool_centroid_sand_fraction_and_contour_match_annotations() {
    let Some(dir) =
        real_data::dir_or_skip("tool_centroid_sand_fraction_and_contour_match_annotations")
    else {
        return;
    };
    let vision = Vision::new(Params::default(), Workspace::whole_image()).expect("defaults");
    for (name, img, note) in load(&dir) {
        let frame = vision.frame(&img).expect("frame");
        let c = frame
            .tool()
            .centroid_px()
            .unwrap_or_else(|| panic!("{name}: tool not found: {:?}", frame.tool()));
        let err = ((c[0] - note.tool_centroid[0]).powi(2) + (c[1] - note.tool_centroid[1]).powi(2))
            .sqrt();
        eprintln!(
            "{name}: tool {c:?} (annotated {:?}, {err:.2} px), sand {:.3} (annotated {:.3})",
            note.tool_centroid,
            frame.sand_fraction(),
            note.sand_fraction
        );
        assert!(err <= 5.0, "{name}: tool centroid {c:?} is {err:.1} px off");
        assert!(
            (frame.sand_fraction() - note.sand_fraction).abs() <= 0.05,
            "{name}: sand fraction {} vs {}",
            frame.sand_fraction(),
            note.sand_fraction
        );

        let (w, h) = img.dimensions();
        let contour = vision
            .push_feature(&frame, Roi::whole(w, h))
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(contour.len(), 10, "{name}");
        let mask = frame.sand_mask();
        let grey = frame.grey();
        for p in &contour.points_px {
            let (u, v) = (p[0] as i64, p[1] as i64);
            // Within 2 px, the sand mask changes (this sample is on the mask's boundary) ...
            let mut mask_changes = false;
            // ... and the image itself has an edge there: bright sand next to dark floor.
            let (mut brightest, mut darkest) = (0u8, 255u8);
            for dv in -3..=3i64 {
                for du in -3..=3i64 {
                    let (x, y) = (u + du, v + dv);
                    if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
                        continue;
                    }
                    let (x, y) = (x as u32, y as u32);
                    let near2 = du.abs() <= 2 && dv.abs() <= 2;
                    if near2 && mask.get_pixel(x, y).0[0] != mask.get_pixel(u as u32, v as u32).0[0]
                    {
                        mask_changes = true;
                    }
                    let g = grey.get_pixel(x, y).0[0];
                    brightest = brightest.max(g);
                    darkest = darkest.min(g);
                }
            }
            assert!(
                mask_changes,
                "{name}: sample {p:?} is not on the mask boundary"
            );
            assert!(
                brightest >= darkest.saturating_add(40),
                "{name}: no edge in the image at sample {p:?} (grey {darkest}..{brightest})"
            );
            // Not on the image border.
            assert!(
                u > 0 && v > 0 && u < w as i64 - 1 && v < h as i64 - 1,
                "{name}: {p:?}"
            );
        }
        eprintln!("{name}: contour {:?}", contour.points_px);
    }
}

#[test]
fn local_push_and_tap_features_between_real_images() {
    let Some(dir) = real_data::dir_or_skip("local_push_and_tap_features_between_real_images")
    else {
        return;
    };
    let vision = Vision::new(Params::default(), Workspace::whole_image()).expect("defaults");
    let images: BTreeMap<String, RgbImage> = load(&dir)
        .into_iter()
        .map(|(name, img, _)| (name, img))
        .collect();
    let frame = |name: &str| {
        vision
            .frame(images.get(name).unwrap_or_else(|| panic!("{name} missing")))
            .expect("frame")
    };
    for (current, desired) in [
        ("ref.png", "ref_C.png"),
        ("ref.png", "refD2.png"),
        ("ref_tap2.png", "ref_exp2.png"),
    ] {
        let (fc, fd) = (frame(current), frame(desired));
        let e = vision.image_error(&fc, &fd).expect("same size");
        assert!(e > 0.3 && e < 1.0, "{current} -> {desired}: e = {e}");
        let roi = vision
            .identify_roi(&fc, &fd)
            .expect("same size")
            .unwrap_or_else(|| panic!("{current} -> {desired}: no ROI"));
        for seed in 0..5 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let pf = vision
                .push_features(&fc, &fd, &mut rng)
                .unwrap_or_else(|e| panic!("{current} -> {desired}, seed {seed}: {e}"))
                .expect("a ROI");
            assert_eq!(pf.roi, roi);
            let c = pf.clipped_roi;
            assert!(c.height_px <= 100 && c.width_px == roi.width_px);
            for (contour, f) in [(&pf.current, &fc), (&pf.near.desired_matched_px, &fd)] {
                for p in &contour.points_px {
                    assert!(
                        c.contains(p[0] as u32, p[1] as u32),
                        "{p:?} outside the clipped ROI {c:?}"
                    );
                    assert!(
                        on_mask_boundary(f.sand_mask(), *p),
                        "{p:?} not on the boundary"
                    );
                }
            }
            let d =
                sandservo_controller::vision::mean_pair_distance_px(&pf.current, &pf.near.near_px)
                    .expect("same N");
            assert!(d <= 42.0 + 1e-9);
            eprintln!(
                "{current} -> {desired} seed {seed}: e = {e:.3}, roi {:?}, clipped {:?}, d = {:.1} px",
                roi.to_array(),
                c.to_array(),
                pf.near.distance_px
            );
        }
        let t = vision
            .tap_target(&fc, &fd, &mut rand_chacha::ChaCha8Rng::seed_from_u64(0))
            .expect("same size");
        assert!(t.at_px[0] < 640.0 && t.at_px[1] < 480.0);
    }
}

fn on_mask_boundary(mask: &image::GrayImage, p: [f64; 2]) -> bool {
    let (u, v) = (p[0] as i64, p[1] as i64);
    let at = |x: i64, y: i64| {
        (x >= 0 && y >= 0 && x < mask.width() as i64 && y < mask.height() as i64)
            .then(|| mask.get_pixel(x as u32, y as u32).0[0])
    };
    let here = at(u, v);
    (-2..=2i64).any(|dv| (-2..=2i64).any(|du| at(u + du, v + dv).is_some_and(|m| Some(m) != here)))
}
