//! The sweep layer (issue 16): its cost per run, and a local sweep's throughput.
//!
//! 1. Without physics, on a plan of `LAYER_CELLS` cells (push_small x 2 strategies x 10 seeds
//!    x a 5 x 10 grid): expanding it (overrides applied, ids hashed), skipping every cell of
//!    a finished sweep (what a resumed sweep or a resubmitted Slurm task pays per cell), and
//!    merging their results (sweep.csv, sweep.parquet, table.*, the charts). Medians of
//!    `REPEATS`, per cell.
//! 2. A real local sweep of `SANDSERVO_BENCH_SWEEP_PLAN` (default `sweeps/bench.toml`), with
//!    one run at a time and then one per core (`--jobs 1`, `--jobs N`), through the CLI as a
//!    user runs it: runs per hour, the ratio, and the sweep layer's overhead per run as the
//!    merge measures it (each cell's wall time minus its experiment's).
//!
//! Run: `cargo bench --bench sweep` (part 2 takes about 6 minutes on 2 cores; skip it with
//! `SANDSERVO_BENCH_SWEEP_PLAN=none`).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use sandservo::controller::plant::interrupt::StopRequest;
use sandservo::sweep::merge::{merge, write_outputs};
use sandservo::sweep::run::{CellResult, PLAN_JSON, RESULT_JSON};
use sandservo::sweep::{Outcome, Plan, Shard, Sweep};

/// Cells of the layer plan.
const LAYER_CELLS: usize = 2 * 10 * 5 * 10;
/// Repeats of each layer measurement.
const REPEATS: usize = 5;

const LAYER_PLAN: &str = r#"
name = "layer"
scenes = ["push_small"]
strategies = ["max", "average"]
seeds = 10
[grid]
"roi.padding_px" = [4, 8, 12, 16, 20]
"termination.relaxed_max_increase" = [0.001, 0.002, 0.003, 0.004, 0.005, 0.006, 0.007, 0.008, 0.009, 0.01]
"#;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    if let Err(e) = layer() {
        eprintln!("sweep bench (layer): {e:#}");
        std::process::exit(1);
    }
    let plan = std::env::var("SANDSERVO_BENCH_SWEEP_PLAN").unwrap_or_else(|_| {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("sweeps/bench.toml")
            .to_string_lossy()
            .into_owned()
    });
    if plan != "none"
        && let Err(e) = throughput(Path::new(&plan))
    {
        eprintln!("sweep bench (throughput): {e:#}");
        std::process::exit(1);
    }
}

fn layer() -> anyhow::Result<()> {
    let dir = std::env::temp_dir().join(format!("sandservo-bench-sweep-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut expand_s = Vec::new();
    for _ in 0..REPEATS {
        let t = Instant::now();
        let plan = Plan::from_toml(LAYER_PLAN, Path::new("."))?;
        let e = plan.expand()?;
        assert_eq!(e.cells.len(), LAYER_CELLS);
        expand_s.push(t.elapsed().as_secs_f64());
    }
    // A finished sweep: every cell's result in its folder (a copy of one template).
    let sweep = Sweep::new(Plan::from_toml(LAYER_PLAN, Path::new("."))?, &dir)?;
    sweep.write_plan()?;
    let template = template_result();
    for cell in &sweep.expansion.cells {
        let mut r = template.clone();
        r.id = cell.id.clone();
        r.setting = sweep.expansion.setting(cell).clone();
        r.row.seed = cell.seed;
        r.row.strategy = sandservo::report::serde_name(&cell.strategy);
        r.row.final_error = 0.4 + 1e-4 * (cell.seed as f64);
        let d = sweep.cell_dir(cell);
        std::fs::create_dir_all(&d)?;
        std::fs::write(d.join(RESULT_JSON), serde_json::to_vec(&r)?)?;
    }
    let stop = StopRequest::new();
    let users = sweep.setup_users(Shard::ALL);
    let mut skip_s = Vec::new();
    for _ in 0..REPEATS {
        let t = Instant::now();
        for (cell, &u) in sweep.shard_cells(Shard::ALL).iter().zip(&users) {
            match sweep.run_cell(cell, Shard::ALL, u, &stop, &mut |_| {}) {
                Outcome::Skipped { .. } => {}
                other => anyhow::bail!("cell {} not skipped: {other:?}", cell.id),
            }
        }
        skip_s.push(t.elapsed().as_secs_f64());
    }
    let mut merge_s = Vec::new();
    for _ in 0..REPEATS {
        let t = Instant::now();
        let m = merge(&dir)?;
        anyhow::ensure!(
            m.complete() && m.results.len() == LAYER_CELLS,
            "merge incomplete"
        );
        write_outputs(&dir, &m)?;
        merge_s.push(t.elapsed().as_secs_f64());
    }
    let per_cell_ms = |v: Vec<f64>| 1000.0 * median(v) / LAYER_CELLS as f64;
    println!(
        "sweep layer, {LAYER_CELLS} cells (median of {REPEATS}): expand {:.3} ms a cell, \
         skip a finished cell {:.3} ms, merge {:.3} ms a cell",
        per_cell_ms(expand_s),
        per_cell_ms(skip_s),
        per_cell_ms(merge_s)
    );
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

fn template_result() -> CellResult {
    serde_json::from_value(serde_json::json!({
        "id": "", "setting": {},
        "row": {"scene": "push_small", "strategy": "max", "seed": 1, "termination": "max_iterations",
                "k_end": 5, "actions": 4, "first_error": 0.49, "final_error": 0.46,
                "final_iou": 0.85, "final_height_rms_mm": 3.5, "final_shape_rms_mm": 1.7,
                "sim_s": 14.5, "wall_s": 5.0},
        "best_error": 0.46, "attempts": 1, "shard": "0/1", "host": "bench",
        "started_unix_s": 0.0, "finished_unix_s": 5.0, "experiment_wall_s": 5.0,
        "cell_wall_s": 5.0002, "read_back": false
    }))
    .expect("template result")
}

fn throughput(plan: &Path) -> anyhow::Result<()> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut rates = Vec::new();
    for jobs in [1, cores] {
        let out: PathBuf = std::env::temp_dir().join(format!(
            "sandservo-bench-sweep-j{jobs}-{}",
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&out);
        let t = Instant::now();
        let o = Command::new(env!("CARGO_BIN_EXE_sandservo"))
            .arg("sweep")
            .arg(plan)
            .arg("--out")
            .arg(&out)
            .args(["--jobs", &jobs.to_string()])
            .output()?;
        anyhow::ensure!(
            o.status.success(),
            "sweep --jobs {jobs}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let wall = t.elapsed().as_secs_f64();
        let m = merge(&out)?;
        anyhow::ensure!(m.complete(), "sweep --jobs {jobs} incomplete");
        let t = m
            .throughput
            .clone()
            .ok_or_else(|| anyhow::anyhow!("no timed run"))?;
        let runs = m.results.len();
        let per_hour = runs as f64 / wall * 3600.0;
        println!(
            "local sweep {} ({runs} runs), --jobs {jobs}: {wall:.0} s wall (process), {per_hour:.0} \
             runs/hour; median run {:.1} s; sweep layer per run median {:.2} ms, max {:.2} ms",
            plan.display(),
            t.median_experiment_s,
            1000.0 * t.median_overhead_s,
            1000.0 * t.max_overhead_s
        );
        rates.push(per_hour);
        anyhow::ensure!(out.join(PLAN_JSON).exists());
        let _ = std::fs::remove_dir_all(&out);
    }
    if rates.len() == 2 {
        println!(
            "--jobs {cores} / --jobs 1 throughput: {:.2}x",
            rates[1] / rates[0]
        );
    }
    Ok(())
}
