//! `sandservo sweep` on this machine: a plan's cells run on all cores, each into its own
//! folder; a second run skips them; a cell interrupted mid-run is redone (and only it);
//! `sweep merge` writes one row per cell (CSV and Parquet) and reports a cell that is
//! missing or present twice.

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use sandservo::sweep::run::CellRecord;

mod common;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sandservo-sweep-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch");
    dir
}

/// Two cells of push_small (ROI padding 5 and 20 px), one push each.
const PLAN: &str = r#"
name = "t"
scenes = ["push_small"]
strategies = ["max"]
seeds = [1]
max_iterations = 1
termination = "budget"
[grid]
"roi.padding_px" = [5, 20]
"#;

#[test]
fn a_local_sweep_runs_every_cell_resumes_and_merges_one_row_per_cell() {
    let dir = scratch("local");
    std::fs::write(dir.join("plan.toml"), PLAN).expect("plan");
    let o = common::sandservo_in(&dir, &["sweep", "plan.toml", "--out", "out", "--jobs", "2"]);
    if !common::succeeded_or_skip("local sweep", &o) {
        return;
    }
    let out = dir.join("out");
    let first = common::sweep_results(&out);
    assert_eq!(first.len(), 2, "{}", common::output_text(&o));
    for (r, _) in first.values() {
        assert_eq!(r.attempts, 1);
        assert_eq!(r.row.k_end, 2, "one push: k ends at 2");
        assert!(r.best_error <= r.row.first_error && r.best_error <= r.row.final_error);
        assert!(r.cell_wall_s >= r.experiment_wall_s);
        assert!(
            out.join("cells")
                .join(&r.id)
                .join("run/report.html")
                .is_file()
        );
    }
    let paddings: Vec<String> = first
        .values()
        .map(|(r, _)| r.setting["roi.padding_px"].to_string())
        .collect();
    assert_eq!(
        {
            let mut p = paddings.clone();
            p.sort();
            p
        },
        ["20", "5"]
    );

    // Again: nothing is run; the results are the same bytes.
    let o = common::sandservo_in(&dir, &["sweep", "plan.toml", "--out", "out"]);
    assert!(o.status.success(), "{}", common::output_text(&o));
    assert!(
        common::output_text(&o).contains("0 run, 2 skipped"),
        "{}",
        common::output_text(&o)
    );
    let again = common::sweep_results(&out);
    for (id, (_, bytes)) in &first {
        assert_eq!(&again[id].1, bytes, "cell {id} was redone");
    }

    // Merge: one row per cell, with the plan's column, in CSV and Parquet.
    let o = common::sandservo_in(&dir, &["sweep", "merge", "out"]);
    assert!(o.status.success(), "{}", common::output_text(&o));
    let csv = std::fs::read_to_string(out.join("sweep.csv")).expect("sweep.csv");
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    for col in [
        "id",
        "scene",
        "strategy",
        "seed",
        "roi.padding_px",
        "final_error",
        "best_error",
        "k_end",
        "final_iou",
        "final_height_rms_mm",
        "final_shape_rms_mm",
        "wall_s",
        "sim_s",
    ] {
        assert!(header.contains(&col), "{col} not in {header:?}");
    }
    assert_eq!(lines.count(), 2);
    let file = std::fs::File::open(out.join("sweep.parquet")).expect("parquet");
    let reader = ParquetRecordBatchReaderBuilder::try_new(file)
        .expect("parquet reads")
        .build()
        .expect("reader");
    let mut rows = 0;
    for batch in reader {
        let batch = batch.expect("batch");
        rows += batch.num_rows();
        let schema = batch.schema();
        assert_eq!(
            schema
                .field_with_name("roi.padding_px")
                .expect("setting column")
                .data_type(),
            &arrow_schema::DataType::Int64,
            "whole-number settings stay whole numbers"
        );
        let finals = batch
            .column_by_name("final_error")
            .expect("final_error")
            .as_any()
            .downcast_ref::<arrow_array::Float64Array>()
            .expect("floats");
        for i in 0..finals.len() {
            let id = batch
                .column_by_name("id")
                .expect("id")
                .as_any()
                .downcast_ref::<arrow_array::StringArray>()
                .expect("text")
                .value(i)
                .to_string();
            assert_eq!(
                finals.value(i).to_bits(),
                first[&id].0.row.final_error.to_bits(),
                "the Parquet value is the result's, bit for bit"
            );
        }
    }
    assert_eq!(rows, 2);
    let table = std::fs::read_to_string(out.join("table.html")).expect("table.html");
    assert!(table.contains("roi.padding_px=5") && table.contains("roi.padding_px=20"));
    let page = std::fs::read_to_string(out.join("sweep.html")).expect("sweep.html");
    assert!(page.contains("Every cell is present exactly once"));
    assert!(out.join("sweep_roi.padding_px.png").is_file());
    if let Some(dom) = common::dump_dom_or_skip("sweep report", &out.join("sweep.html")) {
        assert!(dom.contains("<h1>Sweep t"), "the page rendered: {dom:.300}");
        assert!(
            dom.contains("data-images-loaded=\"1/1\""),
            "the chart loaded: {dom:.600}"
        );
    }

    // A copy of a cell's folder elsewhere in the sweep: present twice, reported.
    let (id, _) = first.iter().next().expect("a cell");
    let copy = out.join("from-elsewhere").join(id);
    std::fs::create_dir_all(&copy).expect("copy dir");
    std::fs::copy(
        out.join("cells").join(id).join("result.json"),
        copy.join("result.json"),
    )
    .expect("copy");
    let o = common::sandservo_in(&dir, &["sweep", "merge", "out"]);
    assert!(!o.status.success());
    assert!(
        common::output_text(&o).contains(&format!("twice: {id}")),
        "{}",
        common::output_text(&o)
    );
    std::fs::remove_dir_all(out.join("from-elsewhere")).expect("clean");

    // A grown plan in the same folder: one value more, and a new axis at its default value.
    // The earlier cells are kept (not redone) and labelled by the new plan; the new one runs.
    std::fs::write(
        dir.join("plan.toml"),
        format!(
            "{}\"roi.min_area_px\" = [200]\n",
            PLAN.replace("[5, 20]", "[5, 20, 40]")
        ),
    )
    .expect("plan");
    let o = common::sandservo_in(&dir, &["sweep", "plan.toml", "--out", "out"]);
    assert!(o.status.success(), "{}", common::output_text(&o));
    assert!(
        common::output_text(&o).contains("1 run, 2 skipped"),
        "{}",
        common::output_text(&o)
    );
    assert!(
        common::output_text(&o).contains("holds an earlier plan of 2 cells; 2 of them"),
        "{}",
        common::output_text(&o)
    );
    let o = common::sandservo_in(&dir, &["sweep", "merge", "out"]);
    assert!(o.status.success(), "{}", common::output_text(&o));
    let csv = std::fs::read_to_string(out.join("sweep.csv")).expect("sweep.csv");
    let header: Vec<&str> = csv.lines().next().expect("header").split(',').collect();
    let col = header
        .iter()
        .position(|h| *h == "roi.min_area_px")
        .expect("the new axis's column");
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert_eq!(rows.len(), 3);
    for row in rows {
        assert_eq!(row.split(',').nth(col), Some("200"), "{row}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_interrupted_cell_is_reported_missing_then_redone_alone() {
    let dir = scratch("interrupt");
    // Cell 0 has one push, cell 1 enough to be interrupted in.
    let plan = r#"
name = "t"
scenes = ["push_small"]
strategies = ["max"]
seeds = [1]
termination = "budget"
[[cases]]
"scene.protocol.max_iterations" = 1
[[cases]]
"scene.protocol.max_iterations" = 8
"#;
    std::fs::write(dir.join("plan.toml"), plan).expect("plan");
    let out = dir.join("out");
    let mut child = Command::new(env!("CARGO_BIN_EXE_sandservo"))
        .args(["sweep", "plan.toml", "--out", "out", "--jobs", "1"])
        .current_dir(&dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("sweep starts");
    // Wait until the long cell has made its first push.
    let t0 = Instant::now();
    let long_cell = loop {
        let found = std::fs::read_dir(out.join("cells")).ok().and_then(|rd| {
            rd.filter_map(|e| e.ok().map(|e| e.path())).find(|p| {
                let long = std::fs::read_to_string(p.join("cell.json"))
                    .ok()
                    .and_then(|t| serde_json::from_str::<CellRecord>(&t).ok())
                    .is_some_and(|r| r.setting["scene.protocol.max_iterations"] == 8);
                long && std::fs::read_to_string(p.join("run/events.jsonl"))
                    .is_ok_and(|t| t.matches("\"event\":\"observed\"").count() >= 2)
            })
        });
        if let Some(p) = found {
            break p;
        }
        if let Some(status) = child.try_wait().expect("status") {
            let o = child.wait_with_output().expect("output");
            if !common::succeeded_or_skip("interrupted sweep", &o) {
                return;
            }
            panic!(
                "the sweep ended ({status}) before the long cell ran: {}",
                common::output_text(&o)
            );
        }
        assert!(
            t0.elapsed() < Duration::from_secs(240),
            "the long cell never started"
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    let pid = child.id().to_string();
    assert!(
        Command::new("kill")
            .args(["-INT", &pid])
            .status()
            .expect("kill")
            .success()
    );
    let o = child.wait_with_output().expect("sweep ends");
    assert_eq!(o.status.code(), Some(130), "{}", common::output_text(&o));
    assert!(
        common::output_text(&o).contains("interrupted; redone on the next run"),
        "{}",
        common::output_text(&o)
    );
    let before = common::sweep_results(&out);
    assert_eq!(
        before.len(),
        1,
        "only the short cell finished: {}",
        common::output_text(&o)
    );
    let long_id = long_cell
        .file_name()
        .expect("id")
        .to_string_lossy()
        .into_owned();
    assert!(!before.contains_key(&long_id));

    // Merge says which cell is missing.
    let o = common::sandservo_in(&dir, &["sweep", "merge", "out"]);
    assert!(!o.status.success());
    assert!(
        common::output_text(&o).contains(&format!("missing: {long_id}")),
        "{}",
        common::output_text(&o)
    );
    let merged: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("merge.json")).expect("merge.json"))
            .expect("json");
    assert_eq!(merged["missing"].as_array().map(Vec::len), Some(1));

    // Resume: the interrupted cell alone is run again.
    let o = common::sandservo_in(&dir, &["sweep", "plan.toml", "--out", "out"]);
    assert!(o.status.success(), "{}", common::output_text(&o));
    assert!(
        common::output_text(&o).contains("1 run, 1 skipped"),
        "{}",
        common::output_text(&o)
    );
    let after = common::sweep_results(&out);
    assert_eq!(after.len(), 2);
    for (id, (_, bytes)) in &before {
        assert_eq!(&after[id].1, bytes, "the finished cell {id} was redone");
    }
    assert_eq!(after[&long_id].0.attempts, 2);
    let record: CellRecord = serde_json::from_str(
        &std::fs::read_to_string(long_cell.join("cell.json")).expect("cell.json"),
    )
    .expect("record");
    assert_eq!(record.attempts, 2);
    let o = common::sandservo_in(&dir, &["sweep", "merge", "out"]);
    assert!(o.status.success(), "{}", common::output_text(&o));
    let _ = std::fs::remove_dir_all(&dir);
}
