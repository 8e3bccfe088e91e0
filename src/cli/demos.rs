//! `sandservo demos`: synthetic demonstrations recorded in the simulator, and the paper's
//! triplet extraction on recorded image sequences.

use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use image::ImageEncoder;
use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use sandservo::controller::dataset::extract::{FolderFrames, extract};
use sandservo::controller::dataset::triplets::append_dir;
use sandservo::controller::set_opencv_threads;
use sandservo::controller::shaping::write_atomic;
use sandservo::controller::vision::{Vision, Workspace};
use sandservo::demos::{DemoConfig, DemoRecord, record_scene};
use sandservo::scenes::Scene;
use serde_json::json;

const AFTER_HELP: &str = "\
record: builds the scene's settled initial sand, then a scripted demonstrator pushes it as the
paper's participants did (each push: a row of the sand's edge on the tool's side, a start
8-20 mm outside the edge, a depth of 15-50 mm past it, up to 25 degrees off straight, 15-40
mm/s; then a lift, a retreat toward the home position and a pause), seeded. The camera records
every frame at 30 Hz with the tool in view: DIR/frames/000000.png, ... and DIR/demo.json (the
pushes as meant, with their frames).

extract: the paper's extraction (Sect. 5.4.1) on a frame folder (DIR/frames, or DIR itself):
the frames the recording labels as pushing (from the tool coming down to it leaving the sand,
as the paper's people labelled theirs; --all-frames for all), tool detection, [1 2 1] smoothing, breakpoints where the tool stops (< 1 px/image) or turns,
one set per motion, the ROI of |I_in - I_fin|, N = 10 contour samples per image, all pairs
with tool motion > tau_u = 5 px and contour change > tau_x = 3 px. The triplets are appended
to the dataset folder --out in the human data's format (U_push_contours_V3.txt,
Y_push_V3.txt). The last line printed is JSON.";

/// Arguments of `sandservo demos`.
#[derive(Debug, clap::Args)]
#[command(after_help = AFTER_HELP)]
pub struct Args {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// `sandservo demos` subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Record synthetic demonstrations in the simulator.
    Record {
        /// Built-in scene name or path to a scene TOML file.
        scene: String,
        /// Pushes to record.
        #[arg(long, default_value_t = DemoConfig::default().pushes)]
        pushes: usize,
        /// Seed of the sand's packing, the camera noise and the demonstrator's draws
        /// (default: the scene's).
        #[arg(long)]
        seed: Option<u64>,
        /// Output folder (frames/ and demo.json).
        #[arg(long)]
        out: PathBuf,
        /// Replace a recording already in the folder.
        #[arg(long)]
        overwrite: bool,
    },
    /// Extract push triplets from a recorded frame sequence.
    Extract {
        /// A recording folder (its frames/) or a folder of PNG frames.
        frames: PathBuf,
        /// Dataset folder the triplets are appended to.
        #[arg(long)]
        out: PathBuf,
        /// Controller parameters as JSON (any subset of `Params`).
        #[arg(long, value_name = "FILE")]
        params: Option<PathBuf>,
        /// Also write the sets (frames, ROI, contours, triplets) and the tool track as JSON.
        #[arg(long, value_name = "FILE.json")]
        report: Option<PathBuf>,
        /// Use every frame, not only those the recording labels "pushing".
        #[arg(long)]
        all_frames: bool,
    },
}

/// Runs the subcommand.
pub fn run(args: &Args) -> Result<()> {
    match &args.command {
        Command::Record {
            scene,
            pushes,
            seed,
            out,
            overwrite,
        } => record_demos(scene, *pushes, *seed, out, *overwrite),
        Command::Extract {
            frames,
            out,
            params,
            report,
            all_frames,
        } => extract_triplets(
            frames,
            out,
            params.as_deref(),
            report.as_deref(),
            *all_frames,
        ),
    }
}

fn write_png(path: &Path, image: &image::RgbImage) -> Result<()> {
    let file = std::fs::File::create(path).with_context(|| format!("{}", path.display()))?;
    PngEncoder::new_with_quality(BufWriter::new(file), CompressionType::Fast, FilterType::Sub)
        .write_image(
            image.as_raw(),
            image.width(),
            image.height(),
            image::ExtendedColorType::Rgb8,
        )
        .with_context(|| format!("{}", path.display()))
}

fn record_demos(
    scene_name: &str,
    pushes: usize,
    seed: Option<u64>,
    out: &Path,
    overwrite: bool,
) -> Result<()> {
    let t0 = Instant::now();
    let mut scene =
        sandservo::beds::load(scene_name).with_context(|| format!("scene `{scene_name}`"))?;
    if let Some(s) = seed {
        scene.seed = s;
    }
    let config = DemoConfig {
        pushes,
        ..DemoConfig::default()
    };
    config
        .validate()
        .map_err(anyhow::Error::msg)
        .context("--pushes")?;
    let frames_dir = out.join("frames");
    // One writer, and only a recording's own files (the rule of every folder the tool
    // writes): a `frames/` the user made is never deleted.
    let _lock = sandservo::controller::shaping::open_command_folder(out, "demos")
        .with_context(|| format!("--out {}", out.display()))?;
    if out.join("demo.json").exists() || frames_dir.exists() {
        if !overwrite {
            bail!(
                "{} holds a recording (pass --overwrite to replace it)",
                out.display()
            );
        }
        if frames_dir.exists() {
            std::fs::remove_dir_all(&frames_dir)
                .with_context(|| format!("removing {}", frames_dir.display()))?;
        }
    }
    sandservo::controller::shaping::claim(&frames_dir)?;
    std::fs::create_dir_all(&frames_dir)
        .with_context(|| format!("creating {}", frames_dir.display()))?;
    set_opencv_threads(1)?;
    eprintln!("building scene `{}` (settling the sand) ...", scene.name);
    let mut sink = |i: u64, frame: &sandservo::controller::plant::CameraFrame| {
        write_png(&frames_dir.join(format!("{i:06}.png")), &frame.image).map_err(|e| {
            sandservo::controller::ControllerError::Io {
                path: frames_dir.display().to_string(),
                message: format!("{e:#}"),
            }
        })
    };
    let rec = record_scene(&scene, &config, &mut sink)
        .with_context(|| format!("recording demonstrations on `{}`", scene.name))?;
    let frames = rec.frames;
    write_atomic(
        &out.join("demo.json"),
        serde_json::to_string_pretty(&rec)?.as_bytes(),
    )?;
    println!(
        "recorded {} pushes, {frames} frames in {:.1} s to {}",
        rec.pushes.len(),
        t0.elapsed().as_secs_f64(),
        out.display()
    );
    println!(
        "{}",
        json!({"pushes": rec.pushes.len(), "frames": frames, "wall_secs": t0.elapsed().as_secs_f64()})
    );
    Ok(())
}

fn extract_triplets(
    frames: &Path,
    out: &Path,
    params: Option<&Path>,
    report: Option<&Path>,
    all_frames: bool,
) -> Result<()> {
    let t0 = Instant::now();
    let params = super::read_params(params)?;
    let dir = if frames.join("frames").is_dir() {
        frames.join("frames")
    } else {
        frames.to_path_buf()
    };
    let source = FolderFrames::open(&dir)?;
    if source.files().is_empty() {
        bail!("{}: no PNG frames", dir.display());
    }
    // The recorded scene's workspace polygon, when the folder says which scene it is.
    let demo: Option<DemoRecord> = std::fs::read_to_string(frames.join("demo.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let workspace = match demo.as_ref().and_then(|d| Scene::load(&d.scene).ok()) {
        Some(scene) => Workspace::polygon(scene.workspace_px.clone())?,
        None => Workspace::whole_image(),
    };
    let vision = Vision::new(params, workspace).context("vision")?;
    // The recording's "pushing" labels, as the paper's people labelled their images, unless
    // --all-frames.
    let labels: Option<Vec<[u64; 2]>> = demo
        .as_ref()
        .filter(|_| !all_frames)
        .map(|d| d.pushes.iter().map(|p| p.labelled_frames).collect());
    let keep = |i: usize| {
        labels
            .as_ref()
            .is_none_or(|l| l.iter().any(|r| (r[0]..=r[1]).contains(&(i as u64))))
    };
    let found = extract(&vision, &source, Some(&keep))
        .with_context(|| format!("extracting {}", dir.display()))?;
    append_dir(out, &found.triplets)?;
    if let Some(path) = report {
        let json = json!({"sets": found.sets, "track": found.track});
        write_atomic(path, serde_json::to_string(&json)?.as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
    }
    // Against the demonstrator's own account, when there is one: sets with triplets that
    // start in a retreat's travel (after the tool has left the sand).
    let pushing_sets = found.sets.iter().filter(|s| s.triplets > 0).count();
    println!(
        "{} frames, tool in {}, {} sets ({} with triplets): {} triplets appended to {} in {:.1} s",
        found.frames,
        found.track.len(),
        found.sets.len(),
        pushing_sets,
        found.triplets.actions.len(),
        out.display(),
        t0.elapsed().as_secs_f64()
    );
    let in_retreats = demo.as_ref().map(|d| {
        found
            .sets
            .iter()
            .filter(|s| s.triplets > 0)
            .filter(|s| {
                d.pushes.iter().any(|p| {
                    let f = s.frames[0] as u64;
                    f > p.labelled_frames[1] && f <= p.retreat_frames[1]
                })
            })
            .count()
    });
    println!(
        "{}",
        json!({
            "frames": found.frames,
            "tool_detected": found.track.len(),
            "sets": found.sets.len(),
            "sets_with_triplets": pushing_sets,
            "sets_with_triplets_in_retreats": in_retreats,
            "triplets": found.triplets.actions.len(),
        })
    );
    Ok(())
}
