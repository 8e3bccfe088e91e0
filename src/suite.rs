//! The paper's experiments as one suite (`sandservo suite paper`): the pushing experiments
//! (the C, the E and the Σ, each with the maximum, average and learned strategies) run over
//! seeds in parallel as a [`PolicyBench`], then a suite report: the paper's pushing figure
//! (`e_k` per shape and strategy, mean over seeds), the aggregate `e_k` per strategy, the
//! final-errors table, and each of the paper's pushing findings next to what the testbed
//! measured, with a verdict computed from the numbers.
//!
//! The tapping and push+tap experiments are not in the suite yet (their scenes are not built):
//! the report says so next to those findings instead of judging them.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result};
use plotters::prelude::*;
use sandservo_controller::shaping::write_atomic;
use sandservo_scenes::{PushStrategy, Scene};
use serde::{Deserialize, Serialize};

use crate::policy_bench::{MeanStd, PolicyBench, TableRow};
use crate::report::charts::plot_err;
use crate::report::{self, serde_name};

const TEMPLATE: &str = include_str!("report/suite_report.html");

/// The suite's pushing scenes: the paper's letters (issue 11's candidates).
pub fn paper_push_scenes() -> Result<Vec<Scene>> {
    ["push_c_letter", "push_e_letter", "push_sigma_letter"]
        .iter()
        .map(|n| Scene::letter_candidate(n).with_context(|| format!("letter scene {n}")))
        .collect()
}

/// The paper's three push strategies, in the paper's order.
pub const PAPER_STRATEGIES: [PushStrategy; 3] = [
    PushStrategy::Max,
    PushStrategy::Average,
    PushStrategy::Learned,
];

/// `e_k` of every run of one scene and strategy, and their mean per `k`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Curve {
    /// Scene name.
    pub scene: String,
    /// Push strategy.
    pub strategy: String,
    /// Each run's `e_1..e_K` (as logged), by seed.
    pub runs: Vec<Vec<f64>>,
    /// Mean and std over the runs at each `k` (runs that ended earlier do not count there).
    pub mean: Vec<MeanStd>,
}

/// One of the paper's findings next to the testbed's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Finding {
    /// What the paper found.
    pub paper: String,
    /// What the testbed measured.
    pub testbed: String,
    /// Whether they agree (`None`: not measured here).
    pub agrees: Option<bool>,
}

/// Everything the suite report shows (`suite_data.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SuiteData {
    /// Seeds run.
    pub seeds: Vec<u64>,
    /// One curve per scene and strategy.
    pub curves: Vec<Curve>,
    /// Per strategy, mean ± std of `e_k` over every scene and seed.
    pub aggregate: Vec<(String, Vec<MeanStd>)>,
    /// The benchmark table (final errors, iterations, IoU, times).
    pub table: Vec<TableRow>,
    /// The paper's findings, compared.
    pub findings: Vec<Finding>,
}

fn mean_per_k(runs: &[Vec<f64>]) -> Vec<MeanStd> {
    let len = runs.iter().map(Vec::len).max().unwrap_or(0);
    (0..len)
        .filter_map(|k| MeanStd::of(runs.iter().filter_map(|r| r.get(k).copied())))
        .collect()
}

/// Reads every cell's `e_k` back from its folder and builds the curves, in the bench's order.
pub fn curves(bench: &PolicyBench) -> Result<Vec<Curve>> {
    let mut by: BTreeMap<(usize, usize), Curve> = BTreeMap::new();
    for cell in bench.cells() {
        let dir = bench.cell_dir(&cell);
        let (summary, _) = report::read_run(&dir)?;
        let si = bench
            .strategies
            .iter()
            .position(|s| *s == cell.strategy)
            .unwrap_or(usize::MAX);
        let c = by.entry((cell.scene, si)).or_insert_with(|| Curve {
            scene: bench.scenes[cell.scene].name.clone(),
            strategy: serde_name(&cell.strategy),
            runs: Vec::new(),
            mean: Vec::new(),
        });
        c.runs.push(summary.errors);
    }
    let mut out: Vec<Curve> = by.into_values().collect();
    for c in &mut out {
        c.mean = mean_per_k(&c.runs);
    }
    Ok(out)
}

fn final_mean(c: &Curve) -> Option<f64> {
    c.mean.last().map(|m| m.mean)
}

/// The mean drop of `e_k` over the first three pushes (`e_1 - e_4`, or to the last `k` of a
/// shorter run): the initial slope the paper compares.
fn initial_drop(c: &Curve) -> Option<f64> {
    let first = c.mean.first()?.mean;
    let at = c.mean.get(3).or_else(|| c.mean.last())?.mean;
    Some(first - at)
}

/// Per scene (in the curves' order), each strategy's value of `metric`, for the scenes where
/// at least two strategies have one.
type ByScene<'a> = Vec<(&'a str, Vec<(&'static str, f64)>)>;

fn by_scene<'a>(curves: &'a [Curve], metric: impl Fn(&Curve) -> Option<f64>) -> ByScene<'a> {
    let mut scenes: Vec<&str> = Vec::new();
    for c in curves {
        if !scenes.contains(&c.scene.as_str()) {
            scenes.push(&c.scene);
        }
    }
    scenes
        .into_iter()
        .filter_map(|s| {
            let values: Vec<(&'static str, f64)> = ["max", "average", "learned"]
                .iter()
                .filter_map(|st| {
                    let c = curves.iter().find(|c| c.scene == s && c.strategy == *st)?;
                    Some((*st, metric(c)?))
                })
                .collect();
            (values.len() >= 2).then_some((s, values))
        })
        .collect()
}

/// Whether `strategy`'s value is the extreme (`lowest` or highest) on every scene (`None`
/// when nothing was compared).
fn extreme_everywhere(rows: &ByScene<'_>, strategy: &str, lowest: bool) -> Option<bool> {
    (!rows.is_empty()).then(|| {
        rows.iter().all(|(_, values)| {
            let mine = values.iter().find(|v| v.0 == strategy).map(|v| v.1);
            mine.is_some_and(|m| {
                values
                    .iter()
                    .all(|v| if lowest { m <= v.1 } else { m >= v.1 })
            })
        })
    })
}

fn describe(rows: &ByScene<'_>, signed: bool) -> String {
    rows.iter()
        .map(|(s, values)| {
            let v: Vec<String> = values
                .iter()
                .map(|(st, v)| {
                    if signed {
                        format!("{st} {v:+.3}")
                    } else {
                        format!("{st} {v:.3}")
                    }
                })
                .collect();
            format!("{s}: {}", v.join(", "))
        })
        .collect::<Vec<_>>()
        .join("; ")
}

/// The paper's pushing findings (Sect. 8.1 and the last figure) against the curves.
pub fn findings(curves: &[Curve]) -> Vec<Finding> {
    let finals = by_scene(curves, final_mean);
    let drops = by_scene(curves, initial_drop);
    let finals_text = describe(&finals, false);
    let mut out = vec![
        Finding {
            paper: "The maximum strategy ends lowest (final e: E 0.42, Σ 0.27).".into(),
            testbed: format!("final e_k, mean over seeds: {finals_text}"),
            agrees: extreme_everywhere(&finals, "max", true),
        },
        Finding {
            paper: "The learned strategy has the steepest initial slope.".into(),
            testbed: format!(
                "drop of e over the first three pushes (e_1 - e_4; to the last e of a shorter \
                 run), mean over seeds: {}",
                describe(&drops, true)
            ),
            agrees: extreme_everywhere(&drops, "learned", false),
        },
        Finding {
            paper: "The average strategy is the worst.".into(),
            testbed: format!("final e_k, mean over seeds: {finals_text}"),
            agrees: extreme_everywhere(&finals, "average", false),
        },
    ];
    for paper in [
        "Tapping alone does not lower e_k.",
        "Push + tap lowers e_k by more than 0.2.",
        "The relaxed rule stops PT1 at k = 15 (e = 0.29) and PT2 at k = 8 (e = 0.34), where the \
         strict rule would have stopped at k = 7 and k = 3.",
    ] {
        out.push(Finding {
            paper: paper.into(),
            testbed: "not run: the tapping and push+tap scenes are not built yet (issue 14)".into(),
            agrees: None,
        });
    }
    out
}

const COLOURS: [RGBColor; 3] = [
    RGBColor(200, 30, 30),
    RGBColor(30, 90, 200),
    RGBColor(20, 150, 40),
];

fn colour(strategy: &str) -> RGBColor {
    match strategy {
        "max" => COLOURS[0],
        "average" => COLOURS[1],
        _ => COLOURS[2],
    }
}

/// One panel per scene: mean `e_k` per strategy against `k`.
fn push_figure(curves: &[Curve], path: &Path) -> Result<()> {
    let what = path.display().to_string();
    let mut scenes: Vec<&str> = Vec::new();
    for c in curves {
        if !scenes.contains(&c.scene.as_str()) {
            scenes.push(&c.scene);
        }
    }
    let n = scenes.len().max(1) as u32;
    let root = BitMapBackend::new(path, (420 * n, 380)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err(&what))?;
    let panels = root.split_evenly((1, n as usize));
    let all = curves.iter().flat_map(|c| c.mean.iter().map(|m| m.mean));
    let (lo, hi) = all.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    let (lo, hi) = if lo.is_finite() {
        let pad = ((hi - lo) * 0.08).max(0.005);
        (lo - pad, hi + pad)
    } else {
        (0.0, 1.0)
    };
    for (panel, scene) in panels.iter().zip(&scenes) {
        let kmax = curves
            .iter()
            .filter(|c| c.scene == *scene)
            .map(|c| c.mean.len() as u32)
            .max()
            .unwrap_or(2)
            .max(2);
        let mut chart = ChartBuilder::on(panel)
            .caption(*scene, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(50)
            .build_cartesian_2d(1u32..kmax, lo..hi)
            .map_err(plot_err(&what))?;
        chart
            .configure_mesh()
            .x_desc("k")
            .y_desc("e_k")
            .draw()
            .map_err(plot_err(&what))?;
        for c in curves.iter().filter(|c| c.scene == *scene) {
            let col = colour(&c.strategy);
            let pts: Vec<(u32, f64)> = (1u32..).zip(c.mean.iter().map(|m| m.mean)).collect();
            chart
                .draw_series(LineSeries::new(pts, col.stroke_width(2)))
                .map_err(plot_err(&what))?
                .label(c.strategy.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(plot_err(&what))?;
    }
    root.present().map_err(plot_err(&what))?;
    Ok(())
}

/// Per strategy, the mean `e_k` over scenes and seeds with a ±1 std band (dashed).
fn aggregate_figure(aggregate: &[(String, Vec<MeanStd>)], path: &Path) -> Result<()> {
    let what = path.display().to_string();
    let root = BitMapBackend::new(path, (720, 400)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err(&what))?;
    let kmax = aggregate
        .iter()
        .map(|a| a.1.len() as u32)
        .max()
        .unwrap_or(2)
        .max(2);
    let vals = aggregate
        .iter()
        .flat_map(|a| a.1.iter().flat_map(|m| [m.mean - m.std, m.mean + m.std]));
    let (lo, hi) = vals.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    let (lo, hi) = if lo.is_finite() {
        (lo - 0.005, hi + 0.005)
    } else {
        (0.0, 1.0)
    };
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "e_k over every pushing setup and seed (mean ± std)",
            ("sans-serif", 18),
        )
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(50)
        .build_cartesian_2d(1u32..kmax, lo..hi)
        .map_err(plot_err(&what))?;
    chart
        .configure_mesh()
        .x_desc("k")
        .y_desc("e_k")
        .draw()
        .map_err(plot_err(&what))?;
    for (strategy, ms) in aggregate {
        let col = colour(strategy);
        let mean: Vec<(u32, f64)> = (1u32..).zip(ms.iter().map(|m| m.mean)).collect();
        chart
            .draw_series(LineSeries::new(mean, col.stroke_width(2)))
            .map_err(plot_err(&what))?
            .label(strategy.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
        for sign in [-1.0, 1.0] {
            let band: Vec<(u32, f64)> = (1u32..)
                .zip(ms.iter().map(|m| m.mean + sign * m.std))
                .collect();
            chart
                .draw_series(DashedLineSeries::new(
                    band,
                    4,
                    4,
                    col.mix(0.6).stroke_width(1),
                ))
                .map_err(plot_err(&what))?;
        }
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

/// Writes the suite report (`suite.html`, `suite_push.png`, `suite_aggregate.png`,
/// `suite_data.json`) into the bench's folder, after its runs and tables.
pub fn write_suite_report(bench: &PolicyBench, table: Vec<TableRow>) -> Result<SuiteData> {
    let curves = curves(bench)?;
    let mut aggregate = Vec::new();
    for st in &bench.strategies {
        let name = serde_name(st);
        let runs: Vec<Vec<f64>> = curves
            .iter()
            .filter(|c| c.strategy == name)
            .flat_map(|c| c.runs.iter().cloned())
            .collect();
        aggregate.push((name, mean_per_k(&runs)));
    }
    let data = SuiteData {
        seeds: bench.seeds.clone(),
        findings: findings(&curves),
        curves,
        aggregate,
        table,
    };
    let out = &bench.out;
    push_figure(&data.curves, &out.join("suite_push.png"))?;
    aggregate_figure(&data.aggregate, &out.join("suite_aggregate.png"))?;
    let path = out.join("suite_data.json");
    write_atomic(&path, serde_json::to_string_pretty(&data)?.as_bytes())
        .with_context(|| format!("writing {}", path.display()))?;
    let mut env = report::templates()?;
    env.add_template("suite_report.html", TEMPLATE)
        .context("the suite template")?;
    let html = env
        .get_template("suite_report.html")
        .context("the suite template")?
        .render(minijinja::context! { data => minijinja::value::Serde(&data) })
        .context("rendering the suite page")?;
    let page = out.join("suite.html");
    write_atomic(&page, html.as_bytes()).with_context(|| format!("writing {}", page.display()))?;
    Ok(data)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn curve(scene: &str, strategy: &str, e: &[f64]) -> Curve {
        let runs = vec![e.to_vec()];
        Curve {
            scene: scene.into(),
            strategy: strategy.into(),
            mean: mean_per_k(&runs),
            runs,
        }
    }

    #[test]
    fn findings_are_judged_from_the_curves() {
        // Max ends lowest, learned drops fastest early, average ends highest: the paper's
        // three pushing findings all hold.
        let paper_like = vec![
            curve("c", "max", &[0.70, 0.69, 0.68, 0.67, 0.60]),
            curve("c", "average", &[0.70, 0.70, 0.69, 0.69, 0.66]),
            curve("c", "learned", &[0.70, 0.66, 0.64, 0.63, 0.62]),
        ];
        let f = findings(&paper_like);
        assert_eq!(f[0].agrees, Some(true), "{:?}", f[0]);
        assert_eq!(f[1].agrees, Some(true), "{:?}", f[1]);
        assert_eq!(f[2].agrees, Some(true), "{:?}", f[2]);
        assert!(f[3..].iter().all(|f| f.agrees.is_none()));
        // The opposite: average ends lowest, max drops fastest, learned ends highest.
        let other = vec![
            curve("c", "max", &[0.70, 0.60, 0.60, 0.60, 0.65]),
            curve("c", "average", &[0.70, 0.69, 0.68, 0.67, 0.60]),
            curve("c", "learned", &[0.70, 0.70, 0.70, 0.70, 0.70]),
        ];
        let f = findings(&other);
        assert_eq!(
            (f[0].agrees, f[1].agrees, f[2].agrees),
            (Some(false), Some(false), Some(false))
        );
        assert!(f[0].testbed.contains("max 0.650"), "{}", f[0].testbed);
    }

    #[test]
    fn mean_per_k_counts_only_the_runs_that_reached_k() {
        let m = mean_per_k(&[vec![1.0, 2.0, 3.0], vec![3.0, 4.0]]);
        assert_eq!(m.len(), 3);
        assert!((m[0].mean - 2.0).abs() < 1e-12 && m[0].n == 2);
        assert!((m[2].mean - 3.0).abs() < 1e-12 && m[2].n == 1 && m[2].std == 0.0);
        assert!(MeanStd::of(std::iter::empty()).is_none());
        assert!(MeanStd::of([f64::NAN]).is_none());
    }
}
