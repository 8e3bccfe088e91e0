//! Property tests of the parsers and validators: random and mutated scene TOML, params JSON, the
//! human triplet text format and images never panic and never allocate without bound; an error
//! names what is wrong.

use proptest::prelude::*;
use sandservo::controller::Params;
use sandservo::controller::dataset::triplets::{
    parse_action_line, parse_contours_line, parse_lines,
};
use sandservo::controller::metrics::image_error_rgb;
use sandservo::controller::params::ErrorParams;
use sandservo::controller::vision::{Vision, Workspace};
use sandservo::scenes::Scene;
use std::path::Path;

const PUSH_SMALL: &str = include_str!("../scenes/scenes/push_small.toml");

/// push_small's TOML with its `i`-th number replaced by `value`.
fn with_number(i: usize, value: &str) -> String {
    let mut out = String::new();
    let mut k = 0;
    let mut rest = PUSH_SMALL;
    while let Some(start) = rest.find(|c: char| c.is_ascii_digit()) {
        let end = start
            + rest[start..]
                .find(|c: char| !(c.is_ascii_digit() || c == '.' || c == 'e' || c == '-'))
                .unwrap_or(rest.len() - start);
        out.push_str(&rest[..start]);
        if k == i {
            out.push_str(value);
        } else {
            out.push_str(&rest[start..end]);
        }
        k += 1;
        rest = &rest[end..];
    }
    out.push_str(rest);
    out
}

fn numbers() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("0".to_string()),
        Just("-1".to_string()),
        Just("1e300".to_string()),
        Just("-1e300".to_string()),
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("1e9".to_string()),
        Just("0.0000001".to_string()),
        any::<f64>().prop_map(|v| format!("{v:e}")),
        any::<i64>().prop_map(|v| v.to_string()),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// Any number of push_small replaced by an extreme value: the scene loads or is refused
    /// with an error naming the file; it never panics.
    #[test]
    fn mutated_scene_numbers_never_panic(i in 0usize..80, value in numbers()) {
        let text = with_number(i, &value);
        if let Err(e) = Scene::from_toml_str(&text, Path::new("mutated.toml")) {
            prop_assert!(e.to_string().contains("mutated.toml"), "{e}");
        }
    }

    /// Bytes cut out of the scene or random text: never a panic.
    #[test]
    fn truncated_or_random_scene_text_never_panics(
        cut in 0usize..PUSH_SMALL.len(),
        len in 0usize..64,
        junk in "\\PC{0,64}",
    ) {
        let mut text = PUSH_SMALL.to_string();
        let end = (cut + len).min(text.len());
        if text.is_char_boundary(cut) && text.is_char_boundary(end) {
            text.replace_range(cut..end, &junk);
        }
        let _ = Scene::from_toml_str(&text, Path::new("junk.toml"));
    }

    /// Params JSON with random sizes and thresholds: validation accepts or names the field; a
    /// vision pipeline built from accepted params processes a small image without panicking.
    #[test]
    fn params_json_is_accepted_or_named(
        samples in prop_oneof![Just(0usize), Just(1), 2usize..50, Just(1_000_000_000)],
        kernel in prop_oneof![0u32..12, Just(100_000)],
        tie in prop_oneof![Just(-1.0f64), 0.0f64..20.0, Just(f64::MAX)],
        footprint in prop_oneof![Just(0u32), 1u32..64, Just(1_000_000)],
    ) {
        let json = format!(
            r#"{{"contour": {{"samples": {samples}}}, "segmentation": {{"sand_kernel_px": {kernel}}},
               "tap": {{"tie_tolerance": {tie:e}, "footprint_width_px": {footprint}}}}}"#
        );
        let params: Params = match serde_json::from_str(&json) {
            Ok(p) => p,
            Err(_) => return Ok(()),
        };
        match Vision::new(params, Workspace::whole_image()) {
            Err(e) => {
                let msg = e.to_string();
                prop_assert!(
                    ["contour.samples", "sand_kernel_px", "tie_tolerance", "footprint"]
                        .iter()
                        .any(|f| msg.contains(f)),
                    "{msg}"
                );
            }
            Ok(vision) => {
                let img = image::RgbImage::from_pixel(64, 48, image::Rgb([170, 170, 165]));
                let _ = vision.frame(&img);
            }
        }
    }

    /// Any servo field of the params, scene-owned or not, with any value: a field the scene
    /// sets (`ServoParams::SCENE_FIELDS`) is refused naming its scene field, whatever the value;
    /// any other is read or refused naming it, never silently dropped.
    #[test]
    fn servo_fields_take_effect_or_are_refused(
        field in prop_oneof![
            (0usize..9).prop_map(|i| sandservo::controller::params::ServoParams::SCENE_FIELDS[i].0),
            Just("servo.reach_threshold_px"),
            Just("servo.leg_timeout_s"),
        ],
        value in prop_oneof![Just("0.03".to_string()), Just("-1".to_string()), Just("[1, 2]".to_string()),
            any::<f64>().prop_map(|v| format!("{v:e}"))],
    ) {
        let key = field.trim_start_matches("servo.");
        let json = format!(r#"{{"servo": {{"{key}": {value}}}}}"#);
        let owned = sandservo::controller::params::ServoParams::SCENE_FIELDS
            .iter()
            .find(|(f, _)| *f == field);
        match Params::from_json(&json) {
            Ok(p) => {
                prop_assert!(owned.is_none(), "{field} accepted");
                let got = serde_json::to_value(&p.servo).expect("json")[key].clone();
                let want: serde_json::Value = serde_json::from_str(&value).expect("value");
                prop_assert!((got.as_f64().unwrap_or(f64::NAN) - want.as_f64().unwrap_or(f64::NAN)).abs() < 1e-9 * want.as_f64().unwrap_or(1.0).abs().max(1.0), "{field}: {got} vs {want}");
            }
            Err(e) => {
                let msg = e.to_string();
                match owned {
                    Some((_, scene_field)) => prop_assert!(msg.contains(scene_field.split(' ').next().unwrap_or(scene_field)), "{msg}"),
                    // A range names the field; a wrong type is serde's message.
                    None => prop_assert!(msg.contains(key) || msg.contains("invalid type"), "{msg}"),
                }
            }
        }
    }

    /// Images of any small size and content: the error and the vision pipeline return a
    /// value or an error, never a panic.
    #[test]
    fn images_of_any_size_never_panic(
        w in 0u32..40, h in 0u32..40, w2 in 0u32..40, seed in any::<u64>(),
    ) {
        let mut s = seed | 1;
        let mut next = move || { s ^= s << 13; s ^= s >> 7; s ^= s << 17; (s & 0xff) as u8 };
        let img = image::RgbImage::from_fn(w, h, |_, _| image::Rgb([next(), next(), next()]));
        let other = image::RgbImage::from_fn(w2, h, |_, _| image::Rgb([next(), next(), next()]));
        let _ = image_error_rgb(&img, &other, &ErrorParams::default());
        let _ = image_error_rgb(&img, &img, &ErrorParams::default());
        let vision = Vision::new(Params::default(), Workspace::whole_image()).expect("defaults");
        let _ = vision.frame(&img);
    }

    /// Triplet lines of random tokens: parsed, or an error naming the line (and the token or
    /// the count); a valid line round-trips.
    #[test]
    fn triplet_lines_parse_or_name_the_line(
        tokens in proptest::collection::vec(
            prop_oneof![
                (0u32..640).prop_map(|v| v.to_string()),
                Just("nan".to_string()),
                Just("1e308".to_string()),
                "\\PC{1,6}",
            ],
            0..60,
        ),
        n in 1usize..12,
    ) {
        let line = tokens.join("\t");
        let text = format!("\n{line}\n");
        match parse_lines(&text, "U.txt", |l| parse_contours_line(l, n)) {
            Ok(pairs) => {
                prop_assert_eq!(pairs.len(), usize::from(!line.trim().is_empty()));
                if let Some((a, b)) = pairs.first() {
                    prop_assert_eq!(a.len() + b.len(), 2 * n);
                }
            }
            Err(e) => prop_assert!(e.to_string().starts_with("U.txt, line 2"), "{}", e),
        }
        let _ = parse_action_line(&line);
    }
}
