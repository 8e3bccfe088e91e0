//! Calibration of the replay on real pushes: one grid axis at a time around the base
//! settings, every point replayed on every case, read by leave-one-user-out
//! cross-validation (each user's cases scored by the point chosen on the other users').

use std::path::Path;

use anyhow::{Context, Result, anyhow, bail};
use plotters::prelude::*;
use serde::{Deserialize, Serialize};

use super::cases::PushCase;
use super::replay::ReplaySettings;
use super::report::Scores;
use super::stats::{Fold, Paired, Summary, leave_one_user_out, paired, summary};

/// The settings a grid axis can move.
pub const AXES: [&str; 11] = [
    "friction",
    "bond_number",
    "cohesion_gap_ratio",
    "bed_height_m",
    "push_height_m",
    "face_offset_px",
    "speed_m_per_s",
    "bed_margin_px",
    "consolidation_s",
    "settle_s",
    "seed",
];

/// One axis: a setting and its values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridAxis {
    /// One of [`AXES`].
    pub name: String,
    /// Its values.
    pub values: Vec<f64>,
}

impl GridAxis {
    /// `name=v1,v2,...`.
    pub fn parse(text: &str) -> Result<GridAxis> {
        let (name, values) = text
            .split_once('=')
            .ok_or_else(|| anyhow!("expected name=v1,v2,..."))?;
        let name = name.trim();
        if !AXES.contains(&name) {
            bail!(
                "unknown setting `{name}` (the axes are {})",
                AXES.join(", ")
            );
        }
        let values = values
            .split(',')
            .map(|v| {
                v.trim()
                    .parse::<f64>()
                    .with_context(|| format!("`{v}` is not a number"))
            })
            .collect::<Result<Vec<_>>>()?;
        if values.is_empty() {
            bail!("no values");
        }
        Ok(GridAxis {
            name: name.to_string(),
            values,
        })
    }
}

/// Sets one axis's setting.
fn set(settings: &mut ReplaySettings, name: &str, v: f64) -> Result<()> {
    if name == "seed" {
        // Other packings and camera noise: the spread a calibration's differences must exceed.
        if !(v.is_finite() && v >= 0.0 && v.fract() == 0.0 && v <= 2f64.powi(53)) {
            bail!("seed = {v}: must be a whole number >= 0");
        }
        settings.seed = v as u64;
        return Ok(());
    }
    let slot = match name {
        "friction" => &mut settings.material.friction,
        "bond_number" => &mut settings.material.bond_number,
        "cohesion_gap_ratio" => &mut settings.material.cohesion_gap_ratio,
        "bed_height_m" => &mut settings.bed_height_m,
        "push_height_m" => &mut settings.push_height_m,
        "face_offset_px" => &mut settings.face_offset_px,
        "speed_m_per_s" => &mut settings.speed_m_per_s,
        "bed_margin_px" => &mut settings.bed_margin_px,
        "consolidation_s" => &mut settings.consolidation_s,
        "settle_s" => &mut settings.settle_s,
        _ => bail!("unknown setting `{name}`"),
    };
    *slot = v;
    Ok(())
}

/// Reads one axis's setting.
fn get(settings: &ReplaySettings, name: &str) -> Result<f64> {
    Ok(match name {
        "friction" => settings.material.friction,
        "bond_number" => settings.material.bond_number,
        "cohesion_gap_ratio" => settings.material.cohesion_gap_ratio,
        "bed_height_m" => settings.bed_height_m,
        "push_height_m" => settings.push_height_m,
        "face_offset_px" => settings.face_offset_px,
        "speed_m_per_s" => settings.speed_m_per_s,
        "bed_margin_px" => settings.bed_margin_px,
        "consolidation_s" => settings.consolidation_s,
        "settle_s" => settings.settle_s,
        "seed" => settings.seed as f64,
        _ => bail!("unknown setting `{name}`"),
    })
}

/// One grid point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridPoint {
    /// `default` or `name=value`.
    pub label: String,
    /// Its folder under the calibration's.
    pub folder: String,
    /// Its axis and value (`None` for the base point).
    pub axis: Option<(String, f64)>,
    /// Its settings.
    pub settings: ReplaySettings,
}

/// The base point, then each axis's values (a value equal to the base's is the base point).
pub fn grid_points(base: &ReplaySettings, axes: &[GridAxis]) -> Result<Vec<GridPoint>> {
    let mut points = vec![GridPoint {
        label: "default".into(),
        folder: "default".into(),
        axis: None,
        settings: base.clone(),
    }];
    for axis in axes {
        for &v in &axis.values {
            let mut s = base.clone();
            set(&mut s, &axis.name, v)?;
            s.validate()
                .with_context(|| format!("grid {}={v}", axis.name))?;
            if points.iter().any(|p| p.settings == s) {
                continue;
            }
            points.push(GridPoint {
                label: format!("{}={v}", axis.name),
                folder: format!("{}={v}", axis.name),
                axis: Some((axis.name.clone(), v)),
                settings: s,
            });
        }
    }
    Ok(points)
}

/// What a calibration found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// Every grid point, with its mean error over all cases.
    pub points: Vec<(String, Option<Summary>)>,
    /// The folds: the point chosen without each user, its error on that user.
    pub folds: Vec<(Fold, String)>,
    /// The held-out errors over every case (each case scored by the point chosen without its
    /// user).
    pub held_out: Option<Summary>,
    /// Held-out replay against the footprint baseline, paired.
    pub held_out_vs_footprint: Option<Paired>,
    /// The point with the lowest mean error over all users (what would be adopted).
    pub chosen_on_all: Option<String>,
    /// The base settings' mean error over the seeds measured (the base point and any `seed`
    /// axis): a difference between points smaller than this spread is noise.
    pub seed_spread: Option<SeedSpread>,
}

/// The mean error of the base settings over several seeds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SeedSpread {
    /// Seeds measured.
    pub seeds: usize,
    /// The mean of their mean errors, px.
    pub mean_px: f64,
    /// The lowest, px.
    pub min_px: f64,
    /// The highest, px.
    pub max_px: f64,
}

/// Reads the grid by leave-one-user-out cross-validation and writes `calibration.json` and
/// a chart per axis.
pub fn write_calibration(
    cases: &[PushCase],
    points: &[GridPoint],
    results: &[Scores],
    dir: &Path,
) -> Result<Calibration> {
    let users: Vec<u32> = cases
        .iter()
        .map(|c| {
            c.user
                .ok_or_else(|| anyhow!("case {}: no `user`: cross-validation needs it", c.id))
        })
        .collect::<Result<_>>()?;
    // Seed points measure the packing's and the noise's spread; they are not a setting to
    // choose (choosing the luckiest seed would fit the noise).
    let is_seed = |p: &GridPoint| p.axis.as_ref().is_some_and(|a| a.0 == "seed");
    let choosable: Vec<usize> = (0..points.len())
        .filter(|&g| !is_seed(&points[g]))
        .collect();
    let errors: Vec<Vec<Option<f64>>> = choosable
        .iter()
        .map(|&g| results[g].cases.iter().map(|c| c.replay_px).collect())
        .collect();
    let (mut folds, held) = leave_one_user_out(&errors, &users);
    for f in &mut folds {
        f.chosen = choosable[f.chosen];
    }
    let seed_means: Vec<f64> = points
        .iter()
        .zip(results)
        .filter(|(p, _)| p.axis.is_none() || is_seed(p))
        .filter_map(|(_, s)| s.replay.map(|r| r.mean))
        .collect();
    let held_values: Vec<f64> = held.iter().flatten().copied().collect();
    let footprint: Vec<f64> = results
        .first()
        .map(|s| s.cases.iter().map(|c| c.footprint_px).collect::<Vec<_>>())
        .unwrap_or_default()
        .iter()
        .zip(&held)
        .filter_map(|(f, h)| Some((*f)?).filter(|_| h.is_some()))
        .collect();
    let chosen_on_all = results
        .iter()
        .zip(points)
        .filter(|(_, p)| !is_seed(p))
        .filter_map(|(s, p)| s.replay.map(|r| (r.mean, p.label.clone())))
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, l)| l);
    let out = Calibration {
        points: points
            .iter()
            .zip(results)
            .map(|(p, s)| (p.label.clone(), s.replay))
            .collect(),
        folds: folds
            .iter()
            .map(|f| (f.clone(), points[f.chosen].label.clone()))
            .collect(),
        held_out: summary(&held_values),
        held_out_vs_footprint: paired(&held_values, &footprint),
        chosen_on_all,
        seed_spread: summary(&seed_means).map(|m| SeedSpread {
            seeds: seed_means.len(),
            mean_px: m.mean,
            min_px: seed_means.iter().copied().fold(f64::INFINITY, f64::min),
            max_px: seed_means.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        }),
    };
    let path = dir.join("calibration.json");
    sandservo_controller::shaping::write_atomic(
        &path,
        serde_json::to_string_pretty(&out)?.as_bytes(),
    )
    .with_context(|| format!("writing {}", path.display()))?;
    let mut names: Vec<&str> = points
        .iter()
        .filter_map(|p| p.axis.as_ref().map(|a| a.0.as_str()))
        .collect();
    names.dedup();
    for name in names {
        chart(&users, points, results, name, dir)?;
    }
    Ok(out)
}

/// Mean error against one axis's values (the base point at its base value), over all cases
/// and per user.
fn chart(
    users: &[u32],
    points: &[GridPoint],
    results: &[Scores],
    name: &str,
    dir: &Path,
) -> Result<()> {
    let base_value = get(&points[0].settings, name)?;
    let mut along: Vec<(f64, &Scores)> = points
        .iter()
        .zip(results)
        .filter_map(|(p, s)| match &p.axis {
            Some((n, v)) if n == name => Some((*v, s)),
            None => Some((base_value, s)),
            _ => None,
        })
        .collect();
    along.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mean_of = |s: &Scores, keep: &dyn Fn(usize) -> bool| {
        let v: Vec<f64> = s
            .cases
            .iter()
            .enumerate()
            .filter(|(i, _)| keep(*i))
            .filter_map(|(_, c)| c.replay_px)
            .collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    };
    let mut distinct: Vec<u32> = users.to_vec();
    distinct.sort_unstable();
    distinct.dedup();
    let mut lines: Vec<(String, Vec<(f64, f64)>)> = vec![(
        "all users".into(),
        along
            .iter()
            .filter_map(|(v, s)| mean_of(s, &|_| true).map(|m| (*v, m)))
            .collect(),
    )];
    for u in &distinct {
        lines.push((
            format!("user {u}"),
            along
                .iter()
                .filter_map(|(v, s)| mean_of(s, &|i| users[i] == *u).map(|m| (*v, m)))
                .collect(),
        ));
    }
    let path = dir.join(format!("calibration_{name}.png"));
    // Listed in the folder's manifest before plotters draws it.
    sandservo_controller::shaping::claim(&path)?;
    let what = path.display().to_string();
    let err = |e: DrawingAreaErrorKind<_>| anyhow!("drawing {what}: {e}");
    let xs = along.iter().map(|a| a.0);
    let (x0, x1) = crate::report::charts::padded_range(xs);
    let (y0, y1) =
        crate::report::charts::padded_range(lines.iter().flat_map(|l| l.1.iter().map(|p| p.1)));
    let root = BitMapBackend::new(&path, (640, 380)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("replay error against {name}"), ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(50)
        .build_cartesian_2d(x0..x1, y0.min(0.0)..y1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(name)
        .y_desc("mean error (px)")
        .draw()
        .map_err(err)?;
    for (i, (label, pts)) in lines.iter().enumerate() {
        let colour = Palette99::pick(i).to_rgba();
        let width = if i == 0 { 3 } else { 1 };
        chart
            .draw_series(LineSeries::new(pts.clone(), colour.stroke_width(width)))
            .map_err(err)?
            .label(label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 14, y)], colour));
        chart
            .draw_series(pts.iter().map(|p| Circle::new(*p, 3, colour.filled())))
            .map_err(err)?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}
