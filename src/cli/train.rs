//! `sandservo train`: the learned push strategy's network, trained on push datasets.

use std::ops::ControlFlow;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use sandservo::controller::Params;
use sandservo::controller::dataset::triplets::read_dir;
use sandservo::learn::model_file;
use sandservo::learn::{MaePx, Samples, TrainConfig, train};
use sandservo::scenes::real_data;
use serde_json::json;

const AFTER_HELP: &str = "\
Trains 4N -> 100 -> 100 -> 100 -> 4 (ReLU; N = params' contour.samples = 10) on the dataset
folders given (the paper's text format: U_push_contours_V3.txt and Y_push_V3.txt; default: the
human dataset in $SANDSERVO_REAL_DATA/triplets), as the original code did: a seeded 80/10/10
split, inputs and outputs standardised with the training set's statistics, full-batch Adam
(lr 1e-4) on the smooth-L1 loss, at most --epochs epochs, early stopping when the validation
loss has not improved for --patience epochs (the best weights are kept). --recipe tuned starts
from the testbed's settings instead (minibatches of 200, lr 1e-3, weight decay 0.05, the rate
cut to 0.3x after 200 epochs without improvement, patience 600, at most 6,000 epochs).

Writes MODEL.safetensors and MODEL.json (layers, normalisation, N, dataset hash, weights hash,
the training config and test errors). --from continues from a model (its layers and
normalisation are kept). The last line printed is JSON: test MAE per output (px), the split's
sizes, epochs run.";

/// Named training settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Recipe {
    /// The original code's: `TrainConfig::default()`.
    Paper,
    /// The testbed's: `TrainConfig::tuned()`.
    Tuned,
}

/// Arguments of `sandservo train`.
#[derive(Debug, clap::Args)]
#[command(after_help = AFTER_HELP)]
pub struct Args {
    /// Dataset folder; repeat to train on several (default: `$SANDSERVO_REAL_DATA/triplets`).
    #[arg(long, value_name = "DIR")]
    pub data: Vec<PathBuf>,
    /// The model to write (`MODEL.safetensors`; `MODEL.json` goes beside it).
    #[arg(long, value_name = "MODEL.safetensors")]
    pub out: PathBuf,
    /// Starting point of the training settings, which the flags below override: `paper`, the
    /// original code's (full-batch Adam, lr 1e-4, 25,000 epochs); `tuned`, the testbed's
    /// (minibatches, weight decay, a reduce-on-plateau schedule: better on the human data).
    #[arg(long, value_enum, default_value_t = Recipe::Paper)]
    pub recipe: Recipe,
    /// Epochs at most (original code: 25,000).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Seed of the split and of the initial weights.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Adam's learning rate (original code: 1e-4).
    #[arg(long)]
    pub lr: Option<f64>,
    /// Stop when the validation loss has not improved for this many epochs (0: never).
    #[arg(long)]
    pub patience: Option<usize>,
    /// Examples per optimiser step (default: the full batch, as the original code).
    #[arg(long)]
    pub batch_size: Option<usize>,
    /// AdamW's decoupled weight decay (default 0: Adam, as the original code).
    #[arg(long)]
    pub weight_decay: Option<f64>,
    /// Multiply the learning rate by this when the validation loss has not improved for
    /// --lr-decay-patience epochs (default 1: constant, as the original code).
    #[arg(long)]
    pub lr_decay: Option<f64>,
    /// Epochs without a better validation loss before the learning rate is reduced.
    #[arg(long)]
    pub lr_decay_patience: Option<usize>,
    /// The learning rate is never reduced below this (default 1e-6).
    #[arg(long)]
    pub min_lr: Option<f64>,
    /// Continue training from this model.
    #[arg(long, value_name = "MODEL.safetensors")]
    pub from: Option<PathBuf>,
    /// Replace an existing model file.
    #[arg(long)]
    pub overwrite: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Runs the subcommand.
pub fn run(args: &Args) -> Result<()> {
    // The model is two files: either one there is replaced only with --overwrite.
    for path in [args.out.clone(), model_file::meta_path(&args.out)] {
        if path.exists() && !args.overwrite {
            anyhow::bail!(
                "{} exists (pass --overwrite to replace the model {})",
                path.display(),
                args.out.display()
            );
        }
    }
    // The output name is checked before the minutes of training.
    if args.out.extension().and_then(|e| e.to_str()) != Some("safetensors") {
        anyhow::bail!(
            "--out {}: a model is named MODEL.safetensors (its description goes to MODEL.json)",
            args.out.display()
        );
    }
    let mut config = match args.recipe {
        Recipe::Paper => TrainConfig::default(),
        Recipe::Tuned => TrainConfig::tuned(),
    };
    if let Some(e) = args.epochs {
        config.epochs = e;
    }
    if let Some(s) = args.seed {
        config.seed = s;
    }
    if let Some(lr) = args.lr {
        config.learning_rate = lr;
    }
    if let Some(p) = args.patience {
        config.patience_epochs = p;
    }
    if args.batch_size.is_some() {
        config.batch_size = args.batch_size;
    }
    if let Some(w) = args.weight_decay {
        config.weight_decay = w;
    }
    if let Some(f) = args.lr_decay {
        config.lr_decay_factor = f;
    }
    if let Some(p) = args.lr_decay_patience {
        config.lr_decay_patience_epochs = p;
    }
    if let Some(m) = args.min_lr {
        config.min_learning_rate = m;
    }
    config.validate()?;
    let start = match &args.from {
        Some(p) => Some(model_file::load(p).context("--from")?),
        None => None,
    };
    let n = start
        .as_ref()
        .map_or(Params::default().contour.samples, |m| m.contour_samples());
    let dirs = if args.data.is_empty() {
        vec![
            real_data::dir()
                .context("the human dataset (set SANDSERVO_REAL_DATA or pass --data)")?
                .join("triplets"),
        ]
    } else {
        args.data.clone()
    };
    let mut samples = Samples::new(n)?;
    for dir in &dirs {
        let t = read_dir(dir, n)?;
        let s = Samples::from_triplets(n, &t.pairs, &t.actions)
            .with_context(|| format!("dataset {}", dir.display()))?;
        samples.extend(&s)?;
        eprintln!("dataset {}: {} triplets", dir.display(), s.len());
    }
    let sources: Vec<String> = dirs.iter().map(|d| d.display().to_string()).collect();

    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, Arc::clone(&stop))?;
    }
    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(config.epochs as u64)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{bar:30} {pos}/{len} epochs  {msg}  [{elapsed_precise} < {eta_precise}]",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let started = Instant::now();
    let net = train(&samples, &config, start.as_ref(), &sources, &mut |p| {
        bar.set_position(p.epoch as u64);
        if p.val_loss.is_some() {
            bar.set_message(format!(
                "train {:.4}  best val {:.4}  lr {:.1e}",
                p.train_loss, p.best_val_loss, p.learning_rate
            ));
        }
        if stop.load(Ordering::Relaxed) {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    })?;
    bar.finish_and_clear();
    let train_secs = started.elapsed().as_secs_f64();
    model_file::save(&net, &args.out)?;
    let info = net
        .training()
        .context("a trained model describes its training")?;
    let mae = info.test_mae_px;
    println!(
        "trained {} epochs (best at {}) in {train_secs:.1} s; wrote {} and {}",
        info.epochs_run,
        info.best_epoch,
        args.out.display(),
        model_file::meta_path(&args.out).display()
    );
    println!("test MAE, px     u_S    v_S    u_E    v_E");
    for (name, m) in [
        ("this model", mae),
        ("paper", MaePx::PAPER),
        ("sklearn anchor", MaePx::SKLEARN_ANCHOR),
    ] {
        println!(
            "{name:<15} {:>6.2} {:>6.2} {:>6.2} {:>6.2}",
            m.u_s, m.v_s, m.u_e, m.v_e
        );
    }
    println!(
        "{}",
        json!({
            "mae_px": mae,
            "samples": info.samples,
            "epochs": info.epochs_run,
            "best_epoch": info.best_epoch,
            "train_secs": train_secs,
        })
    );
    Ok(())
}
