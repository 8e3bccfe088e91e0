//! A run writes its report: `report.html` with its charts and image strip, whose plotted
//! numbers (`report_data.json`) are the logged ones; `sandservo report` rebuilds the same;
//! and the page renders in a real (headless) browser with every image loaded.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use sandservo::report::{REPORT_DATA, REPORT_HTML, RunReportData};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sandservo-report-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The `src` of every `<img>` on the page.
fn image_sources(html: &str) -> Vec<String> {
    html.split("<img")
        .skip(1)
        .filter_map(|tag| {
            let rest = &tag[tag.find("src=\"")? + 5..];
            Some(rest[..rest.find('"')?].to_string())
        })
        .collect()
}

#[test]
fn a_run_writes_a_report_whose_plotted_numbers_are_the_logged_ones() {
    let test = "a_run_writes_a_report_whose_plotted_numbers_are_the_logged_ones";
    let out = scratch("run");
    let run = Command::new(env!("CARGO_BIN_EXE_sandservo"))
        .args([
            "run",
            "push_small",
            "--termination",
            "budget",
            "--max-iters",
            "2",
            "--out",
        ])
        .arg(&out)
        .output()
        .expect("sandservo runs");
    if !common::succeeded_or_skip(test, &run) {
        return;
    }

    // The plotted numbers are the logged ones, exactly.
    let summary = json(&out.join("summary.json"));
    let truth = json(&out.join("truth.json"));
    let data: RunReportData =
        serde_json::from_value(json(&out.join(REPORT_DATA))).expect("report data");
    let errors: Vec<f64> = serde_json::from_value(summary["errors"].clone()).expect("errors");
    assert_eq!(data.error, errors, "{test}: e_k");
    assert_eq!(data.k, (1..=errors.len() as u32).collect::<Vec<_>>());
    let iou: Vec<f64> = serde_json::from_value(truth["iou_per_iteration"].clone()).expect("iou");
    assert_eq!(data.iou, iou, "{test}: IoU");
    assert_eq!(data.height_rms_mm.len(), iou.len(), "{test}: one RMS per k");
    let shape: Vec<f64> =
        serde_json::from_value(truth["shape_rms_mm_per_iteration"].clone()).expect("shape RMS");
    assert_eq!(data.shape_rms_mm, shape, "{test}: shape-scale RMS");
    assert_eq!(shape.len(), iou.len(), "{test}: one shape-scale RMS per k");
    assert!(
        data.height_rms_mm
            .iter()
            .all(|v| v.is_finite() && *v >= 0.0)
    );
    let actions = summary["actions"].as_array().expect("actions");
    assert_eq!(data.actions.len(), actions.len(), "{test}: actions");
    assert_eq!(actions.len(), 2, "{test}: two pushes");
    for (row, logged) in data.actions.iter().zip(actions) {
        assert_eq!(serde_json::json!(row.kind), logged["type"]);
        assert_eq!(serde_json::json!(row.from_px), logged["start_px"]);
        assert_eq!(serde_json::json!(row.to_px), logged["end_px"]);
    }
    // A budget run: the curve is solid to its end.
    assert_eq!(data.solid_until_k, errors.len() as u32);

    // Every image the page shows is a PNG beside it.
    let html = std::fs::read_to_string(out.join(REPORT_HTML)).expect("report.html");
    let sources = image_sources(&html);
    assert_eq!(
        sources.len(),
        3,
        "{test}: strip, e_k and truth charts: {sources:?}"
    );
    for src in &sources {
        let bytes = std::fs::read(out.join(src)).unwrap_or_else(|e| panic!("{src}: {e}"));
        assert!(bytes.starts_with(b"\x89PNG"), "{test}: {src} is a PNG");
    }
    for e in &errors {
        assert!(
            html.contains(&format!("{e:.4}")),
            "{test}: e_k {e} in the table"
        );
    }

    // `sandservo report` rebuilds the same numbers from the folder.
    let before = std::fs::read(out.join(REPORT_DATA)).expect("data");
    let again = Command::new(env!("CARGO_BIN_EXE_sandservo"))
        .arg("report")
        .arg(&out)
        .output()
        .expect("sandservo report runs");
    assert!(
        again.status.success(),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
    assert_eq!(std::fs::read(out.join(REPORT_DATA)).expect("data"), before);

    // The page renders in a real browser, every image loaded.
    if let Some(dom) = common::dump_dom_or_skip(test, &out.join(REPORT_HTML)) {
        assert!(
            dom.contains("<h1>push_small"),
            "{test}: the page rendered: {dom:.300}"
        );
        let marker = format!("data-images-loaded=\"{0}/{0}\"", sources.len());
        assert!(
            dom.contains(&marker),
            "{test}: {marker} not in the DOM: {dom:.500}"
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn report_refuses_a_folder_without_a_run() {
    let dir = scratch("empty");
    std::fs::create_dir_all(&dir).expect("dir");
    let out = Command::new(env!("CARGO_BIN_EXE_sandservo"))
        .arg("report")
        .arg(&dir)
        .output()
        .expect("sandservo report runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("summary.json"),
        "names what is missing: {stderr}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
