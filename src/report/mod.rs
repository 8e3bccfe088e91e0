//! A run's report (`report.html` beside `summary.json`), readable offline: the paper's image
//! strip with each action drawn on its image, the error `e_k` against `k`, the ground-truth
//! curves, the actions with their times, and the plotted numbers in `report_data.json`.
//!
//! Everything is read back from what the run wrote (`summary.json`, `truth.json`, `I_k` as
//! `iter_XXX.png`, `desired.png`), so `sandservo report DIR` rebuilds the page of any run, and
//! a test can check that the plotted numbers are the logged ones.
//!
//! - [`data`]: the plotted series ([`RunReportData`], `report_data.json`).
//! - [`charts`]: the curves, drawn with plotters.
//! - [`strip`]: the image strip, with pushes as arrows and taps as boxes.
//! - the page: a minijinja template (`run_report.html`).

pub mod charts;
pub mod data;
pub mod strip;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use sandservo_controller::shaping::{RunSummary, write_atomic};

use crate::truth::TruthRecord;
pub use data::{ActionRow, RunReportData, serde_name};

/// Every file of a run's report starts with this, so that the output folder's rules
/// (`shaping::folder`) know them as run files.
pub const REPORT_FILE_PREFIX: &str = "report";
/// The page.
pub const REPORT_HTML: &str = "report.html";
/// The plotted numbers.
pub const REPORT_DATA: &str = "report_data.json";
/// `e_k` against `k`.
pub const ERROR_CHART: &str = "report_error.png";
/// The ground-truth curves.
pub const TRUTH_CHART: &str = "report_truth.png";
/// The image strip.
pub const STRIP: &str = "report_strip.png";

const TEMPLATE: &str = include_str!("run_report.html");

/// The templates every report page shares (its parts, included by name).
pub fn templates() -> Result<minijinja::Environment<'static>> {
    let mut env = minijinja::Environment::new();
    env.add_template("images_loaded.html", include_str!("images_loaded.html"))
        .context("the report templates")?;
    Ok(env)
}

/// The files a report wrote.
#[derive(Debug, Clone)]
pub struct ReportFiles {
    /// `report.html`.
    pub html: PathBuf,
    /// `report_data.json`.
    pub data: PathBuf,
    /// The PNGs the page shows.
    pub images: Vec<PathBuf>,
}

/// Reads `summary.json` and (if present) `truth.json` from a run folder.
pub fn read_run(dir: &Path) -> Result<(RunSummary, Option<TruthRecord>)> {
    let path = dir.join("summary.json");
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("reading {} (is this a run folder?)", path.display()))?;
    let summary: RunSummary =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    let truth_path = dir.join("truth.json");
    let truth = if truth_path.exists() {
        let text = std::fs::read_to_string(&truth_path)
            .with_context(|| format!("reading {}", truth_path.display()))?;
        Some(
            serde_json::from_str(&text)
                .with_context(|| format!("parsing {}", truth_path.display()))?,
        )
    } else {
        None
    };
    Ok((summary, truth))
}

/// Writes the report of the run in `dir` (whose `summary.json`, `truth.json` and images are
/// given or already there) into the same folder.
pub fn write_run_report(
    dir: &Path,
    summary: &RunSummary,
    truth: Option<&TruthRecord>,
) -> Result<ReportFiles> {
    let data = RunReportData::new(summary, truth);
    // Listed in the folder's manifest before any is drawn (the charts are written by
    // plotters, not `write_atomic`).
    for name in [REPORT_DATA, ERROR_CHART, TRUTH_CHART, STRIP, REPORT_HTML] {
        sandservo_controller::shaping::claim(&dir.join(name))?;
    }
    let data_path = dir.join(REPORT_DATA);
    write_atomic(&data_path, serde_json::to_string_pretty(&data)?.as_bytes())
        .with_context(|| format!("writing {}", data_path.display()))?;

    let mut images = Vec::new();
    let error_chart = dir.join(ERROR_CHART);
    charts::error_chart(&data, &error_chart)?;
    images.push(error_chart);
    let truth_chart = if data.has_truth() {
        let p = dir.join(TRUTH_CHART);
        charts::truth_chart(&data, &p)?;
        images.push(p);
        true
    } else {
        false
    };
    let strip_path = dir.join(STRIP);
    let strip_written = strip::write_strip(dir, summary, &data, &strip_path)?;
    if strip_written {
        images.push(strip_path);
    }

    let mut env = templates()?;
    env.add_template("run_report.html", TEMPLATE)
        .context("the report template")?;
    let page = env
        .get_template("run_report.html")
        .context("the report template")?
        .render(minijinja::context! {
            data => minijinja::value::Serde(&data),
            error_chart => ERROR_CHART,
            truth_chart => truth_chart.then_some(TRUTH_CHART),
            strip => strip_written.then_some(STRIP),
            report_data => REPORT_DATA,
        })
        .context("rendering the report page")?;
    let html = dir.join(REPORT_HTML);
    write_atomic(&html, page.as_bytes()).with_context(|| format!("writing {}", html.display()))?;
    Ok(ReportFiles {
        html,
        data: data_path,
        images,
    })
}
