//! `sandservo pushes`: real pushes replayed in the simulator, scored against the real
//! after-contours and two baselines; the sand calibrated on them.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
use sandservo::pushes::calibrate::{self, GridAxis};
use sandservo::pushes::report::{Scores, write_report};
use sandservo::pushes::run::{ReplayLine, open_folder, read_lines};
use sandservo::pushes::{PathMode, ReplaySettings, read_cases, replay_cases};
use sandservo::scenes::{MAX_SCENE_FILE_BYTES, read_text_capped};

const AFTER_HELP: &str = "\
replay: for every case of CASES.jsonl (one push a line: id, start_px, end_px, tool_path_px,
before_px, after_px optional; 640 x 480 camera pixels), a bed whose edge follows before_px
(mapped through the push_c scene's camera onto the bed's top, continued straight beyond its
ends), the shipped tool driven along the human's path (--path straight: start to end;
waypoints: through the frames' centroids), the camera image at the last pose, and the sand's
edge found by the controller's vision with the tool in place. Writes DIR/replays.jsonl (one
line per case, {\"id\": ..., \"after_px\": [[u, v], ...]}, an ordered polyline sampled every
<= 5 px inside the box of the case's contours grown by 20 px), DIR/timings.jsonl, the last
images, and, for cases with after_px, DIR/scores.json and DIR/report.html (the overlays sorted
by error, the histogram, the table against the identity and swept-footprint baselines). A
folder is resumed with the settings it was started with, and refused with any others.

score: scores a replays.jsonl (from anyone) against CASES.jsonl's after-contours.

baselines: the identity and footprint baselines' errors on CASES.jsonl.

calibrate: replays the cases at every value of each --grid axis (one axis at a time, the
others at their defaults), into DIR/<name>=<value>/, and reads the grid by leave-one-user-out
cross-validation: DIR/calibration.json (the folds, the chosen point, the held-out error),
DIR/calibration_<name>.png (mean error against each value, per user).";

/// Arguments of `sandservo pushes`.
#[derive(Debug, clap::Args)]
#[command(after_help = AFTER_HELP)]
pub struct Args {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The replay's settings from the command line.
#[derive(Debug, Clone, clap::Args)]
pub struct SettingsArgs {
    /// Settings file (JSON, any subset of the replay settings; the flags below override it).
    #[arg(long, value_name = "FILE.json")]
    pub settings: Option<PathBuf>,
    /// Grain-grain friction coefficient.
    #[arg(long)]
    pub friction: Option<f64>,
    /// Granular Bond number (cohesion over grain weight).
    #[arg(long)]
    pub bond_number: Option<f64>,
    /// Gap, as a fraction of the radius, at which a liquid bridge breaks.
    #[arg(long)]
    pub cohesion_gap_ratio: Option<f64>,
    /// Bed height, metres.
    #[arg(long)]
    pub bed_height_m: Option<f64>,
    /// Tool bottom over the floor while pushing, metres.
    #[arg(long)]
    pub push_height_m: Option<f64>,
    /// Tool centre this far ahead of the human tip's centroid, px.
    #[arg(long, allow_hyphen_values = true)]
    pub face_offset_px: Option<f64>,
    /// How the tool follows the human's path.
    #[arg(long, value_enum)]
    pub path: Option<PathMode>,
    /// Tool speed, m/s.
    #[arg(long)]
    pub speed_m_per_s: Option<f64>,
    /// How far the bed reaches beyond the contours and the path, px.
    #[arg(long)]
    pub bed_margin_px: Option<f64>,
    /// The fresh bed's damped consolidation, simulated seconds.
    #[arg(long)]
    pub consolidation_s: Option<f64>,
    /// Then its undamped settling, simulated seconds.
    #[arg(long)]
    pub settle_s: Option<f64>,
    /// Seed of the packing and the camera noise.
    #[arg(long)]
    pub seed: Option<u64>,
}

impl SettingsArgs {
    fn resolve(&self) -> Result<ReplaySettings> {
        let mut s = match &self.settings {
            Some(path) => {
                let text = read_text_capped(path, MAX_SCENE_FILE_BYTES)
                    .map_err(anyhow::Error::msg)
                    .with_context(|| format!("reading {}", path.display()))?;
                serde_json::from_str(&text)
                    .with_context(|| format!("replay settings {}", path.display()))?
            }
            None => ReplaySettings::default(),
        };
        let set = |slot: &mut f64, v: Option<f64>| {
            if let Some(v) = v {
                *slot = v;
            }
        };
        set(&mut s.material.friction, self.friction);
        set(&mut s.material.bond_number, self.bond_number);
        set(&mut s.material.cohesion_gap_ratio, self.cohesion_gap_ratio);
        set(&mut s.bed_height_m, self.bed_height_m);
        set(&mut s.push_height_m, self.push_height_m);
        set(&mut s.face_offset_px, self.face_offset_px);
        set(&mut s.speed_m_per_s, self.speed_m_per_s);
        set(&mut s.bed_margin_px, self.bed_margin_px);
        set(&mut s.consolidation_s, self.consolidation_s);
        set(&mut s.settle_s, self.settle_s);
        if let Some(p) = self.path {
            s.path = p;
        }
        if let Some(seed) = self.seed {
            s.seed = seed;
        }
        s.validate()?;
        Ok(s)
    }
}

/// `sandservo pushes` subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Replay every case in the simulator and score it.
    Replay {
        /// The cases (JSON lines).
        cases: PathBuf,
        /// Output folder (new, empty, or one started with the same settings: resumed).
        #[arg(long)]
        out: PathBuf,
        /// Parallel workers (default: every core).
        #[arg(long)]
        jobs: Option<usize>,
        #[command(flatten)]
        settings: SettingsArgs,
    },
    /// Score a replays.jsonl against the cases' after-contours; prints JSON.
    Score {
        /// The cases (JSON lines, with after_px).
        cases: PathBuf,
        /// The simulated edges (`{"id": ..., "after_px": [...]}` a line).
        #[arg(long)]
        replays: PathBuf,
    },
    /// The identity and swept-footprint baselines on the cases; prints JSON.
    Baselines {
        /// The cases (JSON lines, with after_px).
        cases: PathBuf,
    },
    /// Replay over a grid of settings and cross-validate leaving one user out.
    Calibrate {
        /// The cases (JSON lines, with after_px and user).
        cases: PathBuf,
        /// Output folder (one subfolder per grid point, each resumable).
        #[arg(long)]
        out: PathBuf,
        /// A grid axis, `name=v1,v2,...`, repeatable; any replay setting that is a number
        /// (the error names them), and `seed` (other packings: the spread, never chosen).
        #[arg(long, required = true)]
        grid: Vec<String>,
        /// Parallel workers (default: every core).
        #[arg(long)]
        jobs: Option<usize>,
        #[command(flatten)]
        settings: SettingsArgs,
    },
}

fn jobs_or_cores(jobs: Option<usize>) -> Result<usize> {
    match jobs {
        Some(0) => bail!("--jobs 0: at least one worker is needed"),
        Some(j) => Ok(j),
        None => Ok(std::thread::available_parallelism().map_or(1, usize::from)),
    }
}

fn bar(total: usize, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(total as u64);
    bar.set_style(
        ProgressStyle::with_template(&format!(
            "{{bar:30}} {{pos}}/{{len}} {what} [{{elapsed}} < {{eta}}] {{msg}}"
        ))
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar
}

/// Replays `cases` into `dir` with a progress bar; prints what failed; writes the report.
fn replay_into(
    cases_path: &Path,
    dir: &Path,
    settings: &ReplaySettings,
    jobs: usize,
) -> Result<Scores> {
    let cases = read_cases(cases_path)?;
    let _lock = open_folder(dir, settings)?;
    sandservo::controller::set_opencv_threads(1)?;
    let bar = bar(cases.len(), "cases");
    let outcome = replay_cases(&cases, settings, dir, jobs, &|done, _, id| {
        bar.set_position(done as u64);
        bar.set_message(id.to_string());
    })?;
    bar.finish_and_clear();
    eprintln!(
        "pushes: {} replayed, {} resumed, {} failed ({})",
        outcome.replayed,
        outcome.resumed,
        outcome.failed.len(),
        dir.display()
    );
    for (id, why) in &outcome.failed {
        eprintln!("pushes: case {id} failed: {why}");
    }
    let scores = write_report(&cases, dir)?;
    if !outcome.failed.is_empty() {
        bail!(
            "{} case(s) failed (above); rerun the same command to retry them",
            outcome.failed.len()
        );
    }
    Ok(scores)
}

fn print_scores(scores: &Scores) -> Result<()> {
    let line = serde_json::json!({
        "replay": scores.replay,
        "footprint": scores.footprint,
        "identity": scores.identity,
        "replay_vs_footprint": scores.replay_vs_footprint,
        "replay_vs_identity": scores.replay_vs_identity,
        "median_seconds": scores.median_seconds,
        "unscored": scores.unscored,
    });
    println!("{}", serde_json::to_string(&line)?);
    Ok(())
}

/// Runs `sandservo pushes`.
pub fn run(args: &Args) -> Result<()> {
    match &args.command {
        Command::Replay {
            cases,
            out,
            jobs,
            settings,
        } => {
            let settings = settings.resolve()?;
            let scores = replay_into(cases, out, &settings, jobs_or_cores(*jobs)?)?;
            print_scores(&scores)
        }
        Command::Score { cases, replays } => {
            let cases = read_cases(cases)?;
            let lines: Vec<ReplayLine> = read_lines(replays)?;
            for l in &lines {
                if !cases.iter().any(|c| c.id == l.id) {
                    bail!("{}: id `{}` is not a case", replays.display(), l.id);
                }
            }
            let scores = sandservo::pushes::report::score(&cases, &lines, &[]);
            print_scores(&scores)
        }
        Command::Baselines { cases } => {
            let cases = read_cases(cases)?;
            let scores = sandservo::pushes::report::score(&cases, &[], &[]);
            print_scores(&scores)
        }
        Command::Calibrate {
            cases,
            out,
            grid,
            jobs,
            settings,
        } => {
            let base = settings.resolve()?;
            let axes = grid
                .iter()
                .map(|g| GridAxis::parse(g).with_context(|| format!("--grid {g}")))
                .collect::<Result<Vec<_>>>()?;
            let jobs = jobs_or_cores(*jobs)?;
            let points = calibrate::grid_points(&base, &axes)?;
            // One writer, and only its own files (each grid point's replay folder, the
            // calibration and its charts): the rule of every folder the tool writes.
            let _lock =
                sandservo::controller::shaping::open_command_folder(out, "pushes-calibrate")
                    .with_context(|| format!("--out {}", out.display()))?;
            let mut results = Vec::new();
            for (i, p) in points.iter().enumerate() {
                eprintln!("pushes: grid point {}/{}: {}", i + 1, points.len(), p.label);
                sandservo::controller::shaping::claim(&out.join(&p.folder))?;
                let scores = replay_into(cases, &out.join(&p.folder), &p.settings, jobs)?;
                results.push(scores);
            }
            let cases = read_cases(cases)?;
            let summary = calibrate::write_calibration(&cases, &points, &results, out)?;
            println!("{}", serde_json::to_string(&summary)?);
            Ok(())
        }
    }
}
