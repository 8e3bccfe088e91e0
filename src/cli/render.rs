//! `sandservo render SCENE --out FILE.png`: look at a scene before running it.

use anyhow::{Result, bail};
use std::path::PathBuf;

/// Arguments of `sandservo render`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Built-in scene name or path to a scene TOML file.
    pub scene: String,
    /// Output PNG.
    #[arg(long)]
    pub out: PathBuf,
}

/// Renders the scene.
pub fn run(args: &Args) -> Result<()> {
    bail!(
        "`render {}` needs the renderer (issue 4), not built yet",
        args.scene
    )
}
