//! `sandservo run SCENE`: one whole shaping experiment in the simulator, written to a folder.

use anyhow::{Context, Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
use sandservo::controller::plant::arm_config::ArmConfig;
use sandservo::controller::plant::interrupt::StopRequest;
use sandservo::controller::policy::Orientation;
use sandservo::controller::set_opencv_threads;
use sandservo::controller::shaping::{
    ExistingOutput, OutputFolder, RunOptions, RunSummary, StopRule, prepare_output_folder,
};
use sandservo::experiment::{Experiment, Outcome, folder_name};
use sandservo::scenes::{PushStrategy, Selection, TerminationRule};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

const AFTER_HELP: &str = "\
Builds the scene's world (settled initial sand), makes the desired image I* (scripted targets:
the scene's actions applied to the same initial state), then runs the paper's loop: observe I_k
with the tool at H, e_k = 1 - NMI(I_k, I*), stop by the termination rule, choose and execute a
push or tap by visual servoing. Everything the controller sees is rendered images and the tool
height; ground truth is used only for truth.json.

Output folder (--out, default runs/SCENE-sSEED):
  summary.json   scene, strategy, seed, errors (e_1..e_K), actions, termination, wall_secs,
                 sim_secs, per-iteration records (ROIs, contours, timings), config, params
  events.jsonl   one JSON event per line
  desired.png    I*
  iter_XXX.png   I_k for k = 1, 2, ...
  truth.json     ground truth (metrics only): sand-mask IoU with the desired state before,
                 after and at each I_k, heightmap RMS error at each I_k, grains lost, wall
                 time in physics and rendering
  report.html    the page to open: the image strip with each action drawn, e_k and the ground
                 truth against k, the actions with their times (report_*.png beside it, the
                 plotted numbers in report_data.json)
  .sandservo-files  the names this run wrote (only these are ever replaced or deleted: a
                 folder holding anything else is refused, whatever the flag)
  .lock          held while a command writes the folder (a second one is refused)
  .finished      written last: without it the run did not finish (--resume reruns it)";

#[derive(Debug, clap::Args)]
#[command(after_help = AFTER_HELP)]
pub struct Args {
    /// Built-in scene name or path to a scene TOML file.
    pub scene: String,
    /// Push strategy (default: the scene's).
    #[arg(long, value_enum)]
    pub strategy: Option<PushStrategy>,
    /// Action-type selection (default: the scene's).
    #[arg(long, value_enum)]
    pub select: Option<Selection>,
    /// Weight alpha of the automatic selection.
    #[arg(long)]
    pub alpha: Option<f64>,
    /// Control the tool's yaw on pushes (the paper's Discussion): `--orientation` alone turns
    /// it along each push, `--orientation=normals` from the contour normals (default: the
    /// params' choice, none).
    #[arg(
        long,
        value_enum,
        num_args = 0..=1,
        require_equals = true,
        default_missing_value = "along-push",
        value_name = "MODE"
    )]
    pub orientation: Option<Orientation>,
    /// Seed of the run (default: the scene's): the initial sand's packing, the camera's noise
    /// and the controller's random choices.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Iteration budget K (default: the scene's).
    #[arg(long)]
    pub max_iters: Option<u32>,
    /// Termination rule (default: the scene's).
    #[arg(long, value_enum)]
    pub termination: Option<TerminationRule>,
    /// Keep going after the termination rule fires (the paper's dashed curves).
    #[arg(long)]
    pub keep_going: bool,
    /// Controller parameters as JSON (any subset of `Params`).
    #[arg(long, value_name = "FILE")]
    pub params: Option<PathBuf>,
    /// The learned strategy's network (`MODEL.safetensors` with `MODEL.json` beside it;
    /// default: the shipped model, trained on synthetic demonstrations). Loaded and checked
    /// before any sand is built.
    #[arg(long, value_name = "MODEL.safetensors")]
    pub model: Option<PathBuf>,
    /// Self-learning: append the push triplets of this run's own frames (the paper's
    /// extraction, on the frames taken while the tool is low) to this dataset folder.
    #[arg(long, value_name = "DATASET")]
    pub collect: Option<PathBuf>,
    /// Run on the real arm described by this arm file (`config/arm/m1n6s200.toml`: plant, ROS
    /// names, calibration, safety limits) instead of the simulator. Checked before anything
    /// else; a build without the arm's cargo feature refuses it.
    #[arg(long, value_name = "ARM.toml")]
    pub arm: Option<PathBuf>,
    /// With `--arm`: the desired image `I*` (PNG, the camera's size), when the scene's target
    /// is scripted (a script needs the simulator).
    #[arg(long, value_name = "PNG")]
    pub desired: Option<PathBuf>,
    /// Output folder (default `runs/SCENE-sSEED`, the scene name sanitised). A folder that
    /// already holds files is refused unless `--overwrite` or `--resume`.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Replace the run already in the output folder, whole.
    #[arg(long, conflicts_with = "resume")]
    pub overwrite: bool,
    /// If the output folder holds a finished run, say so and do nothing (sweeps can rerun
    /// safely); an interrupted or aborted one is replaced.
    #[arg(long)]
    pub resume: bool,
    /// Make the set-up afresh, without reading or writing the set-up cache
    /// (`sandservo cache`).
    #[arg(long)]
    pub no_cache: bool,
}

/// The exit status of a run stopped by `signal` (the shell's convention, 128 + signal).
fn interrupted_status(signal: usize) -> i32 {
    128 + i32::try_from(signal).unwrap_or(0)
}

/// Ctrl-C and SIGTERM: before the run starts, the first one exits at once (nothing is written
/// yet); once it runs, the first one asks the run to stop cleanly (`stop`) and a second one
/// exits at once. Returns the flag that arms the immediate exit.
fn install_signal_handlers(stop: &StopRequest) -> Result<Arc<AtomicBool>> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let immediate = Arc::new(AtomicBool::new(true));
    for signal in [SIGINT, SIGTERM] {
        // The immediate exit must be registered first: it sees the flag as it was before
        // this signal's own handler arms it.
        signal_hook::flag::register_conditional_shutdown(
            signal,
            interrupted_status(signal as usize),
            Arc::clone(&immediate),
        )
        .context("installing the signal handlers")?;
        signal_hook::flag::register_usize(signal, stop.cell(), signal as usize)
            .context("installing the signal handlers")?;
        signal_hook::flag::register(signal, Arc::clone(&immediate))
            .context("installing the signal handlers")?;
    }
    Ok(immediate)
}

/// Runs the experiment.
pub fn run(args: &Args) -> Result<()> {
    let t0 = Instant::now();
    let arm = match &args.arm {
        Some(path) => {
            let arm = ArmConfig::from_path(path)?;
            arm.require_build()
                .with_context(|| format!("--arm {}", path.display()))?;
            Some(arm)
        }
        None => None,
    };
    if args.desired.is_some() && arm.is_none() {
        bail!("--desired is for --arm runs: in the simulator the scene makes I*");
    }
    let mut scene =
        sandservo::beds::load(&args.scene).with_context(|| format!("scene `{}`", args.scene))?;
    if let Some(seed) = args.seed {
        scene.seed = seed;
    }
    // A flag gets the same checks as the scene field it overrides.
    if let Some(alpha) = args.alpha {
        scene.protocol.alpha = alpha;
    }
    if let Some(k) = args.max_iters {
        scene.protocol.max_iterations = k;
    }
    scene
        .validate(std::path::Path::new(&format!("--flags for {}", args.scene)))
        .context("run flags")?;
    let mut params = super::read_params(args.params.as_deref())?;
    if let Some(arm) = &arm {
        arm.calibrate(&mut scene, &mut params);
    }
    // One experiment per core: OpenCV on the calling thread.
    set_opencv_threads(1)?;
    let options = RunOptions {
        strategy: args.strategy,
        select: args.select,
        alpha: args.alpha,
        orientation: args.orientation,
        seed: args.seed,
        max_iterations: args.max_iters,
        termination: args.termination,
        target_error: None,
        keep_going: args.keep_going,
    };
    let seed = options.seed.unwrap_or(scene.seed);
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("runs/{}-s{seed}", folder_name(&scene.name))));
    let stop = StopRequest::new();
    let immediate_exit = install_signal_handlers(&stop)?;
    let experiment = Experiment {
        scene,
        params,
        options,
        model: args.model.clone(),
        collect: args.collect.clone(),
        out: out.clone(),
        cache: if arm.is_some() {
            None
        } else {
            super::disk_cache(args.no_cache)?
        },
    };
    let scene_name = experiment.scene.name.clone();
    // Everything that does not need the sand is checked before the sand is built.
    let checked = experiment.check(&stop)?;
    let existing = if args.overwrite {
        ExistingOutput::Overwrite
    } else if args.resume {
        ExistingOutput::Resume
    } else {
        ExistingOutput::Refuse
    };
    let folder = match prepare_output_folder(&out, existing).context("output folder")? {
        OutputFolder::Ready(folder) => folder,
        OutputFolder::Finished { rule, k } => {
            let (summary, _) = sandservo::report::read_run(&out)?;
            checked.check_finished(&summary)?;
            println!(
                "{} holds a finished run ({rule:?} at k = {k}): nothing to do (--overwrite \
                 reruns it)",
                out.display()
            );
            return Ok(());
        }
    };
    if let Some(arm) = arm {
        immediate_exit.store(false, Ordering::SeqCst);
        return run_on_arm(checked, arm, args, &stop, folder);
    }

    eprintln!("building scene `{scene_name}` (settling the sand, making I*) ...");
    let built = match checked.build(&stop) {
        Ok(built) => built,
        Err(e) => {
            // A failed set-up leaves the folder as it was (an earlier run whole).
            folder.abandon();
            return Err(e);
        }
    };
    let setup_wall_secs = t0.elapsed().as_secs_f64();
    if built.setup_source() == sandservo::experiment::SetupSource::Cache {
        eprintln!(
            "set-up read from the cache ({:.1} s; --no-cache makes it afresh)",
            built.setup_wall_secs()
        );
    }
    if let Some(signal) = stop.requested() {
        // Stopped during the set-up: nothing was written (an earlier run is kept whole).
        eprintln!("interrupted (signal {signal}) during the set-up: nothing written");
        folder.abandon();
        std::process::exit(interrupted_status(signal));
    }
    // From here a first signal stops the run cleanly; a second exits at once.
    immediate_exit.store(false, Ordering::SeqCst);

    let bar = ProgressBar::new(u64::from(built.max_iterations()) + 1);
    bar.set_style(
        ProgressStyle::with_template("{spinner} iteration {pos}/{len} {msg} [{elapsed}]")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    eprintln!(
        "{} grains; running (output in {}) ...",
        built.grains(),
        out.display()
    );
    let outcome = built.run(folder, &mut |record| {
        bar.set_message(format!("e_{} = {:.3}", record.k, record.error));
        bar.inc(1);
    });
    bar.finish_and_clear();
    let Outcome {
        summary,
        truth,
        report,
        collected_triplets,
    } = outcome?;
    if let Some(dir) = &args.collect {
        println!(
            "collected {collected_triplets} triplets into {}",
            dir.display()
        );
    }
    if summary.termination.rule == StopRule::Interrupted {
        let signal = stop.requested().unwrap_or(0);
        eprintln!(
            "interrupted (signal {signal}) at k = {}: arm stopped; kept {} (summary.json with \
             {} iteration(s), events.jsonl, truth.json, iter_001..{:03}.png, report.html)",
            summary.termination.k,
            out.display(),
            summary.iterations.len(),
            summary.iterations.len()
        );
        std::process::exit(interrupted_status(signal));
    }

    if let Some(signal) = stop.requested() {
        // The signal came after the loop had ended (while the report was written): the run
        // is whole, but the caller asked to stop and is told so.
        print_trajectory(&summary);
        eprintln!(
            "interrupted (signal {signal}) after the loop ended: the run is finished and all \
             its files are in {}",
            out.display()
        );
        std::process::exit(interrupted_status(signal));
    }
    print_trajectory(&summary);
    if let (Some(a), Some(b)) = (truth.iou_initial, truth.iou_final) {
        println!("ground-truth sand-mask IoU with the desired state: {a:.3} -> {b:.3}");
        let per: Vec<String> = truth
            .iou_per_iteration
            .iter()
            .map(|v| format!("{v:.3}"))
            .collect();
        println!("IoU_k: {}", per.join(" "));
    }
    println!(
        "wall {:.1} s (setup {:.1} s, physics {:.1} s, rendering {:.1} s for {} frames), simulated {:.1} s",
        summary.wall_secs + setup_wall_secs,
        setup_wall_secs,
        truth.physics_wall_secs,
        truth.render_wall_secs,
        truth.frames_rendered,
        summary.sim_secs
    );
    if let Some(split) = summary.wall_split() {
        println!(
            "per iteration (wall, median of {}): {split}",
            split.iterations
        );
    }
    println!("output: {}", out.display());
    println!(
        "  summary.json, events.jsonl, desired.png, iter_XXX.png (I_k), truth.json, {} \
         (with its charts, image strip and {})",
        report.html.display(),
        sandservo::report::REPORT_DATA
    );
    if summary.termination.rule == StopRule::Aborted {
        bail!("run aborted: {}", summary.termination.detail);
    }
    Ok(())
}

/// The run's scene, strategy and seed, its `e_k` and how it ended.
fn print_trajectory(summary: &RunSummary) {
    let errors: Vec<String> = summary.errors.iter().map(|e| format!("{e:.3}")).collect();
    println!(
        "scene {} strategy {:?} seed {}",
        summary.scene, summary.strategy, summary.seed
    );
    println!("e_k: {}", errors.join(" "));
    println!(
        "termination: {:?} at k = {} ({})",
        summary.termination.rule, summary.termination.k, summary.termination.detail
    );
}

/// The run on the real arm: the desired image from `--desired` (or the scene's image
/// target), then the loop, then its summary.
#[cfg(feature = "kinova")]
fn run_on_arm(
    checked: sandservo::experiment::Checked,
    arm: ArmConfig,
    args: &Args,
    stop: &StopRequest,
    folder: sandservo::controller::shaping::PreparedRun,
) -> Result<()> {
    let out = folder.dir().to_path_buf();
    let desired =
        match ArmConfig::desired_image(args.desired.as_deref(), &checked.experiment().scene) {
            Ok(d) => d,
            Err(e) => {
                folder.abandon();
                return Err(e.into());
            }
        };
    eprintln!(
        "running on {} ({}, master {}) ...",
        arm.robot_name,
        if arm.dry_run { "dry run" } else { "live" },
        arm.ros.master_uri
    );
    let summary = checked.run_on_arm(arm, &desired, stop, folder, &mut |record| {
        eprintln!("e_{} = {:.3}", record.k, record.error);
    })?;
    print_trajectory(&summary);
    println!("output: {}", out.display());
    match summary.termination.rule {
        StopRule::Aborted => bail!("run aborted: {}", summary.termination.detail),
        StopRule::Interrupted => {
            let signal = stop.requested().unwrap_or(0);
            eprintln!("interrupted (signal {signal}): arm stopped");
            std::process::exit(interrupted_status(signal));
        }
        _ => Ok(()),
    }
}

/// Without the `kinova` feature [`ArmConfig::require_build`] has refused every arm file.
#[cfg(not(feature = "kinova"))]
#[allow(clippy::needless_pass_by_value)] // the signature of the `kinova` build's
fn run_on_arm(
    _checked: sandservo::experiment::Checked,
    arm: ArmConfig,
    _args: &Args,
    _stop: &StopRequest,
    folder: sandservo::controller::shaping::PreparedRun,
) -> Result<()> {
    folder.abandon();
    Ok(arm.require_build()?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[test]
    fn scene_names_become_folder_names_inside_runs() {
        assert_eq!(folder_name("push_c"), "push_c");
        assert_eq!(folder_name("../../escaped"), "___escaped");
        assert_eq!(folder_name("/etc/passwd"), "_etc_passwd");
        assert_eq!(folder_name("..."), "scene");
        assert!(!folder_name("a/../b").contains('/'));
    }

    #[derive(Debug, clap::Parser)]
    struct Cli {
        #[command(flatten)]
        run: Args,
    }

    fn orientation(args: &[&str]) -> Option<Orientation> {
        let mut argv = vec!["run"];
        argv.extend_from_slice(args);
        Cli::try_parse_from(argv).expect("parses").run.orientation
    }

    #[test]
    fn orientation_is_a_flag_with_an_optional_mode() {
        assert_eq!(orientation(&["push_c"]), None);
        assert_eq!(
            orientation(&["push_c", "--orientation"]),
            Some(Orientation::AlongPush)
        );
        assert_eq!(
            orientation(&["push_c", "--orientation=normals"]),
            Some(Orientation::ContourNormals)
        );
        // A bare flag before the scene does not swallow it.
        let cli = Cli::try_parse_from(["run", "--orientation", "push_c"]).expect("parses");
        assert_eq!(cli.run.scene, "push_c");
        assert_eq!(cli.run.orientation, Some(Orientation::AlongPush));
        assert!(Cli::try_parse_from(["run", "push_c", "--orientation=sideways"]).is_err());
    }
}
