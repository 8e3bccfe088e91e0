//! `sandservo`: run shaping experiments, look at scenes, inspect vision, benchmark.

use anyhow::Result;
use clap::{Parser, Subcommand};

mod cli;

/// Vision-based shaping of kinetic sand (Cherubini et al.): simulator, controller, experiments.
#[derive(Debug, Parser)]
#[command(name = "sandservo", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// List the built-in scenes.
    Scenes(cli::scenes::Args),
    /// Render a scene's settled initial state (or its desired image) to PNG.
    Render(cli::render::Args),
    /// Run the vision pipeline on an image (and a desired image) and print JSON.
    Vision(cli::vision::Args),
    /// Run one shaping experiment in the simulator and write its output folder.
    Run(cli::run::Args),
    /// Compare the simulated camera with the real one: look statistics and the image error's
    /// scale, and a side-by-side picture.
    Realism(cli::realism::Args),
    /// The push dataset: its statistics.
    Dataset(cli::dataset::Args),
    /// Train the learned push strategy's network on push datasets.
    Train(cli::train::Args),
    /// Synthetic demonstrations: record them in the simulator, extract push triplets.
    Demos(cli::demos::Args),
    /// (Re)write a run folder's report (report.html, its charts and image strip).
    Report(cli::report::Args),
    /// Push strategies against each other on scenes over seeds, in parallel: a table.
    BenchPolicies(cli::bench_policies::Args),
    /// The paper's experiments in one command, with the suite report.
    Suite(cli::suite::Args),
    /// Parameter sweeps: local on all cores, sharded, on Slurm; resumable; merged.
    Sweep(cli::sweep::Args),
    /// Real pushes replayed in the simulator, scored against the real after-contours;
    /// the sand calibrated on them.
    Pushes(cli::pushes::Args),
    /// The set-up cache on disk: list, size, clear.
    Cache(cli::cache::Args),
}

fn main() -> Result<()> {
    // A long settling or action says where it stands (at most every 5 s, only when slow).
    sandservo::sim::watch::set_progress_hook(|p| {
        let resident = p.resident_bytes.map_or(String::new(), |b| {
            format!(", {:.2} GiB resident", b as f64 / f64::from(1u32 << 30))
        });
        eprintln!(
            "  {}: {:.2} of {:.2} s simulated, {} grains{resident}, {:.0} s so far",
            p.phase,
            p.done_s,
            p.of_s,
            p.grains,
            p.wall.as_secs_f64()
        );
    });
    let cli = Cli::parse();
    match cli.command {
        Command::Scenes(args) => cli::scenes::run(&args),
        Command::Render(args) => cli::render::run(&args),
        Command::Vision(args) => cli::vision::run(&args),
        Command::Run(args) => cli::run::run(&args),
        Command::Realism(args) => cli::realism::run(&args),
        Command::Dataset(args) => cli::dataset::run(&args),
        Command::Train(args) => cli::train::run(&args),
        Command::Demos(args) => cli::demos::run(&args),
        Command::Report(args) => cli::report::run(&args),
        Command::BenchPolicies(args) => cli::bench_policies::run(&args),
        Command::Suite(args) => cli::suite::run(&args),
        Command::Sweep(args) => cli::sweep::run(&args),
        Command::Pushes(args) => cli::pushes::run(&args),
        Command::Cache(args) => cli::cache::run(&args),
    }
}
