//! `sandservo suite paper` on small scenes (two seeds, two iterations): the suite report's
//! files exist, its plotted curves are the runs' logged `e_k` (read back from the plot's data
//! file, not pixels), every finding has a verdict or says why not, and the page renders in
//! headless Chromium with every image loaded.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use sandservo::suite::SuiteData;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sandservo-suite-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn a_small_suite_writes_its_report_with_the_logged_numbers() {
    let test = "a_small_suite_writes_its_report_with_the_logged_numbers";
    let out = scratch("small");
    let run = Command::new(env!("CARGO_BIN_EXE_sandservo"))
        .args([
            "suite",
            "paper",
            "--seeds",
            "2",
            "--max-iters",
            "2",
            "--push-scenes",
            "push_small",
            "--tap-scenes",
            "tap_small",
            "--push-tap-scenes",
            "pt_small",
            "--jobs",
            "2",
            "--out",
        ])
        .arg(&out)
        .output()
        .expect("sandservo runs");
    if !common::succeeded_or_skip(test, &run) {
        return;
    }
    for f in [
        "suite.html",
        "suite_push.png",
        "suite_tap.png",
        "suite_tap_height.png",
        "suite_push_tap.png",
        "suite_aggregate.png",
        "table.html",
        "runs.csv",
    ] {
        assert!(out.join(f).exists(), "{test}: {f}");
    }
    let data: SuiteData =
        serde_json::from_value(json(&out.join("suite_data.json"))).expect("suite_data.json");
    assert_eq!(data.seeds, vec![1, 2]);
    // Three strategies on the pushing scene, one run per seed on the others.
    let names: Vec<(&str, &str)> = data
        .curves
        .iter()
        .map(|c| (c.scene.as_str(), c.strategy.as_str()))
        .collect();
    assert_eq!(
        names,
        vec![
            ("push_small", "max"),
            ("push_small", "average"),
            ("push_small", "learned"),
            ("tap_small", "max"),
            ("pt_small", "max"),
        ],
        "{test}"
    );
    let shipped_model = sandservo::models::model_sha256(None).expect("the shipped model hashes");
    assert_eq!(data.learned_models, vec![shipped_model.clone()], "{test}");
    for c in &data.curves {
        assert_eq!(c.runs.len(), 2, "{test}: two seeds");
        for (seed, run) in (1..=2).zip(&c.runs) {
            let dir = out.join(&c.scene).join(format!("{}-s{seed}", c.strategy));
            let logged: Vec<f64> =
                serde_json::from_value(json(&dir.join("summary.json"))["errors"].clone())
                    .expect("errors");
            assert_eq!(
                run, &logged,
                "{test}: {} {} seed {seed}",
                c.scene, c.strategy
            );
            // The learned runs record which model pushed (the shipped one here); the others
            // loaded none.
            let model = json(&dir.join("summary.json"))["config"]["push_model_sha256"].clone();
            if c.strategy == "learned" {
                assert_eq!(
                    model.as_str(),
                    Some(shipped_model.as_str()),
                    "{test}: {} seed {seed}",
                    c.scene
                );
                let page = std::fs::read_to_string(dir.join("report.html")).expect("page");
                assert!(
                    page.contains(&shipped_model),
                    "{test}: the page names the model"
                );
            } else {
                assert!(model.is_null(), "{test}: {} {}", c.scene, c.strategy);
            }
            let truth = json(&dir.join("truth.json"));
            let heights: Vec<f64> =
                serde_json::from_value(truth["height_rms_mm_per_iteration"].clone())
                    .expect("heights");
            assert_eq!(
                c.height_rms_mm[seed as usize - 1],
                heights,
                "{test}: {} {} seed {seed}",
                c.scene,
                c.strategy
            );
            let shape: Vec<f64> =
                serde_json::from_value(truth["shape_rms_mm_per_iteration"].clone())
                    .expect("shape-scale heights");
            assert_eq!(
                c.shape_rms_mm[seed as usize - 1],
                shape,
                "{test}: {} {} seed {seed} (shape scale)",
                c.scene,
                c.strategy
            );
            assert_eq!(shape.len(), heights.len(), "{test}: one of each per image");
        }
        if c.scene != "push_small" {
            // The relaxed rule (tap_small, pt_small) may stop a run before the budget.
            assert!((2..=3).contains(&c.mean.len()), "{test}: {}", c.scene);
            continue;
        }
        assert_eq!(c.mean.len(), 3, "{test}: e_1..e_3");
        for (k, m) in c.mean.iter().enumerate() {
            let want = (c.runs[0][k] + c.runs[1][k]) / 2.0;
            assert!(
                (m.mean - want).abs() < 1e-12,
                "{test}: mean at k = {}",
                k + 1
            );
        }
    }
    assert_eq!(data.aggregate.len(), 3);
    // The paper's last figure: three setups at k = 1..2, their trends' mean.
    assert_eq!(data.setups_aggregate[0].n, 3, "{test}");
    let first: Vec<f64> = data.curves.iter().map(|c| c.mean[0].mean).collect();
    let push_first = (first[0] + first[1] + first[2]) / 3.0;
    let want = (push_first + first[3] + first[4]) / 3.0;
    assert!(
        (data.setups_aggregate[0].mean - want).abs() < 1e-12,
        "{test}: setups aggregate"
    );
    // Every finding is judged from the numbers.
    assert_eq!(data.findings.len(), 7);
    for f in &data.findings {
        assert!(!f.testbed.is_empty(), "{test}: {f:?}");
        if f.agrees.is_none() {
            assert!(f.testbed.contains("not"), "{test}: {f:?}");
        }
    }
    assert!(data.findings.iter().all(|f| f.agrees.is_some()), "{test}");
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(stdout.contains("suite report:"), "{test}: {stdout}");

    if let Some(dom) = common::dump_dom_or_skip(test, &out.join("suite.html")) {
        assert!(dom.contains("The paper's experiments"), "{test}: rendered");
        assert!(
            dom.contains("data-images-loaded=\"5/5\""),
            "{test}: images: {dom:.400}"
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}
