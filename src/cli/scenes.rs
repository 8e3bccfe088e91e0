//! `sandservo scenes`: the built-in scenes, one line each.

use anyhow::{Context, Result};
use sandservo::scenes::{Scene, builtin};

/// Arguments of `sandservo scenes`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Print each scene's full TOML instead of one line.
    #[arg(long)]
    pub full: bool,
}

/// Lists the built-in scenes.
pub fn run(args: &Args) -> Result<()> {
    for b in builtin() {
        let scene = Scene::builtin(b.name).with_context(|| format!("built-in scene {}", b.name))?;
        if args.full {
            println!("# ---- {} ----\n{}", b.name, b.toml);
        } else {
            println!("{:<14} {}", scene.name, scene.description);
        }
    }
    Ok(())
}
