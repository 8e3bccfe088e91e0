//! `sandservo sweep merge DIR`: every cell's result into one table (`sweep.csv`,
//! `sweep.parquet`: one row per run with the plan's columns), the policy-benchmark table over
//! seeds per scene, strategy and setting (`table.*`, as `bench-policies` writes it), a chart
//! per swept number, and `merge.json`: what is missing, what is there twice, what is not in
//! the plan, and the sweep's throughput.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result};
use arrow_array::{
    ArrayRef, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray, UInt32Array,
    UInt64Array,
};
use arrow_schema::{DataType, Field, Schema};
use serde::Serialize;
use serde_json::Value;

use super::charts::axis_chart;
use super::plan::{Plan, setting_label};
use super::run::{CELLS_DIR, CellResult, FAILED_JSON, PLAN_JSON, RESULT_JSON, RUN_DIR};
use crate::policy_bench::{RunRow, TableRow, csv_field, summarize, write_table_files};
use sandservo_controller::shaping::write_atomic;

/// Deepest folder searched for results below the sweep folder (results copied in from
/// elsewhere sit a few levels down; `run/` folders are not entered).
pub const MAX_SEARCH_DEPTH: usize = 8;
/// Most entries looked at while searching (bounds a merge pointed at a huge tree).
pub const MAX_SEARCH_ENTRIES: usize = 2_000_000;

/// A cell of the plan without a result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Missing {
    /// Its id.
    pub id: String,
    /// `scene, strategy, seed, setting`.
    pub what: String,
    /// Why it failed, when it did (`failed.json`).
    pub failed: Option<String>,
}

/// Throughput of the runs merged (those run, not read back).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Throughput {
    /// Runs measured.
    pub runs: usize,
    /// Wall seconds from the first start to the last finish.
    pub span_s: f64,
    /// Runs per hour over that span.
    pub runs_per_hour: f64,
    /// Median wall seconds of one run's experiment.
    pub median_experiment_s: f64,
    /// Median wall seconds of the sweep layer around one run (cell minus experiment).
    pub median_overhead_s: f64,
    /// Largest such overhead.
    pub max_overhead_s: f64,
}

/// What the merge found (also `merge.json`).
#[derive(Debug, Clone, Serialize)]
pub struct Merged {
    /// The plan's name.
    pub plan: String,
    /// Cells in the plan.
    pub cells: usize,
    /// Results merged, in plan order (one per cell).
    #[serde(skip)]
    pub results: Vec<CellResult>,
    /// Cells with no result.
    pub missing: Vec<Missing>,
    /// Cells with more than one result, and where they are (the first is the one merged).
    pub twice: BTreeMap<String, Vec<PathBuf>>,
    /// Results of cells that are not in the plan (an earlier plan's, or copied in).
    pub not_in_plan: Vec<PathBuf>,
    /// Files that could not be read as results, and why.
    pub unreadable: Vec<String>,
    /// The merged runs' throughput (`None`: no run was timed).
    pub throughput: Option<Throughput>,
}

impl Merged {
    /// Whether every cell is present exactly once.
    pub fn complete(&self) -> bool {
        self.missing.is_empty() && self.twice.is_empty() && self.unreadable.is_empty()
    }
}

/// Finds every result below `dir` and matches them to its plan (`dir/plan.json`).
pub fn merge(dir: &Path) -> Result<Merged> {
    let plan_path = dir.join(PLAN_JSON);
    let plan = Plan::load(&plan_path).with_context(|| {
        format!(
            "{} (is {} a sweep folder?)",
            plan_path.display(),
            dir.display()
        )
    })?;
    let expansion = plan.expand()?;
    let mut found: BTreeMap<String, Vec<(PathBuf, CellResult)>> = BTreeMap::new();
    let mut unreadable = Vec::new();
    let mut entries = 0usize;
    search(
        dir,
        0,
        &mut entries,
        &mut |path| match std::fs::read_to_string(path)
            .map_err(anyhow::Error::from)
            .and_then(|t| serde_json::from_str::<CellResult>(&t).map_err(anyhow::Error::from))
        {
            Ok(r) => found
                .entry(r.id.clone())
                .or_default()
                .push((path.to_path_buf(), r)),
            Err(e) => unreadable.push(format!("{}: {e:#}", path.display())),
        },
    )?;
    let canonical = |id: &str| dir.join(CELLS_DIR).join(id).join(RESULT_JSON);
    let mut results = Vec::new();
    let mut missing = Vec::new();
    let mut twice = BTreeMap::new();
    for cell in &expansion.cells {
        match found.remove(&cell.id) {
            Some(mut list) => {
                // The result in the cell's own folder first.
                list.sort_by_key(|(p, _)| *p != canonical(&cell.id));
                if list.len() > 1 {
                    twice.insert(
                        cell.id.clone(),
                        list.iter().map(|(p, _)| p.clone()).collect(),
                    );
                }
                // Labelled by this plan: a cell kept from an earlier plan may have been
                // described by fewer overrides (a new axis whose value is the default).
                let mut r = list.swap_remove(0).1;
                r.setting = expansion.setting(cell).clone();
                results.push(r);
            }
            None => {
                let failed =
                    std::fs::read_to_string(dir.join(CELLS_DIR).join(&cell.id).join(FAILED_JSON))
                        .ok()
                        .and_then(|t| serde_json::from_str::<Value>(&t).ok())
                        .and_then(|v| v.get("error").and_then(Value::as_str).map(String::from));
                missing.push(Missing {
                    id: cell.id.clone(),
                    what: expansion.describe(cell),
                    failed,
                });
            }
        }
    }
    let not_in_plan = found.into_values().flatten().map(|(p, _)| p).collect();
    let throughput = throughput(&results);
    Ok(Merged {
        plan: plan.name.clone(),
        cells: expansion.cells.len(),
        results,
        missing,
        twice,
        not_in_plan,
        unreadable,
        throughput,
    })
}

fn search(
    dir: &Path,
    depth: usize,
    entries: &mut usize,
    on_result: &mut dyn FnMut(&Path),
) -> Result<()> {
    let rd = std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))?;
    let mut children: Vec<_> = rd.collect::<std::io::Result<_>>()?;
    children.sort_by_key(|e| e.file_name());
    for e in children {
        *entries += 1;
        anyhow::ensure!(
            *entries <= MAX_SEARCH_ENTRIES,
            "more than {MAX_SEARCH_ENTRIES} files below the sweep folder: is it the right folder?"
        );
        let name = e.file_name();
        let path = e.path();
        let kind = e.file_type()?;
        if kind.is_dir() {
            if depth < MAX_SEARCH_DEPTH && name != RUN_DIR {
                search(&path, depth + 1, entries, on_result)?;
            }
        } else if kind.is_file() && name == RESULT_JSON {
            on_result(&path);
        }
    }
    Ok(())
}

fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn throughput(results: &[CellResult]) -> Option<Throughput> {
    let timed: Vec<&CellResult> = results.iter().filter(|r| !r.read_back).collect();
    if timed.is_empty() {
        return None;
    }
    let start = timed
        .iter()
        .map(|r| r.started_unix_s)
        .fold(f64::INFINITY, f64::min);
    let end = timed
        .iter()
        .map(|r| r.finished_unix_s)
        .fold(f64::NEG_INFINITY, f64::max);
    let span_s = (end - start).max(1e-9);
    let overheads: Vec<f64> = timed
        .iter()
        .map(|r| (r.cell_wall_s - r.experiment_wall_s).max(0.0))
        .collect();
    Some(Throughput {
        runs: timed.len(),
        span_s,
        runs_per_hour: timed.len() as f64 / span_s * 3600.0,
        median_experiment_s: median(timed.iter().map(|r| r.experiment_wall_s).collect()),
        max_overhead_s: overheads.iter().copied().fold(0.0, f64::max),
        median_overhead_s: median(overheads),
    })
}

/// The files a merge wrote.
#[derive(Debug, Clone)]
pub struct MergeFiles {
    /// `sweep.csv`.
    pub csv: PathBuf,
    /// `sweep.parquet`.
    pub parquet: PathBuf,
    /// `table.html` (and `table.csv`, `table.json` beside it).
    pub table_html: PathBuf,
    /// `sweep.html`: the charts and the summary.
    pub html: PathBuf,
    /// The table over seeds.
    pub table: Vec<TableRow>,
}

/// One column of the merged table: its name, its Parquet type and its value in a row.
type Column<'a> = (&'a str, Kind, fn(&CellResult) -> Cell);

/// A value of the merged table.
enum Cell {
    Text(String),
    Int(u64),
    Num(f64),
    OptNum(Option<f64>),
}

/// A column's type, fixed whatever the rows (an empty merge has the same schema).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Text,
    U32,
    U64,
    F64,
    OptF64,
}

const COLUMNS: &[Column<'static>] = &[
    ("termination", Kind::Text, |r| {
        Cell::Text(r.row.termination.clone())
    }),
    ("k_end", Kind::U32, |r| Cell::Int(u64::from(r.row.k_end))),
    ("actions", Kind::U64, |r| Cell::Int(r.row.actions as u64)),
    ("first_error", Kind::F64, |r| Cell::Num(r.row.first_error)),
    ("final_error", Kind::F64, |r| Cell::Num(r.row.final_error)),
    ("best_error", Kind::F64, |r| Cell::Num(r.best_error)),
    ("final_iou", Kind::OptF64, |r| Cell::OptNum(r.row.final_iou)),
    ("final_height_rms_mm", Kind::OptF64, |r| {
        Cell::OptNum(r.row.final_height_rms_mm)
    }),
    ("final_shape_rms_mm", Kind::OptF64, |r| {
        Cell::OptNum(r.row.final_shape_rms_mm)
    }),
    ("sim_s", Kind::F64, |r| Cell::Num(r.row.sim_s)),
    ("wall_s", Kind::F64, |r| Cell::Num(r.row.wall_s)),
    ("experiment_wall_s", Kind::F64, |r| {
        Cell::Num(r.experiment_wall_s)
    }),
    ("cell_wall_s", Kind::F64, |r| Cell::Num(r.cell_wall_s)),
    ("attempts", Kind::U32, |r| Cell::Int(u64::from(r.attempts))),
    ("shard", Kind::Text, |r| Cell::Text(r.shard.clone())),
    ("host", Kind::Text, |r| Cell::Text(r.host.clone())),
];

/// How a setting column is stored: numbers as numbers, booleans as booleans, the rest as text.
#[derive(Debug, Clone, Copy, PartialEq)]
enum SettingType {
    Int,
    Number,
    Bool,
    Text,
}

fn setting_type(results: &[CellResult], path: &str) -> SettingType {
    let values: Vec<&Value> = results.iter().filter_map(|r| r.setting.get(path)).collect();
    if values.iter().all(|v| v.is_i64()) {
        SettingType::Int
    } else if values.iter().all(|v| v.is_number()) {
        SettingType::Number
    } else if values.iter().all(|v| v.is_boolean()) {
        SettingType::Bool
    } else {
        SettingType::Text
    }
}

fn setting_text(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// Writes the merged table, the table over seeds, the charts and `merge.json` into `dir`.
pub fn write_outputs(dir: &Path, merged: &Merged) -> Result<MergeFiles> {
    let plan = Plan::load(&dir.join(PLAN_JSON))?;
    let paths = plan.setting_paths();
    let results = &merged.results;
    let write = |name: &str, bytes: &[u8]| -> Result<PathBuf> {
        let p = dir.join(name);
        write_atomic(&p, bytes).with_context(|| format!("writing {}", p.display()))?;
        Ok(p)
    };

    // sweep.csv
    let mut csv = String::from("id,scene,strategy,seed");
    for p in &paths {
        csv.push(',');
        csv.push_str(&csv_field(p));
    }
    for (name, _, _) in COLUMNS {
        csv.push(',');
        csv.push_str(name);
    }
    csv.push('\n');
    for r in results {
        csv.push_str(&format!(
            "{},{},{},{}",
            r.id,
            csv_field(&r.row.scene),
            r.row.strategy,
            r.row.seed
        ));
        for p in &paths {
            csv.push(',');
            if let Some(v) = r.setting.get(p) {
                csv.push_str(&csv_field(&setting_text(v)));
            }
        }
        for (_, _, get) in COLUMNS {
            csv.push(',');
            match get(r) {
                Cell::Text(s) => csv.push_str(&csv_field(&s)),
                Cell::Int(i) => csv.push_str(&i.to_string()),
                Cell::Num(x) => csv.push_str(&x.to_string()),
                Cell::OptNum(x) => csv.push_str(&x.map_or(String::new(), |x| x.to_string())),
            }
        }
        csv.push('\n');
    }
    let csv_path = write("sweep.csv", csv.as_bytes())?;

    // sweep.parquet
    let parquet_path = dir.join("sweep.parquet");
    write_parquet(&parquet_path, results, &paths)?;

    // The table over seeds, per scene, strategy and setting, in plan order.
    let mut groups: Vec<(String, Vec<&RunRow>)> = Vec::new();
    let mut index: BTreeMap<(String, String, String), usize> = BTreeMap::new();
    for r in results {
        let label = setting_label(&r.setting);
        let key = (r.row.scene.clone(), r.row.strategy.clone(), label.clone());
        let i = *index.entry(key).or_insert_with(|| {
            groups.push((label, Vec::new()));
            groups.len() - 1
        });
        groups[i].1.push(&r.row);
    }
    let table: Vec<TableRow> = groups
        .into_iter()
        .map(|(label, g)| summarize(&g, label))
        .collect();
    let rows: Vec<RunRow> = results.iter().map(|r| r.row.clone()).collect();
    let links: Vec<String> = results
        .iter()
        .map(|r| format!("{CELLS_DIR}/{}/{RUN_DIR}/report.html", r.id))
        .collect();
    let labels: Vec<String> = results.iter().map(|r| setting_label(&r.setting)).collect();
    write_table_files(dir, &table, &rows, &links, &labels)?;

    // A chart per swept number with two values or more.
    let mut charts = Vec::new();
    for axis in &plan.grid {
        let numeric: Vec<f64> = axis.values.iter().filter_map(Value::as_f64).collect();
        if numeric.len() != axis.values.len() || numeric.len() < 2 {
            continue;
        }
        let name = format!("sweep_{}.png", crate::experiment::folder_name(&axis.path));
        axis_chart(&axis.path, results, &dir.join(&name))?;
        charts.push(name);
    }

    let merge_json = write(
        "merge.json",
        serde_json::to_string_pretty(merged)?.as_bytes(),
    )?;
    let mut env = crate::report::templates()?;
    env.add_template("sweep_report.html", include_str!("sweep_report.html"))
        .context("the sweep report template")?;
    let html = env
        .get_template("sweep_report.html")
        .context("the sweep report template")?
        .render(minijinja::context! {
            plan => minijinja::value::Serde(&plan),
            merged => minijinja::value::Serde(merged),
            charts => charts,
            complete => merged.complete(),
            merged_runs => results.len(),
            merge_json => merge_json.file_name().map(|n| n.to_string_lossy().into_owned()),
        })
        .context("rendering the sweep report")?;
    let html_path = write("sweep.html", html.as_bytes())?;
    Ok(MergeFiles {
        csv: csv_path,
        parquet: parquet_path,
        table_html: dir.join("table.html"),
        html: html_path,
        table,
    })
}

fn write_parquet(path: &Path, results: &[CellResult], paths: &[String]) -> Result<()> {
    let mut fields = vec![
        Field::new("id", DataType::Utf8, false),
        Field::new("scene", DataType::Utf8, false),
        Field::new("strategy", DataType::Utf8, false),
        Field::new("seed", DataType::UInt64, false),
    ];
    let mut columns: Vec<ArrayRef> = vec![
        Arc::new(StringArray::from_iter_values(results.iter().map(|r| &r.id))),
        Arc::new(StringArray::from_iter_values(
            results.iter().map(|r| &r.row.scene),
        )),
        Arc::new(StringArray::from_iter_values(
            results.iter().map(|r| &r.row.strategy),
        )),
        Arc::new(UInt64Array::from_iter_values(
            results.iter().map(|r| r.row.seed),
        )),
    ];
    for p in paths {
        let values = results.iter().map(|r| r.setting.get(p));
        let (ty, col): (DataType, ArrayRef) = match setting_type(results, p) {
            SettingType::Int => (
                DataType::Int64,
                Arc::new(
                    values
                        .map(|v| v.and_then(Value::as_i64))
                        .collect::<Int64Array>(),
                ),
            ),
            SettingType::Number => (
                DataType::Float64,
                Arc::new(
                    values
                        .map(|v| v.and_then(Value::as_f64))
                        .collect::<Float64Array>(),
                ),
            ),
            SettingType::Bool => (
                DataType::Boolean,
                Arc::new(
                    values
                        .map(|v| v.and_then(Value::as_bool))
                        .collect::<BooleanArray>(),
                ),
            ),
            SettingType::Text => (
                DataType::Utf8,
                Arc::new(values.map(|v| v.map(setting_text)).collect::<StringArray>()),
            ),
        };
        fields.push(Field::new(p, ty, true));
        columns.push(col);
    }
    for (name, kind, get) in COLUMNS {
        let cells: Vec<Cell> = results.iter().map(get).collect();
        let text = |c: &Cell| match c {
            Cell::Text(s) => s.clone(),
            _ => String::new(),
        };
        let int = |c: &Cell| match c {
            Cell::Int(i) => *i,
            _ => 0,
        };
        let num = |c: &Cell| match c {
            Cell::Num(x) => Some(*x),
            Cell::OptNum(x) => *x,
            _ => None,
        };
        let (ty, col): (DataType, ArrayRef) = match kind {
            Kind::Text => (
                DataType::Utf8,
                Arc::new(StringArray::from_iter_values(cells.iter().map(text))),
            ),
            Kind::U32 => (
                DataType::UInt32,
                Arc::new(UInt32Array::from_iter_values(
                    cells
                        .iter()
                        .map(|c| u32::try_from(int(c)).unwrap_or(u32::MAX)),
                )),
            ),
            Kind::U64 => (
                DataType::UInt64,
                Arc::new(UInt64Array::from_iter_values(cells.iter().map(int))),
            ),
            Kind::F64 => (
                DataType::Float64,
                Arc::new(Float64Array::from_iter_values(
                    cells.iter().map(|c| num(c).unwrap_or(f64::NAN)),
                )),
            ),
            Kind::OptF64 => (
                DataType::Float64,
                Arc::new(cells.iter().map(num).collect::<Float64Array>()),
            ),
        };
        fields.push(Field::new(*name, ty, *kind == Kind::OptF64));
        columns.push(col);
    }
    let schema = Arc::new(Schema::new(fields));
    let batch =
        RecordBatch::try_new(Arc::clone(&schema), columns).context("building the merged table")?;
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    let file =
        std::fs::File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    let mut writer = parquet::arrow::ArrowWriter::try_new(file, schema, None)
        .context("starting the Parquet file")?;
    writer.write(&batch).context("writing the Parquet file")?;
    writer.close().context("finishing the Parquet file")?;
    std::fs::rename(&tmp, path).with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}
