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

#[test]
fn train_writes_a_model_and_its_json_last_line_and_names_bad_data() {
    let test = "train_writes_a_model_and_its_json_last_line_and_names_bad_data";
    let dir = std::env::temp_dir().join(format!("sandservo-train-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    // 60 consistent triplets: the push goes from contour sample 4 to the shifted sample 4.
    let (mut u, mut y) = (String::new(), String::new());
    for i in 0..60 {
        let shift = 10 + i % 30;
        let before: Vec<[i32; 2]> = (0..10).map(|j| [300 + i % 7, 100 + 10 * j]).collect();
        let row: Vec<String> = before
            .iter()
            .chain(
                &before
                    .iter()
                    .map(|p| [p[0] - shift, p[1]])
                    .collect::<Vec<_>>(),
            )
            .flat_map(|p| [p[0].to_string(), p[1].to_string()])
            .collect();
        u.push_str(&format!("{}\n", row.join("\t")));
        y.push_str(&format!(
            "{}\t{}\t{}\t{}\n",
            before[4][0] + 20,
            before[4][1],
            before[4][0] - shift,
            before[4][1]
        ));
    }
    std::fs::write(dir.join("U_push_contours_V3.txt"), &u).expect("U");
    std::fs::write(dir.join("Y_push_V3.txt"), &y).expect("Y");
    let model = dir.join("m.safetensors");
    let args = [
        "train",
        "--data",
        dir.to_str().expect("utf-8"),
        "--out",
        model.to_str().expect("utf-8"),
        "--epochs",
        "40",
        "--quiet",
    ];
    let out = sandservo(&args);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{test}: {stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let last = stdout.lines().last().expect("output");
    let json: serde_json::Value = serde_json::from_str(last).expect("last line is JSON");
    for key in ["u_s", "v_s", "u_e", "v_e"] {
        assert!(json["mae_px"][key].is_number(), "{test}: {last}");
    }
    assert_eq!(json["samples"]["train"], 48, "{test}: {last}");
    assert_eq!(json["epochs"], 40, "{test}: {last}");
    assert!(model.exists() && dir.join("m.json").exists());
    // A second run without --overwrite is refused.
    let again = sandservo(&args);
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("--overwrite"));

    // The tuned recipe, with a flag over it: its settings are what the model records.
    let tuned = dir.join("t.safetensors");
    let out = sandservo(&[
        "train",
        "--data",
        dir.to_str().expect("utf-8"),
        "--out",
        tuned.to_str().expect("utf-8"),
        "--recipe",
        "tuned",
        "--epochs",
        "30",
        "--quiet",
    ]);
    assert!(
        out.status.success(),
        "{test}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("t.json")).expect("t.json"))
            .expect("json");
    let config = &meta["training"]["config"];
    assert_eq!(config["batch_size"], 200, "{test}: {config}");
    assert_eq!(config["weight_decay"], 0.05, "{test}: {config}");
    assert_eq!(config["lr_decay_factor"], 0.3, "{test}: {config}");
    assert_eq!(config["epochs"], 30, "{test}: the flag wins: {config}");

    // A malformed push line is named.
    std::fs::write(dir.join("Y_push_V3.txt"), y.replacen('\t', "\tx", 1)).expect("Y");
    let out = sandservo(&[
        "train",
        "--data",
        dir.to_str().expect("utf-8"),
        "--out",
        dir.join("n.safetensors").to_str().expect("utf-8"),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{test}: malformed data accepted");
    assert!(stderr.contains("Y_push_V3.txt, line 1"), "{test}: {stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_missing_model_is_refused_before_any_sand_is_built() {
    let out_dir = std::env::temp_dir().join(format!("sandservo-nomodel-{}", std::process::id()));
    let out = sandservo(&[
        "run",
        "push_small",
        "--strategy",
        "learned",
        "--model",
        "/nonexistent/push.safetensors",
        "--out",
        out_dir.to_str().expect("utf-8"),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("/nonexistent/push.json") && stderr.contains("--model"),
        "{stderr}"
    );
    assert!(
        !stderr.contains("building scene"),
        "sand was built: {stderr}"
    );
    assert!(!out_dir.exists(), "an output folder was left behind");
}

#[test]
fn an_arm_file_is_checked_first_and_refused_without_the_feature() {
    let out_dir = std::env::temp_dir().join(format!("sandservo-arm-{}", std::process::id()));
    let arm = concat!(env!("CARGO_MANIFEST_DIR"), "/config/arm/m1n6s200.toml");
    let out = sandservo(&[
        "run",
        "push_small",
        "--arm",
        arm,
        "--out",
        out_dir.to_str().expect("utf-8"),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("built without `kinova`") && stderr.contains("m1n6s200.toml"),
        "{stderr}"
    );
    assert!(!out_dir.exists(), "an output folder was left behind");
    // A bad file names its field.
    let bad = std::env::temp_dir().join(format!("sandservo-arm-{}.toml", std::process::id()));
    let text = std::fs::read_to_string(arm).expect("the shipped arm file");
    std::fs::write(
        &bad,
        text.replace(
            "tool_footprint_px = [30, 40]",
            "tool_footprint_px = [0, 40]",
        ),
    )
    .expect("writes");
    let out = sandservo(&["run", "push_small", "--arm", bad.to_str().expect("utf-8")]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("tool_footprint_px"), "{stderr}");
    let _ = std::fs::remove_file(bad);
}
