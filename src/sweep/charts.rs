//! The sweep report's charts: per swept number, the final `e_k` and the final height error
//! at the shape scale (mean ± std over seeds) against the value, a line per scene, strategy
//! and the other overrides.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Result;
use plotters::prelude::*;
use serde_json::Value;

use super::plan::{Setting, setting_label};
use super::run::CellResult;
use crate::policy_bench::MeanStd;
use crate::report::charts::{padded_range, plot_err};

/// One panel's size, px.
const PANEL_PX: (u32, u32) = (560, 380);
/// Most lines drawn in one panel (the rest are in the table).
const MAX_SERIES: usize = 10;

/// What a panel plots of a run.
type Metric = fn(&CellResult) -> Option<f64>;

/// Draws the chart of `path` (a grid axis whose values are numbers) to `file`.
pub fn axis_chart(path: &str, results: &[CellResult], file: &Path) -> Result<()> {
    let what = file.display().to_string();
    // series label -> x -> values
    let mut series: BTreeMap<String, BTreeMap<u64, (f64, Vec<&CellResult>)>> = BTreeMap::new();
    for r in results {
        let Some(x) = r.setting.get(path).and_then(Value::as_f64) else {
            continue;
        };
        let mut rest: Setting = r.setting.clone();
        rest.remove(path);
        let label = if rest.is_empty() {
            format!("{} {}", r.row.scene, r.row.strategy)
        } else {
            format!(
                "{} {} {}",
                r.row.scene,
                r.row.strategy,
                setting_label(&rest)
            )
        };
        series
            .entry(label)
            .or_default()
            .entry(x.to_bits())
            .or_insert_with(|| (x, Vec::new()))
            .1
            .push(r);
    }
    let root = BitMapBackend::new(file, (PANEL_PX.0 * 2, PANEL_PX.1)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err(&what))?;
    let panels = root.split_evenly((1, 2));
    let metrics: [(&str, Metric); 2] = [
        ("final e_k", |r| Some(r.row.final_error)),
        ("final height error at 10 mm, mm", |r| {
            r.row.final_shape_rms_mm
        }),
    ];
    for (panel, (name, metric)) in panels.iter().zip(metrics) {
        let lines: Vec<(String, Vec<(f64, MeanStd)>)> = series
            .iter()
            .take(MAX_SERIES)
            .map(|(label, xs)| {
                let mut pts: Vec<(f64, MeanStd)> = xs
                    .values()
                    .filter_map(|(x, rs)| {
                        MeanStd::of(rs.iter().filter_map(|r| metric(r))).map(|m| (*x, m))
                    })
                    .collect();
                pts.sort_by(|a, b| a.0.total_cmp(&b.0));
                (label.clone(), pts)
            })
            .filter(|(_, pts)| !pts.is_empty())
            .collect();
        let xs = lines.iter().flat_map(|(_, p)| p.iter().map(|(x, _)| *x));
        let (x0, x1) = padded_range(xs);
        let ys = lines
            .iter()
            .flat_map(|(_, p)| p.iter().flat_map(|(_, m)| [m.mean - m.std, m.mean + m.std]));
        let (y0, y1) = padded_range(ys);
        let mut chart = ChartBuilder::on(panel)
            .caption(format!("{name} vs {path}"), ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(plot_err(&what))?;
        chart
            .configure_mesh()
            .x_desc(path)
            .y_desc(name)
            .draw()
            .map_err(plot_err(&what))?;
        for (i, (label, pts)) in lines.iter().enumerate() {
            let colour = Palette99::pick(i).to_rgba();
            chart
                .draw_series(LineSeries::new(
                    pts.iter().map(|(x, m)| (*x, m.mean)),
                    colour.stroke_width(2),
                ))
                .map_err(plot_err(&what))?
                .label(label.clone())
                .legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 16, y)], colour.stroke_width(2))
                });
            chart
                .draw_series(pts.iter().map(|(x, m)| {
                    PathElement::new([(*x, m.mean - m.std), (*x, m.mean + m.std)], colour)
                }))
                .map_err(plot_err(&what))?;
            chart
                .draw_series(
                    pts.iter()
                        .map(|(x, m)| Circle::new((*x, m.mean), 3, colour.filled())),
                )
                .map_err(plot_err(&what))?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 12))
            .draw()
            .map_err(plot_err(&what))?;
    }
    root.present().map_err(plot_err(&what))?;
    Ok(())
}
