//! `sandservo-sim-driver SCENE --arm ARM.toml`: the simulator behind the Kinova driver's ROS
//! interface (feature `kinova`), so that `sandservo run --arm` runs the identical controller
//! over real ROS. Prints `ready` once it serves; SIGINT/SIGTERM stop it and write the bag.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Parser;
use sandservo::controller::plant::arm_config::ArmConfig;
use sandservo::controller::plant::interrupt::StopRequest;
use sandservo::sim_driver::{DriverOptions, serve};

/// The simulator behind kinova-ros's topics and service.
#[derive(Debug, Parser)]
#[command(version)]
struct Args {
    /// The scene whose world is simulated (a built-in name or a file).
    scene: String,
    /// The arm file: robot name (the driver's topics), ROS master, camera topic.
    #[arg(long, value_name = "ARM.toml")]
    arm: PathBuf,
    /// The sand's packing and the camera noise (default: the scene's seed).
    #[arg(long)]
    seed: Option<u64>,
    /// Write the desired image `I*` here before serving.
    #[arg(long, value_name = "PNG")]
    desired_out: Option<PathBuf>,
    /// Write every velocity message received, with its arrival time, here on exit (JSON).
    #[arg(long, value_name = "JSON")]
    bag: Option<PathBuf>,
    /// The camera stops publishing once the tool first goes below this height, m.
    #[arg(long, value_name = "M")]
    camera_dies_below_m: Option<f64>,
}

fn main() -> Result<()> {
    let args = Args::parse();
    let arm = ArmConfig::from_path(&args.arm)?;
    let mut scene =
        sandservo::beds::load(&args.scene).with_context(|| format!("scene `{}`", args.scene))?;
    if let Some(seed) = args.seed {
        scene.seed = seed;
    }
    if let Some(h) = args.camera_dies_below_m
        && !h.is_finite()
    {
        anyhow::bail!("--camera-dies-below-m {h} must be finite");
    }
    let stop = StopRequest::new();
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register_usize(signal, stop.cell(), signal as usize)
            .context("signal handler")?;
    }
    let bag = serve(
        &DriverOptions {
            scene,
            arm,
            desired_out: args.desired_out,
            bag_out: args.bag,
            camera_dies_below_m: args.camera_dies_below_m,
        },
        &stop,
    )?;
    eprintln!(
        "served {:.1} s ({:.1} s simulated); {} velocity messages received",
        bag.wall_s,
        bag.sim_s,
        bag.messages.len() as u64 + bag.dropped
    );
    Ok(())
}
