//! `sandservo vision IMAGE [--desired IMAGE] --json`.

use anyhow::{Result, bail};
use std::path::PathBuf;

/// Arguments of `sandservo vision`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Current image `I_k` (PNG).
    pub image: PathBuf,
}

/// Runs the vision pipeline.
pub fn run(args: &Args) -> Result<()> {
    bail!(
        "`vision {}` needs the vision module (issue 5), not built yet",
        args.image.display()
    )
}
