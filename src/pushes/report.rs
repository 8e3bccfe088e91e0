//! A replay folder's scores and page: every case scored against its real after-contour (with
//! both baselines), the overlays (real before, real after, simulated after, the tool's path)
//! sorted by error, the error histogram, and the table against the baselines.

use std::path::Path;

use anyhow::{Context, Result, anyhow};
use image::RgbImage;
use image::imageops::{self, FilterType};
use plotters::prelude::*;
use serde::{Deserialize, Serialize};

use super::cases::PushCase;
use super::metric::{self, Summary};
use super::run::{IMAGES, REPLAYS, ReplayLine, TIMINGS, TimingLine, file_stem, read_lines};
use super::stats::{Paired, paired, summary};

/// The scores, summaries and comparisons.
pub const SCORES: &str = "scores.json";
/// The page.
pub const REPORT_HTML: &str = "report.html";
/// The error histogram.
pub const HISTOGRAM: &str = "histogram.png";
/// Three overlays side by side: the cases at the 10th, 50th and 90th percentile of the
/// replay's error.
pub const OVERVIEW: &str = "overview.png";

/// One case's errors, px (`None`: nothing to score on that side).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CaseScore {
    /// The case's id.
    pub id: String,
    /// Its user.
    pub user: Option<u32>,
    /// The simulated after-contour's error.
    pub replay_px: Option<f64>,
    /// The identity baseline's.
    pub identity_px: Option<f64>,
    /// The footprint baseline's.
    pub footprint_px: Option<f64>,
    /// Wall-clock seconds of the replay.
    pub seconds: Option<f64>,
    /// Grains in its bed.
    pub grains: Option<usize>,
}

/// The whole folder's numbers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scores {
    /// Case by case, in the file's order.
    pub cases: Vec<CaseScore>,
    /// The replays' errors over the cases with a score.
    pub replay: Option<Summary>,
    /// The identity baseline's over every case with an after-contour.
    pub identity: Option<Summary>,
    /// The footprint baseline's.
    pub footprint: Option<Summary>,
    /// Replay against footprint, on the cases both score.
    pub replay_vs_footprint: Option<Paired>,
    /// Replay against identity.
    pub replay_vs_identity: Option<Paired>,
    /// Median wall-clock seconds a case on one worker.
    pub median_seconds: Option<f64>,
    /// Cases with an after-contour whose replay kept no point to score (counted, not hidden).
    pub unscored: Vec<String>,
}

/// Scores every case of `cases` that has a line in `replays`.
pub fn score(cases: &[PushCase], replays: &[ReplayLine], timings: &[TimingLine]) -> Scores {
    let rows: Vec<CaseScore> = cases
        .iter()
        .map(|c| {
            let r = replays.iter().find(|r| r.id == c.id);
            let t = timings.iter().find(|t| t.id == c.id);
            CaseScore {
                id: c.id.clone(),
                user: c.user,
                replay_px: r
                    .and_then(|r| metric::score(c, &r.after_px))
                    .map(|s| s.error_px),
                identity_px: metric::score_baseline(c, &metric::identity(c)).map(|s| s.error_px),
                footprint_px: metric::score_baseline(c, &metric::footprint(c)).map(|s| s.error_px),
                seconds: t.map(|t| t.seconds),
                grains: t.map(|t| t.grains),
            }
        })
        .collect();
    let col =
        |f: &dyn Fn(&CaseScore) -> Option<f64>| -> Vec<f64> { rows.iter().filter_map(f).collect() };
    let both = |f: &dyn Fn(&CaseScore) -> Option<f64>| -> (Vec<f64>, Vec<f64>) {
        rows.iter()
            .filter_map(|r| Some((r.replay_px?, f(r)?)))
            .unzip()
    };
    let (a, b) = both(&|r| r.footprint_px);
    let (c, d) = both(&|r| r.identity_px);
    let secs = col(&|r| r.seconds);
    Scores {
        replay: summary(&col(&|r| r.replay_px)),
        identity: summary(&col(&|r| r.identity_px)),
        footprint: summary(&col(&|r| r.footprint_px)),
        replay_vs_footprint: paired(&a, &b),
        replay_vs_identity: paired(&c, &d),
        median_seconds: summary(&secs).map(|s| s.median),
        unscored: cases
            .iter()
            .zip(&rows)
            .filter(|(c, r)| {
                c.after_px.is_some()
                    && r.replay_px.is_none()
                    && replays.iter().any(|l| l.id == c.id)
            })
            .map(|(c, _)| c.id.clone())
            .collect(),
        cases: rows,
    }
}

/// Reads a replay folder, scores it, and writes [`SCORES`], the overlays, [`HISTOGRAM`] and
/// [`REPORT_HTML`].
pub fn write_report(cases: &[PushCase], dir: &Path) -> Result<Scores> {
    let replays: Vec<ReplayLine> = read_lines(&dir.join(REPLAYS))?;
    let timings: Vec<TimingLine> = read_lines(&dir.join(TIMINGS))?;
    let scores = score(cases, &replays, &timings);
    std::fs::write(dir.join(SCORES), serde_json::to_string_pretty(&scores)?)
        .with_context(|| format!("writing {}", dir.join(SCORES).display()))?;
    for c in cases {
        let Some(r) = replays.iter().find(|r| r.id == c.id) else {
            continue;
        };
        let stem = file_stem(&c.id);
        let shot = dir.join(IMAGES).join(format!("{stem}.png"));
        let image = if shot.exists() {
            image::open(&shot)
                .with_context(|| format!("reading {}", shot.display()))?
                .to_rgb8()
        } else {
            RgbImage::from_pixel(640, 480, image::Rgb([40, 40, 40]))
        };
        let out = dir.join(IMAGES).join(format!("{stem}.overlay.png"));
        overlay(c, &r.after_px, &image, &out)?;
    }
    histogram(&scores, &dir.join(HISTOGRAM))?;
    overview(&scores, dir)?;
    page(&scores, dir)?;
    Ok(scores)
}

/// Writes [`OVERVIEW`]: the overlays of the cases at the 10th, 50th and 90th percentile of
/// the replay's error, at one height, each captioned with its error and the baselines'. No
/// file when no case is scored.
fn overview(scores: &Scores, dir: &Path) -> Result<()> {
    let mut scored: Vec<&CaseScore> = scores
        .cases
        .iter()
        .filter(|c| c.replay_px.is_some())
        .collect();
    if scored.is_empty() {
        return Ok(());
    }
    scored.sort_by(|a, b| {
        a.replay_px
            .unwrap_or(0.0)
            .total_cmp(&b.replay_px.unwrap_or(0.0))
    });
    let at = |q: f64| scored[((scored.len() - 1) as f64 * q).round() as usize];
    let picks = [("p10", at(0.1)), ("median", at(0.5)), ("p90", at(0.9))];
    const HEIGHT_PX: u32 = 320;
    const CAPTION_PX: u32 = 44;
    const GAP_PX: u32 = 8;
    let mut tiles = Vec::new();
    for (_, c) in &picks {
        let path = dir
            .join(IMAGES)
            .join(format!("{}.overlay.png", file_stem(&c.id)));
        let img = image::open(&path)
            .with_context(|| format!("reading {}", path.display()))?
            .to_rgb8();
        let w = (f64::from(img.width()) * f64::from(HEIGHT_PX) / f64::from(img.height())).round()
            as u32;
        tiles.push(imageops::resize(
            &img,
            w.max(1),
            HEIGHT_PX,
            FilterType::Triangle,
        ));
    }
    let width: u32 =
        tiles.iter().map(RgbImage::width).sum::<u32>() + GAP_PX * (tiles.len() as u32 - 1);
    let mut canvas =
        RgbImage::from_pixel(width, HEIGHT_PX + CAPTION_PX, image::Rgb([255, 255, 255]));
    let mut x = 0;
    let mut origins = Vec::new();
    for t in &tiles {
        imageops::replace(&mut canvas, t, i64::from(x), i64::from(CAPTION_PX));
        origins.push(x);
        x += t.width() + GAP_PX;
    }
    let out = dir.join(OVERVIEW);
    {
        let what = out.display().to_string();
        let err = |e: DrawingAreaErrorKind<_>| anyhow!("drawing {what}: {e}");
        let root = BitMapBackend::with_buffer(&mut canvas, (width, HEIGHT_PX + CAPTION_PX))
            .into_drawing_area();
        let style = ("sans-serif", 15).into_font().color(&BLACK);
        for ((label, c), x0) in picks.iter().zip(&origins) {
            let f = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.1}"));
            let x0 = i32::try_from(*x0).unwrap_or(i32::MAX);
            root.draw(&Text::new(
                format!("{label}: simulated {} px", f(c.replay_px)),
                (x0 + 4, 4),
                style.clone(),
            ))
            .map_err(err)?;
            root.draw(&Text::new(
                format!(
                    "identity {} px, footprint {} px",
                    f(c.identity_px),
                    f(c.footprint_px)
                ),
                (x0 + 4, 22),
                style.clone(),
            ))
            .map_err(err)?;
        }
        root.present().map_err(err)?;
    }
    canvas
        .save(&out)
        .with_context(|| format!("writing {}", out.display()))?;
    Ok(())
}

/// Real before (cyan), real after (green), simulated after (red) and the tool's path (yellow,
/// start to end) on the last camera image, cropped round the case and doubled.
pub fn overlay(case: &PushCase, sim_px: &[[f64; 2]], image: &RgbImage, out: &Path) -> Result<()> {
    let mut pts: Vec<[f64; 2]> = case.before_px.clone();
    pts.extend(case.after_px.iter().flatten());
    pts.push(case.start_px);
    pts.push(case.end_px);
    let (w, h) = image.dimensions();
    let lo = |i: usize| pts.iter().map(|p| p[i]).fold(f64::INFINITY, f64::min);
    let hi = |i: usize| pts.iter().map(|p| p[i]).fold(f64::NEG_INFINITY, f64::max);
    let u0 = (lo(0) - 40.0).clamp(0.0, f64::from(w - 1)) as u32;
    let v0 = (lo(1) - 40.0).clamp(0.0, f64::from(h - 1)) as u32;
    let u1 = (hi(0) + 40.0).clamp(f64::from(u0 + 1), f64::from(w)) as u32;
    let v1 = (hi(1) + 40.0).clamp(f64::from(v0 + 1), f64::from(h)) as u32;
    let scale = 2u32;
    let crop = imageops::crop_imm(image, u0, v0, u1 - u0, v1 - v0).to_image();
    let (cw, ch) = ((u1 - u0) * scale, (v1 - v0) * scale);
    let mut canvas = imageops::resize(&crop, cw, ch, FilterType::Triangle);
    {
        let what = out.display().to_string();
        let err = |e: DrawingAreaErrorKind<_>| anyhow!("drawing {what}: {e}");
        let root = BitMapBackend::with_buffer(&mut canvas, (cw, ch)).into_drawing_area();
        let at = |p: &[f64; 2]| {
            (
                ((p[0] - f64::from(u0)) * f64::from(scale)) as i32,
                ((p[1] - f64::from(v0)) * f64::from(scale)) as i32,
            )
        };
        let line = |pts: &[[f64; 2]], colour: RGBColor, width: u32| -> Result<()> {
            // Broken where the metric breaks a polyline.
            let mut piece: Vec<(i32, i32)> = Vec::new();
            for (i, p) in pts.iter().enumerate() {
                if i > 0 {
                    let q = pts[i - 1];
                    if (p[0] - q[0]).hypot(p[1] - q[1]) > metric::BREAK_PX {
                        root.draw(&PathElement::new(
                            std::mem::take(&mut piece),
                            colour.stroke_width(width),
                        ))
                        .map_err(err)?;
                    }
                }
                piece.push(at(p));
            }
            root.draw(&PathElement::new(piece, colour.stroke_width(width)))
                .map_err(err)?;
            Ok(())
        };
        let path: Vec<[f64; 2]> = std::iter::once(case.start_px)
            .chain(case.tool_path_px.iter().copied())
            .chain(std::iter::once(case.end_px))
            .collect();
        line(&path, RGBColor(255, 220, 0), 2)?;
        line(&case.before_px, RGBColor(0, 200, 255), 3)?;
        if let Some(after) = &case.after_px {
            line(after, RGBColor(0, 220, 0), 3)?;
        }
        line(sim_px, RGBColor(255, 30, 30), 3)?;
        root.draw(&Circle::new(
            at(&case.end_px),
            5,
            RGBColor(255, 220, 0).filled(),
        ))
        .map_err(err)?;
        root.present().map_err(err)?;
    }
    canvas
        .save(out)
        .with_context(|| format!("writing {}", out.display()))
}

/// Histogram of the three methods' errors, 2 px bins.
fn histogram(scores: &Scores, path: &Path) -> Result<()> {
    let what = path.display().to_string();
    let err = |e: DrawingAreaErrorKind<_>| anyhow!("drawing {what}: {e}");
    let series: [(&str, RGBColor, Vec<f64>); 3] = [
        (
            "replay",
            RGBColor(220, 30, 30),
            scores.cases.iter().filter_map(|c| c.replay_px).collect(),
        ),
        (
            "footprint",
            RGBColor(30, 90, 220),
            scores.cases.iter().filter_map(|c| c.footprint_px).collect(),
        ),
        (
            "identity",
            RGBColor(120, 120, 120),
            scores.cases.iter().filter_map(|c| c.identity_px).collect(),
        ),
    ];
    let bin = 2.0;
    let top = series
        .iter()
        .flat_map(|s| s.2.iter().copied())
        .fold(10.0f64, f64::max)
        .min(200.0);
    let bins = (top / bin).ceil() as usize + 1;
    let counts: Vec<Vec<u32>> = series
        .iter()
        .map(|s| {
            let mut c = vec![0u32; bins];
            for v in &s.2 {
                c[((v / bin) as usize).min(bins - 1)] += 1;
            }
            c
        })
        .collect();
    let max_count = counts.iter().flatten().copied().max().unwrap_or(1).max(1);
    let root = BitMapBackend::new(path, (720, 380)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption("error per case (px), 2 px bins", ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(44)
        .build_cartesian_2d(0.0..(bins as f64 * bin), 0u32..(max_count + 1))
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("error (px)")
        .y_desc("cases")
        .draw()
        .map_err(err)?;
    for (k, ((name, colour, _), c)) in series.iter().zip(&counts).enumerate() {
        // Side by side within each bin.
        let w = bin / 3.0;
        chart
            .draw_series(c.iter().enumerate().filter(|(_, n)| **n > 0).map(|(i, n)| {
                let x0 = i as f64 * bin + k as f64 * w;
                Rectangle::new([(x0, 0), (x0 + w, *n)], colour.filled())
            }))
            .map_err(err)?
            .label(*name)
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], colour.filled()));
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

const TEMPLATE: &str = include_str!("report.html");

fn page(scores: &Scores, dir: &Path) -> Result<()> {
    let mut rows: Vec<&CaseScore> = scores.cases.iter().collect();
    // Worst first; unscored cases last.
    rows.sort_by(|a, b| {
        b.replay_px
            .unwrap_or(f64::NEG_INFINITY)
            .total_cmp(&a.replay_px.unwrap_or(f64::NEG_INFINITY))
    });
    let cases: Vec<serde_json::Value> = rows
        .iter()
        .map(|c| {
            serde_json::json!({
                "id": c.id,
                "user": c.user,
                "replay": c.replay_px.map(|v| format!("{v:.1}")),
                "identity": c.identity_px.map(|v| format!("{v:.1}")),
                "footprint": c.footprint_px.map(|v| format!("{v:.1}")),
                "overlay": format!("{IMAGES}/{}.overlay.png", file_stem(&c.id)),
            })
        })
        .collect();
    let fmt = |s: &Option<Summary>| {
        s.map(|s| {
            serde_json::json!({"n": s.n, "mean": format!("{:.1}", s.mean),
                "median": format!("{:.1}", s.median), "p90": format!("{:.1}", s.p90)})
        })
    };
    let fmt_pair = |p: &Option<Paired>| {
        p.map(|p| {
            serde_json::json!({"n": p.n, "better": p.better,
                "mean": format!("{:+.1}", p.mean_difference_px),
                "lo": format!("{:+.1}", p.interval_px[0]), "hi": format!("{:+.1}", p.interval_px[1])})
        })
    };
    let mut env = crate::report::templates()?;
    env.add_template("pushes.html", TEMPLATE)
        .context("the replay page's template")?;
    let html = env
        .get_template("pushes.html")
        .context("the replay page's template")?
        .render(minijinja::value::Serde(serde_json::json!({
            "dir": dir.display().to_string(),
            "replay": fmt(&scores.replay),
            "identity": fmt(&scores.identity),
            "footprint": fmt(&scores.footprint),
            "vs_footprint": fmt_pair(&scores.replay_vs_footprint),
            "vs_identity": fmt_pair(&scores.replay_vs_identity),
            "median_seconds": scores.median_seconds.map(|s| format!("{s:.2}")),
            "unscored": scores.unscored,
            "histogram": HISTOGRAM,
            "cases": cases,
        })))
        .context("rendering the replay page")?;
    let path = dir.join(REPORT_HTML);
    std::fs::write(&path, html).with_context(|| format!("writing {}", path.display()))
}
