//! The report's curves, drawn to PNG with plotters: `e_k` against `k` (solid up to where the
//! protocol's rule fired, dashed after, as the paper draws runs that went on), and the
//! ground truth (sand-mask IoU and heightmap RMS error against `k`).

use std::path::Path;

use anyhow::{Result, anyhow};
use plotters::prelude::*;

use super::data::RunReportData;

/// Chart size, px.
const SIZE_PX: (u32, u32) = (720, 400);

/// Turns a plotters error into one naming the file being drawn.
pub(crate) fn plot_err<E: std::fmt::Display>(what: &str) -> impl FnOnce(E) -> anyhow::Error + '_ {
    move |e| anyhow!("drawing {what}: {e}")
}

/// `[lo, hi]` padded by 5 % (and widened when flat), for an axis over `values`.
pub fn padded_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let span = (hi - lo).max(0.01);
    (lo - 0.05 * span, hi + 0.05 * span)
}

/// `e_k` against `k`.
pub fn error_chart(data: &RunReportData, path: &Path) -> Result<()> {
    let what = path.display().to_string();
    let root = BitMapBackend::new(path, SIZE_PX).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err(&what))?;
    let kmax = data.k.last().copied().unwrap_or(1).max(2);
    let (lo, hi) = padded_range(data.error.iter().copied());
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!(
                "e_k, {} ({}, seed {})",
                data.scene, data.strategy, data.seed
            ),
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(1u32..kmax, lo..hi)
        .map_err(plot_err(&what))?;
    chart
        .configure_mesh()
        .x_desc("k")
        .y_desc("e_k = 1 - NMI(I_k, I*)")
        .draw()
        .map_err(plot_err(&what))?;
    let points: Vec<(u32, f64)> = data
        .k
        .iter()
        .copied()
        .zip(data.error.iter().copied())
        .collect();
    let solid: Vec<(u32, f64)> = points
        .iter()
        .copied()
        .filter(|(k, _)| *k <= data.solid_until_k)
        .collect();
    let dashed: Vec<(u32, f64)> = points
        .iter()
        .copied()
        .filter(|(k, _)| *k >= data.solid_until_k)
        .collect();
    chart
        .draw_series(LineSeries::new(solid, BLUE.stroke_width(2)))
        .map_err(plot_err(&what))?
        .label(format!(
            "e_k ({} rule)",
            if data.termination_rule.is_empty() {
                "protocol"
            } else {
                &data.termination_rule
            }
        ))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE.stroke_width(2)));
    if dashed.len() > 1 {
        chart
            .draw_series(DashedLineSeries::new(dashed, 6, 4, BLUE.stroke_width(2)))
            .map_err(plot_err(&what))?
            .label("after the rule fired (went on)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE.mix(0.5)));
    }
    chart
        .draw_series(points.iter().map(|&p| Circle::new(p, 3, BLUE.filled())))
        .map_err(plot_err(&what))?;
    // Where the strict / relaxed / target rules fired (whether or not they stopped the run).
    let fired: Vec<(u32, f64)> = data
        .rules_fired
        .iter()
        .filter_map(|(_, k)| Some((*k, *data.error.get((*k as usize).checked_sub(1)?)?)))
        .collect();
    if !fired.is_empty() {
        chart
            .draw_series(fired.iter().map(|&p| Cross::new(p, 6, RED.stroke_width(2))))
            .map_err(plot_err(&what))?
            .label("a termination rule fired")
            .legend(|(x, y)| Cross::new((x + 10, y), 5, RED.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(plot_err(&what))?;
    root.present().map_err(plot_err(&what))?;
    Ok(())
}

/// The ground truth against `k`: IoU (top), heightmap RMS error (middle) and the same at the
/// shape scale (bottom).
pub fn truth_chart(data: &RunReportData, path: &Path) -> Result<()> {
    let what = path.display().to_string();
    let panel_h = SIZE_PX.1 - 40;
    let root = BitMapBackend::new(path, (SIZE_PX.0, 3 * panel_h)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err(&what))?;
    let (top, rest) = root.split_vertically(panel_h);
    let (middle, bottom) = rest.split_vertically(panel_h);
    let kmax = (data.iou.len().max(data.height_rms_mm.len()) as u32).max(2);
    let panels: [(&DrawingArea<_, _>, &[f64], &str, RGBColor); 3] = [
        (
            &top,
            &data.iou,
            "sand-mask IoU with the desired state",
            RGBColor(0, 150, 0),
        ),
        (
            &middle,
            &data.height_rms_mm,
            "heightmap RMS error to the desired state (2 mm cells), mm",
            RED,
        ),
        (
            &bottom,
            &data.shape_rms_mm,
            "the same at the shape scale (10 mm box means), mm",
            RGBColor(150, 0, 150),
        ),
    ];
    for (area, values, label, colour) in panels {
        if values.is_empty() {
            // An older run's truth.json without this series.
            area.draw(&Text::new(
                format!("{label}: not recorded by this run"),
                (60, 40),
                ("sans-serif", 18).into_font(),
            ))
            .map_err(plot_err(&what))?;
            continue;
        }
        let (lo, hi) = padded_range(values.iter().copied());
        let mut chart = ChartBuilder::on(area)
            .caption(label, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(32)
            .y_label_area_size(56)
            .build_cartesian_2d(1u32..kmax, lo..hi)
            .map_err(plot_err(&what))?;
        chart
            .configure_mesh()
            .x_desc("k")
            .draw()
            .map_err(plot_err(&what))?;
        let points: Vec<(u32, f64)> = (1u32..).zip(values.iter().copied()).collect();
        chart
            .draw_series(LineSeries::new(points.clone(), colour.stroke_width(2)))
            .map_err(plot_err(&what))?;
        chart
            .draw_series(points.iter().map(|&p| Circle::new(p, 3, colour.filled())))
            .map_err(plot_err(&what))?;
    }
    root.present().map_err(plot_err(&what))?;
    Ok(())
}
