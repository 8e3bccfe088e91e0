//! Bad input gets a clear error naming the problem, before any sand is built, and leaves
//! nothing behind: each case is a row of the README's "Reliability" table.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sandservo-bad-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

/// push_small's TOML with `from` replaced by `to`.
fn push_small_with(from: &str, to: &str) -> String {
    let text = include_str!("../scenes/scenes/push_small.toml");
    assert!(text.contains(from), "push_small.toml has `{from}`");
    text.replace(from, to)
}

/// Runs `sandservo ARGS`; expects a failure within a few seconds whose stderr contains every
/// one of `needles`. Returns stderr.
fn refused(args: &[&str], needles: &[&str]) -> String {
    let t = Instant::now();
    let out = Command::new(env!("CARGO_BIN_EXE_sandservo"))
        .args(args)
        .env("RUST_BACKTRACE", "0")
        .output()
        .expect("sandservo runs");
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success(), "{args:?} accepted: {stderr}");
    assert!(
        t.elapsed() < Duration::from_secs(5),
        "{args:?}: refused only after {:.1} s (before the sand is built, please)",
        t.elapsed().as_secs_f64()
    );
    for n in needles {
        assert!(stderr.contains(n), "{args:?}: `{n}` not in: {stderr}");
    }
    assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    stderr
}

fn scene_file(dir: &Path, name: &str, text: &str) -> String {
    let path = dir.join(name);
    std::fs::write(&path, text).expect("scene written");
    path.to_string_lossy().into_owned()
}

#[test]
fn scenes_that_would_exhaust_memory_or_time_are_refused() {
    let dir = scratch("scenes");
    let out = dir.join("out");
    let out = out.to_string_lossy().into_owned();
    let cases = [
        (
            "huge_box.toml",
            push_small_with("inner_size_m = [0.24, 0.18]", "inner_size_m = [1e9, 1e9]"),
            vec!["sandbox.inner_size_m", "(0, 5]"],
        ),
        (
            "fine_grains.toml",
            push_small_with("grain_radius_m = 0.004", "grain_radius_m = 0.00001"),
            vec!["material.grain_radius_m"],
        ),
        (
            "too_many_grains.toml",
            push_small_with("inner_size_m = [0.24, 0.18]", "inner_size_m = [5.0, 5.0]")
                .replace("grain_radius_m = 0.004", "grain_radius_m = 0.0005")
                .replace(
                    "region = { x_m = [-0.12, -0.02], y_m = [-0.07, 0.07] }",
                    "region = { x_m = [-2.4, -0.02], y_m = [-2.4, 2.4] }",
                ),
            vec!["grains", "the limit is 500000", "GiB"],
        ),
        (
            "dense.toml",
            push_small_with(
                "grain_radius_m = 0.004",
                "grain_radius_m = 0.004\ngrain_density_kg_per_m3 = 1e40",
            ),
            vec!["material.grain_density_kg_per_m3", "outside"],
        ),
        (
            "sticky.toml",
            push_small_with(
                "grain_radius_m = 0.004",
                "grain_radius_m = 0.004\nbond_number = 1e6",
            ),
            vec!["material.bond_number", "outside"],
        ),
        (
            "home_corner.toml",
            push_small_with("home_px = [480.0, 300.0]", "home_px = [640.0, 480.0]"),
            vec!["robot.home_px", "seen whole"],
        ),
    ];
    for (name, text, needles) in &cases {
        let path = scene_file(&dir, name, text);
        refused(&["run", &path, "--out", &out], needles);
        assert!(!Path::new(&out).exists(), "{name}: no output folder left");
    }
    refused(&["run", "/dev/zero", "--out", &out], &["larger than 4 MiB"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn flags_get_the_checks_of_the_fields_they_override() {
    let dir = scratch("flags");
    let out = dir.join("out").to_string_lossy().into_owned();
    refused(
        &["run", "push_small", "--max-iters", "0", "--out", &out],
        &["protocol.max_iterations"],
    );
    refused(
        &["run", "push_small", "--alpha", "NaN", "--out", &out],
        &["protocol.alpha"],
    );
    // A model file that is not one (the shipped default needs no flag).
    let model = dir.join("junk.safetensors");
    std::fs::write(&model, b"not safetensors").expect("junk");
    std::fs::write(dir.join("junk.json"), b"{\"format\": 7}").expect("junk");
    let model = model.to_string_lossy().into_owned();
    refused(
        &[
            "run",
            "push_small",
            "--strategy",
            "learned",
            "--model",
            &model,
            "--out",
            &out,
        ],
        &["--model", "junk.json", "not a model description"],
    );
    assert!(!Path::new(&out).exists(), "no empty folder left");
    refused(
        &["run", "push_small", "--out", "/proc/sandservo-run"],
        &["/proc/sandservo-run"],
    );
    refused(
        &["render", "push_small", "--out", "r.jpg"],
        &["PNG", "r.jpg"],
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn params_that_would_exhaust_memory_are_refused() {
    let dir = scratch("params");
    let img = dir.join("frame.png");
    image::RgbImage::from_pixel(64, 48, image::Rgb([40, 60, 80]))
        .save(&img)
        .expect("image");
    let img = img.to_string_lossy().into_owned();
    for (json, field) in [
        (
            r#"{"segmentation": {"sand_kernel_px": 100000}}"#,
            "segmentation.sand_kernel_px",
        ),
        (r#"{"contour": {"samples": 1000000000}}"#, "contour.samples"),
        (r#"{"tap": {"tie_tolerance": -1}}"#, "tap.tie_tolerance"),
        (
            r#"{"push": {"tool_motion_threshold_px": -5}}"#,
            "push.tool_motion_threshold_px",
        ),
    ] {
        let path = dir.join("params.json");
        std::fs::write(&path, json).expect("params written");
        let path = path.to_string_lossy().into_owned();
        refused(&["vision", &img, "--params", &path, "--json"], &[field]);
    }
    let _ = std::fs::remove_dir_all(&dir);
}
