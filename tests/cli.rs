//! The `sandservo` binary works end to end from any directory: it lists the built-in scenes,
//! runs the vision pipeline on a real camera image with the documented JSON keys, and refuses
//! bad input (an unknown scene, a missing image) with a clear message and a failure status.

use sandservo::scenes::real_data;
use std::process::Command;

fn sandservo(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_sandservo"))
        .args(args)
        .current_dir(std::env::temp_dir())
        .output()
        .expect("the binary runs")
}

#[test]
fn scenes_lists_every_builtin_scene() {
    let out = sandservo(&["scenes"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    for b in sandservo::scenes::builtin() {
        assert!(text.contains(b.name), "{} missing from:\n{text}", b.name);
    }
}

#[test]
fn vision_json_has_the_documented_keys_on_a_real_image() {
    let Some(dir) = real_data::dir_or_skip("vision_json_has_the_documented_keys_on_a_real_image")
    else {
        return;
    };
    let current = dir.join("images/ref.png");
    let desired = dir.join("images/ref_C.png");
    let out = sandservo(&[
        "vision",
        current.to_str().expect("utf-8 path"),
        "--desired",
        desired.to_str().expect("utf-8 path"),
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    for key in [
        "tool_centroid_px",
        "sand_fraction",
        "contour_px",
        "roi_px",
        "error",
        "near_contour_px",
        "tap_cell_px",
    ] {
        assert!(json.get(key).is_some(), "key `{key}` missing: {json}");
    }
    let e = json["error"].as_f64().expect("error is a number");
    assert!(
        e > 0.0 && e < 1.0,
        "two different shapes: 0 < e < 1, got {e}"
    );
    let tool = json["tool_centroid_px"].as_array().expect("tool found");
    assert_eq!(tool.len(), 2);
}

#[test]
fn bad_input_fails_with_a_message_naming_it() {
    let out = sandservo(&["render", "no_such_scene", "--out", "x.png"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no_such_scene"), "{err}");

    let out = sandservo(&["vision", "/nonexistent/image.png", "--json"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/nonexistent/image.png"), "{err}");
}
