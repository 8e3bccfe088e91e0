//! `sandservo dataset`: the push dataset's statistics.

use std::path::PathBuf;

use anyhow::{Context, Result};
use sandservo::controller::Params;
use sandservo::controller::dataset::stats::dataset_stats;
use sandservo::controller::dataset::triplets::{read_actions, read_contours};
use sandservo::scenes::real_data;

const AFTER_HELP: &str = "\
stats reads a dataset folder in the paper's text format (U_push_contours_V3.txt: 4N numbers per
line, the contour before and after the push, N = params' contour.samples = 10; Y_push_V3.txt:
u_S v_S u_E v_E per line; default: the human dataset in $SANDSERVO_REAL_DATA/triplets) and
prints mu and sigma of d (the mean matched distance between the two contours, with the
minimum-sum matching and with the samples paired by rank in v) and of Delta v (the height of
their bounding box): the paper's mu(d) = 42 +- 10 px and mu(Delta v) = 100 +- 22 px set the
push policy's defaults (params push.mean_distance_px, push.mean_height_px). The last line is
the JSON of the figures; --out also writes it to a file.";

/// Arguments of `sandservo dataset`.
#[derive(Debug, clap::Args)]
#[command(after_help = AFTER_HELP)]
pub struct Args {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// `sandservo dataset` subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// mu and sigma of d and of Delta v over a dataset.
    Stats {
        /// Dataset folder (default: `$SANDSERVO_REAL_DATA/triplets`).
        #[arg(long)]
        data: Option<PathBuf>,
        /// Also write the figures as JSON to this file.
        #[arg(long, value_name = "FILE.json")]
        out: Option<PathBuf>,
    },
}

/// Runs the subcommand.
pub fn run(args: &Args) -> Result<()> {
    match &args.command {
        Command::Stats { data, out } => {
            let dir = match data {
                Some(d) => d.clone(),
                None => real_data::dir()
                    .context("the human dataset (set SANDSERVO_REAL_DATA or pass --data)")?
                    .join("triplets"),
            };
            let n = Params::default().contour.samples;
            let pairs = read_contours(&dir.join("U_push_contours_V3.txt"), n)?;
            let actions_path = dir.join("Y_push_V3.txt");
            let actions = if actions_path.exists() {
                read_actions(&actions_path)?
            } else {
                Vec::new()
            };
            if !actions.is_empty() && actions.len() != pairs.len() {
                anyhow::bail!(
                    "{}: {} actions for {} triplets (one line each)",
                    actions_path.display(),
                    actions.len(),
                    pairs.len()
                );
            }
            let s = dataset_stats(&pairs, &actions)
                .with_context(|| format!("dataset {}", dir.display()))?;
            println!("dataset {}: {} triplets", dir.display(), s.triplets);
            println!(
                "d, minimum-sum matching: {:.1} +- {:.1} px; paired by rank in v: {:.1} +- {:.1} px \
                 (paper: 42 +- 10)",
                s.d_matched_px.mean, s.d_matched_px.std, s.d_by_v_px.mean, s.d_by_v_px.std
            );
            println!(
                "Delta v: {:.1} +- {:.1} px (paper: 100 +- 22)",
                s.dv_px.mean, s.dv_px.std
            );
            if let Some(p) = s.shortest_push_px {
                println!("shortest push |E - S|: {p:.1} px (tau_u = 5 px)");
            }
            let json = serde_json::to_string(&s)?;
            if let Some(path) = out {
                sandservo::controller::shaping::write_atomic(path, json.as_bytes())
                    .with_context(|| format!("writing {}", path.display()))?;
            }
            println!("{json}");
            Ok(())
        }
    }
}
