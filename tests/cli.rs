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

#[test]
fn dataset_stats_reproduce_the_papers_figures_and_name_bad_lines() {
    let test = "dataset_stats_reproduce_the_papers_figures_and_name_bad_lines";
    // A malformed dataset: the error names the file and the line.
    let dir = std::env::temp_dir().join(format!("sandservo-dataset-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let good: Vec<String> = (0..40).map(|i| (100 + i).to_string()).collect();
    std::fs::write(
        dir.join("U_push_contours_V3.txt"),
        format!(
            "{}\n{}\t999999999\n",
            good.join("\t"),
            good[..39].join("\t")
        ),
    )
    .expect("file");
    let out = sandservo(&["dataset", "stats", "--data", &dir.to_string_lossy()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{test}: malformed data accepted");
    assert!(
        stderr.contains("U_push_contours_V3.txt, line 2"),
        "{test}: {stderr}"
    );
    let _ = std::fs::remove_dir_all(&dir);

    let Some(real) = real_data::dir_or_skip(test) else {
        return;
    };
    let out = sandservo(&[
        "dataset",
        "stats",
        "--data",
        &real.join("triplets").to_string_lossy(),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{test}: {stdout}");
    let json: serde_json::Value =
        serde_json::from_str(stdout.lines().last().expect("a JSON line")).expect("JSON");
    assert_eq!(json["triplets"], 3539);
    let d = json["d_by_v_px"]["mean"].as_f64().expect("d");
    let dv = json["dv_px"]["mean"].as_f64().expect("dv");
    assert!((d - 42.0).abs() < 4.2, "{test}: mu(d) {d:.1} px, paper 42");
    assert!(
        (dv - 100.0).abs() < 10.0,
        "{test}: mu(dv) {dv:.1} px, paper 100"
    );
}
