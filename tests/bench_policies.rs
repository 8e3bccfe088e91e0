//! `sandservo bench-policies` runs every (scene, strategy, seed) in parallel and tabulates them:
//! each table cell is the mean (and sample std) of the runs' own logged figures, every run keeps
//! its folder and report, a rerun reads finished runs back instead of running them again, and
//! bad flags are refused before any sand is built.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use sandservo::policy_bench::TableRow;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sandservo-bench-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn bench(out: &Path, extra: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_sandservo"))
        .args([
            "bench-policies",
            "--scenes",
            "push_small",
            "--strategies",
            "max,average",
            "--seeds",
            "2",
            "--max-iters",
            "1",
            "--termination",
            "budget",
            "--jobs",
            "2",
            "--out",
        ])
        .arg(out)
        .args(extra)
        .output()
        .expect("sandservo runs")
}

fn json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn the_table_is_the_mean_of_the_runs_and_a_rerun_reads_them_back() {
    let test = "the_table_is_the_mean_of_the_runs_and_a_rerun_reads_them_back";
    let out = scratch("table");
    let first = bench(&out, &[]);
    if !common::succeeded_or_skip(test, &first) {
        return;
    }
    let stderr = String::from_utf8_lossy(&first.stderr);
    let table: Vec<TableRow> =
        serde_json::from_value(json(&out.join("table.json"))).expect("table.json");
    assert_eq!(table.len(), 2, "{test}: one row per strategy");
    for (row, strategy) in table.iter().zip(["max", "average"]) {
        assert_eq!(
            (row.scene.as_str(), row.strategy.as_str()),
            ("push_small", strategy)
        );
        assert_eq!(row.runs, 2);
        // The cell is the mean and sample std of the two runs' own records.
        let finals: Vec<f64> = (1..=2)
            .map(|seed| {
                let dir = out.join("push_small").join(format!("{strategy}-s{seed}"));
                assert!(
                    dir.join("report.html").exists(),
                    "{test}: each run has its page"
                );
                let s = json(&dir.join("summary.json"));
                assert_eq!(s["seed"], seed);
                s["errors"]
                    .as_array()
                    .and_then(|e| e.last())
                    .and_then(|e| e.as_f64())
                    .expect("e_K")
            })
            .collect();
        let mean = (finals[0] + finals[1]) / 2.0;
        let std = (finals[0] - finals[1]).abs() / 2f64.sqrt();
        let cell = row.final_error.expect("final e_k");
        assert!(
            (cell.mean - mean).abs() < 1e-12,
            "{test}: {cell:?} vs {finals:?}"
        );
        assert!(
            (cell.std - std).abs() < 1e-12,
            "{test}: {cell:?} vs {finals:?}"
        );
        assert_eq!(cell.n, 2);
        let iou = row.final_iou.expect("IoU");
        assert!(iou.mean > 0.0 && iou.mean <= 1.0);
    }
    let runs = std::fs::read_to_string(out.join("runs.csv")).expect("runs.csv");
    assert_eq!(
        runs.lines().count(),
        1 + 4,
        "{test}: header and four runs:\n{runs}"
    );
    let csv = std::fs::read_to_string(out.join("table.csv")).expect("table.csv");
    assert_eq!(csv.lines().count(), 1 + 2, "{test}:\n{csv}");
    let html = std::fs::read_to_string(out.join("table.html")).expect("table.html");
    assert!(
        html.contains("push_small") && html.contains("average"),
        "{test}: html"
    );
    let stdout = String::from_utf8_lossy(&first.stdout);
    assert!(
        stdout.contains("final e_k"),
        "{test}: the terminal table:\n{stdout}"
    );
    assert!(
        stderr.matches("max_iterations at k = 2").count() == 4,
        "{test}: a line per run:\n{stderr}"
    );

    // The two strategies of a seed shared one set-up (the settled sand and I*); a run made
    // alone, with its own set-up, is the same run: the packing is the seed's, as for `run`.
    let alone = out.join("alone");
    let single = Command::new(env!("CARGO_BIN_EXE_sandservo"))
        .args([
            "run",
            "push_small",
            "--strategy",
            "average",
            "--seed",
            "2",
            "--max-iters",
            "1",
            "--termination",
            "budget",
            "--out",
        ])
        .arg(&alone)
        .output()
        .expect("sandservo runs");
    assert!(
        single.status.success(),
        "{}",
        String::from_utf8_lossy(&single.stderr)
    );
    let benched = json(
        &out.join("push_small")
            .join("average-s2")
            .join("summary.json"),
    );
    assert_eq!(
        json(&alone.join("summary.json"))["errors"],
        benched["errors"],
        "{test}: a benched run equals the same run alone"
    );
    let _ = std::fs::remove_dir_all(&alone);

    // A rerun reads the finished runs back: the same table, none run again.
    let again = bench(&out, &[]);
    assert!(
        again.status.success(),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
    assert_eq!(
        String::from_utf8_lossy(&again.stderr)
            .matches("finished earlier")
            .count(),
        4,
        "{test}: nothing rerun"
    );
    let table_again: Vec<TableRow> =
        serde_json::from_value(json(&out.join("table.json"))).expect("table.json");
    assert_eq!(table_again, table, "{test}: the same table");

    // A rerun with other controller parameters does not read those runs back as its own: it
    // is refused, naming the folder and the parameter that differs, and nothing is rerun.
    // Beside the benchmark's folder, not in it: a folder holds only the files its command
    // wrote.
    let params = out.with_extension("nearest.json");
    std::fs::write(&params, r#"{"push": {"matching": "nearest"}}"#).expect("params file");
    let other = bench(&out, &["--params", params.to_str().expect("utf-8 path")]);
    let stderr = String::from_utf8_lossy(&other.stderr);
    assert!(
        !other.status.success(),
        "{test}: other params accepted:\n{stderr}"
    );
    assert!(
        stderr.contains("holds a finished run of another set-up")
            && stderr.contains("params.push.matching")
            && stderr.contains("average-s2"),
        "{test}: the refusal names the folder and the difference:\n{stderr}"
    );
    assert_eq!(
        json(
            &out.join("push_small")
                .join("average-s2")
                .join("summary.json")
        )["errors"],
        benched["errors"],
        "{test}: the finished run is left as it was"
    );
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_file(&params);
}

#[test]
fn bad_flags_are_refused_before_any_sand_is_built() {
    let out = scratch("bad");
    for (extra, needle) in [
        (&["--seeds", "0"][..], "--seeds 0"),
        (&["--jobs", "0"][..], "--jobs 0"),
        (&["--strategies", "max,max"][..], "listed twice"),
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_sandservo"))
            .args(["bench-policies", "--scenes", "push_small", "--out"])
            .arg(&out)
            .args(extra)
            .output()
            .expect("runs");
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{extra:?} refused");
        assert!(stderr.contains(needle), "{extra:?}: names it: {stderr}");
        assert!(
            !out.join("push_small").exists(),
            "{extra:?}: refused before any run folder is made"
        );
    }
    let o = Command::new(env!("CARGO_BIN_EXE_sandservo"))
        .args(["bench-policies", "--scenes", "no_such_scene", "--out"])
        .arg(&out)
        .output()
        .expect("runs");
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("no_such_scene"));
    // The same scene twice would run two experiments into one folder.
    let o = Command::new(env!("CARGO_BIN_EXE_sandservo"))
        .args([
            "bench-policies",
            "--scenes",
            "push_small,push_small",
            "--out",
        ])
        .arg(&out)
        .output()
        .expect("runs");
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("listed twice"));
    assert!(!out.exists(), "nothing written");
}
