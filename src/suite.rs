//! The paper's experiments as one suite (`sandservo suite paper`): the pushing experiments
//! (the C, the E and the Σ, each with the maximum, average and learned strategies), the three
//! tapping experiments and the three push+tap experiments, run over seeds in parallel as one
//! [`PolicyBench`], then a suite report: the paper's pushing figure (`e_k` per shape and
//! strategy, mean over seeds), the tapping curves (`e_k` and the ground-truth height error),
//! the push+tap curves, the aggregate `e_k` over the nine setups (the paper's last figure), the
//! final-errors table, and each of the paper's findings next to what the testbed measured, with
//! a verdict computed from the numbers.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use plotters::prelude::*;
use sandservo_controller::Params;
use sandservo_controller::shaping::write_atomic;
use sandservo_scenes::{PushStrategy, Scene};
use serde::{Deserialize, Serialize};

use crate::policy_bench::{MeanStd, PolicyBench, TableRow};
use crate::report::charts::plot_err;
use crate::report::{self, serde_name};

const TEMPLATE: &str = include_str!("report/suite_report.html");

/// The paper's three groups of experiments (Sect. 8.1 - 8.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Group {
    /// Pushing only, each scene with every push strategy.
    Push,
    /// Tapping only (one run per seed: no push strategy is involved).
    Tap,
    /// Pushing and tapping, the action type chosen by the scene's rule.
    PushTap,
}

/// The suite's scenes, by group.
#[derive(Debug, Clone)]
pub struct SuiteScenes {
    /// Pushing scenes (run with every strategy of [`PAPER_STRATEGIES`]).
    pub push: Vec<Scene>,
    /// Tapping scenes.
    pub tap: Vec<Scene>,
    /// Push+tap scenes (pushing with the scene's own strategy).
    pub push_tap: Vec<Scene>,
}

/// The paper's scenes (built in): the letters `push_c`, `push_e`, `push_sigma`, the tapping
/// experiments `tap_1..3` and the push+tap experiments `pt_1..3`.
pub fn paper_scenes() -> Result<SuiteScenes> {
    let load = |names: &[&str]| -> Result<Vec<Scene>> {
        names
            .iter()
            .map(|n| Scene::builtin(n).with_context(|| format!("scene {n}")))
            .collect()
    };
    Ok(SuiteScenes {
        push: load(&["push_c", "push_e", "push_sigma"])?,
        tap: load(&["tap_1", "tap_2", "tap_3"])?,
        push_tap: load(&["pt_1", "pt_2", "pt_3"])?,
    })
}

/// How a suite's runs are made (everything but the scenes).
#[derive(Debug, Clone)]
pub struct SuiteRuns {
    /// The seeds.
    pub seeds: Vec<u64>,
    /// Controller parameters.
    pub params: Params,
    /// Iteration budget (default: each scene's).
    pub max_iterations: Option<u32>,
    /// The learned strategy's model (default: the shipped one).
    pub model: Option<PathBuf>,
    /// The suite's folder.
    pub out: PathBuf,
    /// The set-up cache on disk (`None`: `--no-cache`).
    pub disk_cache: Option<std::sync::Arc<sandservo_sim::cache::DiskCache>>,
}

impl SuiteScenes {
    /// Each scene's group, by name.
    pub fn groups(&self) -> BTreeMap<String, Group> {
        let mut out = BTreeMap::new();
        for (group, scenes) in [
            (Group::Push, &self.push),
            (Group::Tap, &self.tap),
            (Group::PushTap, &self.push_tap),
        ] {
            for s in scenes {
                out.insert(s.name.clone(), group);
            }
        }
        out
    }

    /// The suite as one benchmark: the pushing scenes with every paper strategy, the others
    /// with their own strategy only.
    pub fn bench(&self, runs: SuiteRuns) -> PolicyBench {
        let scene_strategies = self
            .tap
            .iter()
            .chain(&self.push_tap)
            .map(|s| (s.name.clone(), vec![s.protocol.strategy]))
            .collect();
        let mut strategies = PAPER_STRATEGIES.to_vec();
        for s in self.tap.iter().chain(&self.push_tap) {
            if !strategies.contains(&s.protocol.strategy) {
                strategies.push(s.protocol.strategy);
            }
        }
        PolicyBench {
            scenes: self
                .push
                .iter()
                .chain(&self.tap)
                .chain(&self.push_tap)
                .cloned()
                .collect(),
            strategies,
            scene_strategies,
            seeds: runs.seeds,
            params: runs.params,
            max_iterations: runs.max_iterations,
            termination: None,
            model: runs.model,
            out: runs.out,
            setups: Default::default(),
            disk_cache: runs.disk_cache,
        }
    }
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
    /// The scene's group.
    pub group: Group,
    /// Push strategy.
    pub strategy: String,
    /// Each run's `e_1..e_K` (as logged), by seed.
    pub runs: Vec<Vec<f64>>,
    /// Each run's ground-truth heightmap RMS error to the desired state at `I_1..I_K`, mm
    /// (`truth.json`; empty for a run without ground truth).
    pub height_rms_mm: Vec<Vec<f64>>,
    /// The same at the shape scale (10 mm box means), mm.
    #[serde(default)]
    pub shape_rms_mm: Vec<Vec<f64>>,
    /// Mean and std over the runs at each `k` (runs that ended earlier do not count there).
    pub mean: Vec<MeanStd>,
    /// Each run's push model (`config.push_model_sha256`; `None` when it loaded none).
    #[serde(default)]
    pub push_models_sha256: Vec<Option<String>>,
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
    /// Per push strategy, mean ± std of `e_k` over every pushing scene and seed.
    pub aggregate: Vec<(String, Vec<MeanStd>)>,
    /// The paper's last figure: one trend per setup (a pushing scene's strategies averaged,
    /// each tapping and push+tap scene's mean), then mean ± std over the setups at each `k`
    /// up to [`AGGREGATE_ITERATIONS`].
    pub setups_aggregate: Vec<MeanStd>,
    /// The benchmark table (final errors, iterations, IoU, times).
    pub table: Vec<TableRow>,
    /// The paper's findings, compared.
    pub findings: Vec<Finding>,
    /// The models the learned-strategy runs used (`config.push_model_sha256` of their
    /// summaries, each once): the learned findings are about these networks.
    #[serde(default)]
    pub learned_models: Vec<String>,
}

fn mean_per_k(runs: &[Vec<f64>]) -> Vec<MeanStd> {
    let len = runs.iter().map(Vec::len).max().unwrap_or(0);
    (0..len)
        .filter_map(|k| MeanStd::of(runs.iter().filter_map(|r| r.get(k).copied())))
        .collect()
}

/// Reads every cell's `e_k` back from its folder and builds the curves, in the bench's order
/// (a scene missing from `groups` counts as pushing).
pub fn curves(bench: &PolicyBench, groups: &BTreeMap<String, Group>) -> Result<Vec<Curve>> {
    let mut by: BTreeMap<(usize, usize), Curve> = BTreeMap::new();
    for cell in bench.cells() {
        let dir = bench.cell_dir(&cell);
        let (summary, truth) = report::read_run(&dir)?;
        let si = bench
            .strategies
            .iter()
            .position(|s| *s == cell.strategy)
            .unwrap_or(usize::MAX);
        let scene = &bench.scenes[cell.scene].name;
        let c = by.entry((cell.scene, si)).or_insert_with(|| Curve {
            scene: scene.clone(),
            group: groups.get(scene).copied().unwrap_or(Group::Push),
            strategy: serde_name(&cell.strategy),
            runs: Vec::new(),
            height_rms_mm: Vec::new(),
            shape_rms_mm: Vec::new(),
            mean: Vec::new(),
            push_models_sha256: Vec::new(),
        });
        c.push_models_sha256
            .push(summary.config.push_model_sha256.clone());
        c.runs.push(summary.errors);
        let (height, shape) = truth
            .map(|t| (t.height_rms_mm_per_iteration, t.shape_rms_mm_per_iteration))
            .unwrap_or_default();
        c.height_rms_mm.push(height);
        c.shape_rms_mm.push(shape);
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

/// A tapping scene "does not lower `e_k`" when no run's `e_1 - e_K` exceeds this: a quarter of
/// the 0.2 the paper calls a push+tap run lowering it.
pub const TAP_FLAT_MAX_DROP: f64 = 0.05;

/// The share of the initial ground-truth height error a tapping run must remove for "the taps
/// level the sand" (issue 14's measure of the paper's Fig. 12).
pub const TAP_LEVELLING_MIN_SHARE: f64 = 0.5;

/// Tapping scenes whose levelling is reported but not judged. The suite issue asks that "the
/// piles of tap_1 and tap_3 are flattened"; `tap_2` has no pile: its desired state flattens a
/// square of loose sand and leaves the rest rough. Every other tapping scene is a pile.
pub const TAP_LEVELLING_NOT_JUDGED: [&str; 1] = ["tap_2"];

/// Iterations of the paper's last figure (only 5 of its 9 setups lasted longer).
pub const AGGREGATE_ITERATIONS: usize = 15;

/// The first `k` (1-based) at which `e_k - e_{k-1} > max_increase`, with `e_k`: where a rule on
/// the image error stops a run (`0` for the strict rule, 0.005 for the relaxed one).
pub fn rule_stop(errors: &[f64], max_increase: f64) -> Option<(usize, f64)> {
    errors
        .windows(2)
        .position(|w| w[1] - w[0] > max_increase)
        .map(|i| (i + 2, errors[i + 1]))
}

fn mean_over_runs(runs: &[Vec<f64>], f: impl Fn(&[f64]) -> Option<f64>) -> Option<f64> {
    MeanStd::of(runs.iter().filter_map(|r| f(r))).map(|m| m.mean)
}

fn first_minus_last(r: &[f64]) -> Option<f64> {
    Some(r.first()? - r.last()?)
}

/// The paper's findings (Sect. 8.1 - 8.3 and the last figure) against the curves. A group with
/// no curve is "not measured".
pub fn findings(curves: &[Curve]) -> Vec<Finding> {
    let pushing: Vec<Curve> = curves
        .iter()
        .filter(|c| c.group == Group::Push)
        .cloned()
        .collect();
    let mut out = push_findings(&pushing);
    let of = |g: Group| -> Vec<&Curve> { curves.iter().filter(|c| c.group == g).collect() };
    out.extend(tap_findings(&of(Group::Tap)));
    out.extend(push_tap_findings(&of(Group::PushTap)));
    out
}

fn not_measured(paper: &str, what: &str) -> Finding {
    Finding {
        paper: paper.into(),
        testbed: format!("not measured: the suite ran no {what} scene"),
        agrees: None,
    }
}

fn push_findings(curves: &[Curve]) -> Vec<Finding> {
    let finals = by_scene(curves, final_mean);
    let drops = by_scene(curves, initial_drop);
    let finals_text = describe(&finals, false);
    vec![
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
    ]
}

/// How much of a height error the runs of a curve removed, first -> last image.
#[derive(Debug, Clone, Copy)]
struct Levelling {
    /// Mean over runs of the first and the last error, mm.
    first_mm: f64,
    last_mm: f64,
    /// Mean and least share removed over the runs.
    mean_share: f64,
    min_share: f64,
}

impl Levelling {
    /// `None` when no run has a first and a last value.
    fn of(runs: &[Vec<f64>]) -> Option<Levelling> {
        let shares: Vec<f64> = runs
            .iter()
            .filter_map(|h| Some(1.0 - h.last()? / h.first()?))
            .filter(|v| v.is_finite())
            .collect();
        Some(Levelling {
            first_mm: mean_over_runs(runs, |r| r.first().copied())?,
            last_mm: mean_over_runs(runs, |r| r.last().copied())?,
            mean_share: MeanStd::of(shares.iter().copied())?.mean,
            min_share: shares.iter().copied().fold(f64::INFINITY, f64::min),
        })
    }

    fn describe(&self) -> String {
        format!(
            "{:.2} -> {:.2} mm ({:.0} % removed)",
            self.first_mm,
            self.last_mm,
            self.mean_share * 100.0
        )
    }
}

fn tap_findings(taps: &[&Curve]) -> Vec<Finding> {
    const FLAT: &str = "Tapping alone does not lower e_k (Fig. 11).";
    const LEVEL: &str = "The taps level the sand where required (the side view of Fig. 12).";
    if taps.is_empty() {
        return vec![
            not_measured(FLAT, "tapping"),
            not_measured(LEVEL, "tapping"),
        ];
    }
    let drops: Vec<String> = taps
        .iter()
        .map(|c| {
            let first = mean_over_runs(&c.runs, |r| r.first().copied());
            let last = mean_over_runs(&c.runs, |r| r.last().copied());
            match (first, last) {
                (Some(a), Some(b)) => format!("{}: {a:.3} -> {b:.3}", c.scene),
                _ => format!("{}: no e_k", c.scene),
            }
        })
        .collect();
    let flat = taps.iter().all(|c| {
        c.runs
            .iter()
            .all(|r| first_minus_last(r).is_some_and(|d| d <= TAP_FLAT_MAX_DROP))
    });
    let mut levelled = Vec::new();
    let mut all_levelled = true;
    let mut judged = 0;
    for c in taps {
        let pile = !TAP_LEVELLING_NOT_JUDGED.contains(&c.scene.as_str());
        judged += usize::from(pile);
        let grain = Levelling::of(&c.height_rms_mm);
        match Levelling::of(&c.shape_rms_mm) {
            Some(shape) => {
                all_levelled &= !pile || shape.min_share >= TAP_LEVELLING_MIN_SHARE;
                levelled.push(format!(
                    "{}{}: {} at the shape scale ({})",
                    c.scene,
                    if pile { "" } else { " (not judged)" },
                    shape.describe(),
                    grain.map_or("no 2 mm-cell record".into(), |g| format!(
                        "{} in 2 mm cells",
                        g.describe()
                    ))
                ));
            }
            None => {
                all_levelled &= !pile;
                levelled.push(format!("{}: no ground truth", c.scene));
            }
        }
    }
    vec![
        Finding {
            paper: FLAT.into(),
            testbed: format!(
                "e_1 -> e_K, mean over seeds: {} (agrees when no run lowers e by more than \
                 {TAP_FLAT_MAX_DROP})",
                drops.join("; ")
            ),
            agrees: Some(flat),
        },
        Finding {
            paper: LEVEL.into(),
            testbed: format!(
                "ground-truth heightmap RMS error to the desired state, first -> last image, \
                 mean over seeds, at the shape scale (10 mm box means: where single grains \
                 lie does not count) and in 2 mm cells: {} (agrees when every run of a pile, \
                 all but {}, removes at least {:.0} % at the shape scale)",
                levelled.join("; "),
                TAP_LEVELLING_NOT_JUDGED.join(" and "),
                TAP_LEVELLING_MIN_SHARE * 100.0
            ),
            agrees: (judged > 0).then_some(all_levelled),
        },
    ]
}

fn push_tap_findings(pts: &[&Curve]) -> Vec<Finding> {
    const DROP: &str = "Push + tap lowers e_k by more than 0.2 (Fig. 14).";
    const RULE: &str = "The relaxed rule stops PT1 at k = 15 (e = 0.29) and PT2 at k = 8 \
                        (e = 0.34), where the strict rule would have stopped at k = 7 and k = 3.";
    if pts.is_empty() {
        return vec![
            not_measured(DROP, "push+tap"),
            not_measured(RULE, "push+tap"),
        ];
    }
    let drops: Vec<String> = pts
        .iter()
        .map(|c| match mean_over_runs(&c.runs, first_minus_last) {
            Some(d) => format!("{}: {d:.3}", c.scene),
            None => format!("{}: no e_k", c.scene),
        })
        .collect();
    let lowered = pts.iter().all(|c| {
        c.runs
            .iter()
            .all(|r| first_minus_last(r).is_some_and(|d| d > 0.2))
    });
    let mut stops = Vec::new();
    let mut later_and_lower = true;
    for c in pts.iter().take(2) {
        for (i, r) in c.runs.iter().enumerate() {
            let fired = rule_stop(r, 0.005);
            let relaxed = fired.or_else(|| r.last().map(|e| (r.len(), *e)));
            let how = if fired.is_some() {
                "the relaxed rule stops it"
            } else {
                "the relaxed rule never fires, the budget ends it"
            };
            let strict = rule_stop(r, 0.0);
            match (relaxed, strict) {
                (Some((kr, er)), Some((ks, es))) => {
                    later_and_lower &= kr > ks && er < es;
                    stops.push(format!(
                        "{} run {}: {how} at k = {kr} (e = {er:.3}); the strict rule would at \
                         k = {ks} (e = {es:.3})",
                        c.scene,
                        i + 1
                    ));
                }
                (Some((kr, er)), None) => {
                    later_and_lower = false;
                    stops.push(format!(
                        "{} run {}: {how} at k = {kr} (e = {er:.3}); the strict rule never fires",
                        c.scene,
                        i + 1
                    ));
                }
                _ => later_and_lower = false,
            }
        }
    }
    vec![
        Finding {
            paper: DROP.into(),
            testbed: format!(
                "e_1 - e_K at the relaxed rule's stop, mean over seeds: {}",
                drops.join("; ")
            ),
            agrees: Some(lowered),
        },
        Finding {
            paper: RULE.into(),
            testbed: format!(
                "{} (agrees when, on the first two push+tap scenes, every run goes on past \
                 where the strict rule fires and ends lower)",
                stops.join("; ")
            ),
            agrees: Some(later_and_lower),
        },
    ]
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
        SETUPS => BLACK,
        _ => COLOURS[2],
    }
}

/// The aggregate figure's name for the paper's nine-setup trend.
const SETUPS: &str = "all setups";

/// One panel per scene: `value` (a mean per `k`, e.g. `e_k`) per strategy against `k`.
fn panels_figure(
    curves: &[&Curve],
    value: impl Fn(&Curve) -> Vec<f64>,
    y_desc: &str,
    path: &Path,
) -> Result<()> {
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
    let values: Vec<Vec<f64>> = curves.iter().map(|c| value(c)).collect();
    let all = values.iter().flatten().copied();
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
            .map(|c| value(c).len() as u32)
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
            .y_desc(y_desc)
            .draw()
            .map_err(plot_err(&what))?;
        for (c, v) in curves
            .iter()
            .zip(&values)
            .filter(|(c, _)| c.scene == *scene)
        {
            let col = colour(&c.strategy);
            let pts: Vec<(u32, f64)> = (1u32..).zip(v.iter().copied()).collect();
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
            "e_k: per push strategy over the pushing scenes, and over all setups (mean ± std)",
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

/// The paper's last figure: per setup one trend (a pushing scene's strategy means averaged
/// per `k`, or the scene's mean), then mean ± std over the setups for `k <= 15`.
pub fn setups_aggregate(curves: &[Curve]) -> Vec<MeanStd> {
    let mut scenes: Vec<&str> = Vec::new();
    for c in curves {
        if !scenes.contains(&c.scene.as_str()) {
            scenes.push(&c.scene);
        }
    }
    let trends: Vec<Vec<f64>> = scenes
        .iter()
        .map(|s| {
            let means: Vec<Vec<f64>> = curves
                .iter()
                .filter(|c| c.scene == *s)
                .map(|c| c.mean.iter().map(|m| m.mean).collect())
                .collect();
            mean_per_k(&means).into_iter().map(|m| m.mean).collect()
        })
        .collect();
    let mut out = mean_per_k(&trends);
    out.truncate(AGGREGATE_ITERATIONS);
    out
}

/// Writes the suite report (`suite.html`, `suite_push.png`, `suite_tap.png`,
/// `suite_tap_height.png`, `suite_push_tap.png`, `suite_aggregate.png`, `suite_data.json`)
/// into the bench's folder, after its runs and tables. `groups` names each scene's group.
pub fn write_suite_report(
    bench: &PolicyBench,
    groups: &BTreeMap<String, Group>,
    table: Vec<TableRow>,
) -> Result<SuiteData> {
    let curves = curves(bench, groups)?;
    let mut aggregate = Vec::new();
    for st in &bench.strategies {
        let name = serde_name(st);
        let runs: Vec<Vec<f64>> = curves
            .iter()
            .filter(|c| c.strategy == name && c.group == Group::Push)
            .flat_map(|c| c.runs.iter().cloned())
            .collect();
        if !runs.is_empty() {
            aggregate.push((name, mean_per_k(&runs)));
        }
    }
    let learned = serde_name(&PushStrategy::Learned);
    let mut learned_models: Vec<String> = Vec::new();
    for sha in curves
        .iter()
        .filter(|c| c.strategy == learned)
        .flat_map(|c| c.push_models_sha256.iter().flatten())
    {
        if !learned_models.contains(sha) {
            learned_models.push(sha.clone());
        }
    }
    let data = SuiteData {
        seeds: bench.seeds.clone(),
        learned_models,
        findings: findings(&curves),
        setups_aggregate: setups_aggregate(&curves),
        curves,
        aggregate,
        table,
    };
    let out = &bench.out;
    // Listed in the folder's manifest before plotters draws them.
    for name in [
        "suite_push.png",
        "suite_tap.png",
        "suite_tap_height.png",
        "suite_push_tap.png",
        "suite_aggregate.png",
    ] {
        sandservo_controller::shaping::claim(&out.join(name))?;
    }
    let of = |g: Group| -> Vec<&Curve> { data.curves.iter().filter(|c| c.group == g).collect() };
    let e_k = |c: &Curve| c.mean.iter().map(|m| m.mean).collect::<Vec<f64>>();
    let height = |c: &Curve| {
        mean_per_k(&c.shape_rms_mm)
            .iter()
            .map(|m| m.mean)
            .collect::<Vec<f64>>()
    };
    panels_figure(&of(Group::Push), e_k, "e_k", &out.join("suite_push.png"))?;
    panels_figure(&of(Group::Tap), e_k, "e_k", &out.join("suite_tap.png"))?;
    panels_figure(
        &of(Group::Tap),
        height,
        "height RMS error at the shape scale (10 mm), mm",
        &out.join("suite_tap_height.png"),
    )?;
    panels_figure(
        &of(Group::PushTap),
        e_k,
        "e_k",
        &out.join("suite_push_tap.png"),
    )?;
    let mut lines = data.aggregate.clone();
    lines.push((SETUPS.to_string(), data.setups_aggregate.clone()));
    aggregate_figure(&lines, &out.join("suite_aggregate.png"))?;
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
        grouped(Group::Push, scene, strategy, e, &[])
    }

    fn grouped(group: Group, scene: &str, strategy: &str, e: &[f64], h: &[f64]) -> Curve {
        let runs = vec![e.to_vec()];
        Curve {
            scene: scene.into(),
            group,
            strategy: strategy.into(),
            mean: mean_per_k(&runs),
            runs,
            height_rms_mm: vec![h.to_vec()],
            shape_rms_mm: vec![h.to_vec()],
            push_models_sha256: vec![None],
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
    fn tapping_and_push_tap_findings_are_judged_from_the_curves() {
        let pushes = vec![
            curve("c", "max", &[0.7, 0.6]),
            curve("c", "average", &[0.7, 0.65]),
        ];
        // Not run: said so, not judged.
        let f = findings(&pushes);
        assert_eq!(f.len(), 7);
        assert!(f[3..].iter().all(|f| f.agrees.is_none()), "{f:?}");
        // Paper-like: taps leave e flat and halve the height error; push+tap drops e by more
        // than 0.2 and goes on past where the strict rule fires, ending lower.
        let mut paper_like = pushes.clone();
        paper_like.push(grouped(
            Group::Tap,
            "tap_1",
            "max",
            &[0.50, 0.51, 0.49],
            &[8.0, 5.0, 3.0],
        ));
        paper_like.push(grouped(
            Group::PushTap,
            "p1",
            "max",
            &[0.60, 0.55, 0.553, 0.45, 0.38, 0.384],
            &[],
        ));
        paper_like.push(grouped(
            Group::PushTap,
            "p2",
            "max",
            &[0.60, 0.603, 0.50, 0.40, 0.37],
            &[],
        ));
        let f = findings(&paper_like);
        assert_eq!(
            f[3..].iter().map(|f| f.agrees).collect::<Vec<_>>(),
            vec![Some(true); 4],
            "{f:?}"
        );
        assert!(
            f[6].testbed
                .contains("the strict rule would at k = 3 (e = 0.553)"),
            "{}",
            f[6].testbed
        );
        // The opposite: taps lower e a lot but leave the sand, push+tap barely moves e and
        // stops where the strict rule does.
        let mut other = pushes;
        other.push(grouped(
            Group::Tap,
            "tap_3",
            "max",
            &[0.50, 0.40],
            &[8.0, 6.0],
        ));
        other.push(grouped(
            Group::PushTap,
            "p1",
            "max",
            &[0.60, 0.55, 0.57],
            &[],
        ));
        let f = findings(&other);
        assert_eq!(
            f[3..].iter().map(|f| f.agrees).collect::<Vec<_>>(),
            vec![Some(false); 4],
            "{f:?}"
        );
    }

    #[test]
    fn levelling_is_judged_at_the_shape_scale() {
        // Grain-scale error halves in neither case; the shape-scale error does in the first.
        let tap = |scene: &str, shape: &[f64]| {
            let mut c = grouped(Group::Tap, scene, "max", &[0.5, 0.5], &[2.2, 1.5]);
            c.shape_rms_mm = vec![shape.to_vec()];
            c
        };
        let f = tap_findings(&[&tap("tap_1", &[1.5, 0.6])]);
        assert_eq!(f[1].agrees, Some(true), "{:?}", f[1]);
        assert!(
            f[1].testbed
                .contains("1.50 -> 0.60 mm (60 % removed) at the shape scale")
                && f[1]
                    .testbed
                    .contains("2.20 -> 1.50 mm (32 % removed) in 2 mm cells"),
            "{}",
            f[1].testbed
        );
        let f = tap_findings(&[&tap("tap_3", &[1.5, 0.9])]);
        assert_eq!(f[1].agrees, Some(false), "{:?}", f[1]);
        // A run without the shape-scale series (an older truth.json) is not judged levelled.
        let f = tap_findings(&[&tap("tap_1", &[])]);
        assert_eq!(f[1].agrees, Some(false), "{:?}", f[1]);
        // The square of tap_2 is reported, not judged: alone it leaves the finding unmeasured,
        // beside a levelled pile it does not make the verdict.
        let f = tap_findings(&[&tap("tap_2", &[1.2, 0.9])]);
        assert_eq!(f[1].agrees, None, "{:?}", f[1]);
        let f = tap_findings(&[&tap("tap_1", &[1.5, 0.6]), &tap("tap_2", &[1.2, 0.9])]);
        assert_eq!(f[1].agrees, Some(true), "{:?}", f[1]);
        assert!(
            f[1].testbed.contains("tap_2 (not judged)"),
            "{}",
            f[1].testbed
        );
    }

    #[test]
    fn rules_stop_where_the_error_first_rises_past_their_tolerance() {
        let e = [0.60, 0.58, 0.583, 0.59, 0.50];
        assert_eq!(rule_stop(&e, 0.0), Some((3, 0.583)));
        assert_eq!(rule_stop(&e, 0.005), Some((4, 0.59)));
        assert_eq!(rule_stop(&e, 0.01), None);
        assert_eq!(rule_stop(&[], 0.0), None);
    }

    #[test]
    fn the_setups_aggregate_averages_a_pushing_scene_over_its_strategies_first() {
        let curves = vec![
            curve("c", "max", &[0.6, 0.4]),
            curve("c", "average", &[0.6, 0.6]),
            grouped(Group::Tap, "t", "max", &[0.2, 0.2, 0.2], &[]),
        ];
        let a = setups_aggregate(&curves);
        assert_eq!(a.len(), 3);
        // Setup trends: c = [0.6, 0.5], t = [0.2, 0.2, 0.2].
        assert!((a[0].mean - 0.4).abs() < 1e-12 && a[0].n == 2);
        assert!((a[1].mean - 0.35).abs() < 1e-12);
        assert!((a[2].mean - 0.2).abs() < 1e-12 && a[2].n == 1);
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
