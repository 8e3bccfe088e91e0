//! `sandservo-arm SCENE --arm ARM.toml --desired PNG`: the shaping loop on the real arm, built
//! without the simulator (`cargo build -p sandservo-controller --no-default-features
//! --features kinova`: neither rapier3d nor wgpu). The same loop as `sandservo run --arm`;
//! the folder it writes (`summary.json`, `events.jsonl`, the images) is a run folder, whose
//! report `sandservo report DIR` makes on any machine.

use std::error::Error;
use std::path::PathBuf;

use clap::Parser;
use sandservo_controller::Params;
use sandservo_controller::plant::arm_config::ArmConfig;
use sandservo_controller::plant::interrupt::{StopRequest, interruptible};
use sandservo_controller::plant::kinova::KinovaPlant;
use sandservo_controller::shaping::{
    ExistingOutput, FolderRecorder, OutputFolder, RunOptions, Shaper, StopRule,
    prepare_output_folder,
};
use sandservo_scenes::{PushStrategy, Scene, TerminationRule};

/// Runs one shaping experiment on the arm.
#[derive(Debug, Parser)]
#[command(version)]
struct Args {
    /// The scene: protocol, workspace (a built-in name or a file).
    scene: String,
    /// The arm file (plant, ROS names, calibration, safety limits).
    #[arg(long, value_name = "ARM.toml")]
    arm: PathBuf,
    /// The desired image `I*` (PNG), unless the scene's target is an image.
    #[arg(long, value_name = "PNG")]
    desired: Option<PathBuf>,
    /// Push strategy (the learned one needs the `sandservo` binary, which links the network).
    #[arg(long, value_enum)]
    strategy: Option<PushStrategy>,
    /// Termination rule.
    #[arg(long, value_enum)]
    termination: Option<TerminationRule>,
    /// Iteration budget `K`.
    #[arg(long)]
    max_iters: Option<u32>,
    /// The controller's random choices.
    #[arg(long)]
    seed: Option<u64>,
    /// Controller parameters as JSON (any subset of `Params`).
    #[arg(long, value_name = "FILE")]
    params: Option<PathBuf>,
    /// Output folder (must be empty or absent).
    #[arg(long, default_value = "runs/arm")]
    out: PathBuf,
}

fn main() {
    if let Err(e) = run(&Args::parse()) {
        let mut message = format!("error: {e}");
        let mut source = e.source();
        while let Some(s) = source {
            message.push_str(&format!("\n  caused by: {s}"));
            source = s.source();
        }
        eprintln!("{message}");
        std::process::exit(1);
    }
}

fn run(args: &Args) -> Result<(), Box<dyn Error>> {
    let arm = ArmConfig::from_path(&args.arm)?;
    let mut scene = Scene::load(&args.scene)?;
    let mut params: Params = match &args.params {
        Some(path) => serde_json::from_str(&std::fs::read_to_string(path)?)
            .map_err(|e| format!("params file {}: {e}", path.display()))?,
        None => Params::default(),
    };
    if args.strategy == Some(PushStrategy::Learned) {
        return Err(
            "the learned strategy needs the `sandservo` binary (it links the network)".into(),
        );
    }
    arm.calibrate(&mut scene, &mut params);
    let desired = ArmConfig::desired_image(args.desired.as_deref(), &scene)?;
    let options = RunOptions {
        strategy: args.strategy,
        seed: args.seed,
        max_iterations: args.max_iters,
        termination: args.termination,
        ..RunOptions::default()
    };
    let stop = StopRequest::new();
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register_usize(signal, stop.cell(), signal as usize)?;
    }
    let mut shaper = Shaper::from_scene(&scene, params, &options)?.with_stop_request(stop.clone());
    shaper.check_ready()?;
    let mut folder = match prepare_output_folder(&args.out, ExistingOutput::Refuse)? {
        OutputFolder::Ready(folder) => folder,
        OutputFolder::Finished { .. } => {
            return Err(format!("{} holds a finished run", args.out.display()).into());
        }
    };
    let mut plant = interruptible(KinovaPlant::connect(arm)?, stop.clone());
    folder.clear()?;
    let mut recorder = FolderRecorder::create(&args.out)?;
    let summary = shaper.run(&mut plant, &desired, &mut recorder)?;
    folder.finish()?;
    let errors: Vec<String> = summary.errors.iter().map(|e| format!("{e:.3}")).collect();
    println!("e_k: {}", errors.join(" "));
    println!(
        "termination: {:?} at k = {} ({})",
        summary.termination.rule, summary.termination.k, summary.termination.detail
    );
    println!("output: {}", args.out.display());
    match summary.termination.rule {
        StopRule::Aborted => Err(format!("run aborted: {}", summary.termination.detail).into()),
        StopRule::Interrupted => Err("interrupted: arm stopped".into()),
        _ => Ok(()),
    }
}
