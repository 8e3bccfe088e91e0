//! One module per subcommand; each has an `Args` (clap) and a `run`.

use std::path::Path;

use anyhow::{Context, Result};
use sandservo::controller::Params;
use sandservo::scenes::{MAX_SCENE_FILE_BYTES, read_text_capped};

pub mod bench_policies;
pub mod dataset;
pub mod demos;
pub mod realism;
pub mod render;
pub mod report;
pub mod run;
pub mod scenes;
pub mod suite;
pub mod sweep;
pub mod train;
pub mod vision;

/// The controller parameters of `--params FILE` (JSON, any subset of `Params`; at most
/// [`MAX_SCENE_FILE_BYTES`]), or the defaults.
pub fn read_params(path: Option<&Path>) -> Result<Params> {
    let Some(path) = path else {
        return Ok(Params::default());
    };
    let text = read_text_capped(path, MAX_SCENE_FILE_BYTES)
        .map_err(anyhow::Error::msg)
        .with_context(|| format!("reading params {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("params file {}", path.display()))
}
