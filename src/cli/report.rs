//! `sandservo report`: (re)writes a run folder's report from what the run recorded.

use std::path::PathBuf;

use anyhow::{Context, Result};

/// Arguments of `sandservo report`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A run's output folder (with `summary.json`; `truth.json` and the images if present).
    pub dir: PathBuf,
}

/// Runs the subcommand.
pub fn run(args: &Args) -> Result<()> {
    let (summary, truth) = sandservo::report::read_run(&args.dir)?;
    let files = sandservo::report::write_run_report(&args.dir, &summary, truth.as_ref())
        .with_context(|| format!("writing the report in {}", args.dir.display()))?;
    println!("{}", files.html.display());
    Ok(())
}
