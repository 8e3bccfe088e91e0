//! Training (Sect. 5.4.1 and the original code): full-batch Adam on the smooth-L1 loss of
//! standardised pushes, a seeded 80/10/10 split, early stopping on the validation loss.

use std::ops::ControlFlow;

use candle_core::Tensor;
use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{LearnError, Result};
use crate::model::{DatasetInfo, MaePx, PushNet};
use crate::network::{Mlp, Shard, smooth_l1_of_diff};
use crate::normalise::Normaliser;
use crate::samples::{PUSH_WIDTH, Samples, SplitFractions};

/// Most epochs a run may ask for (bounds a typo's run time: the paper's 25,000 take minutes).
pub const MAX_EPOCHS: usize = 10_000_000;

/// How to train. Defaults are the paper's network and the original code's optimiser.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Hidden layer widths (paper: 100, 100, 100). Ignored when training continues from a
    /// model, which keeps its own.
    pub hidden: Vec<usize>,
    /// Full-batch epochs at most (original code: 25,000).
    pub epochs: usize,
    /// Adam's step size (original code: 1e-4).
    pub learning_rate: f64,
    /// Smooth-L1's `beta` in standardised units (PyTorch's default, 1).
    pub smooth_l1_beta: f64,
    /// Train / validation shares; the test set is the rest (paper: 80/10/10).
    pub split: SplitFractions,
    /// Seed of the split and of the initial weights.
    pub seed: u64,
    /// Validation loss is computed every this many epochs.
    pub eval_every_epochs: usize,
    /// Stop when the validation loss has not improved for this many epochs (0: never) and
    /// keep the weights of the best validation loss.
    pub patience_epochs: usize,
    /// Examples per optimiser step, shuffled each epoch by the seed; `None` is the original
    /// code's full batch (one step per epoch).
    pub batch_size: Option<usize>,
    /// AdamW's decoupled weight decay (original code: 0, plain Adam).
    pub weight_decay: f64,
    /// Reduce-on-plateau schedule: the learning rate is multiplied by this factor whenever the
    /// validation loss has not improved for [`TrainConfig::lr_decay_patience_epochs`] epochs
    /// (since the best epoch or the last reduction). 1 (the original code) keeps it constant.
    pub lr_decay_factor: f64,
    /// Epochs without a better validation loss before the learning rate is reduced (0: never).
    pub lr_decay_patience_epochs: usize,
    /// The schedule never reduces the learning rate below this.
    pub min_learning_rate: f64,
    /// Threads the batch's gradient is split over (the result does not depend on it beyond
    /// rounding).
    pub threads: usize,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            hidden: vec![100, 100, 100],
            epochs: 25_000,
            learning_rate: 1e-4,
            smooth_l1_beta: 1.0,
            split: SplitFractions::default(),
            seed: 0,
            eval_every_epochs: 50,
            patience_epochs: 2_500,
            batch_size: None,
            weight_decay: 0.0,
            lr_decay_factor: 1.0,
            lr_decay_patience_epochs: 0,
            min_learning_rate: 1e-6,
            threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
        }
    }
}

impl TrainConfig {
    /// The testbed's recipe (`train --recipe tuned`): minibatches of 200, Adam(W) with lr
    /// 1e-3 and decoupled weight decay 0.05, the learning rate cut to 0.3x after each 200
    /// epochs without a better validation loss (down to 1e-5), early stopping after 600, at
    /// most 6,000 epochs. On the human data it beats the quoted scikit-learn anchor on every
    /// output over ten seeded splits (README, Learning pushes); the defaults are the original
    /// code's.
    pub fn tuned() -> Self {
        Self {
            epochs: 6_000,
            learning_rate: 1e-3,
            patience_epochs: 600,
            batch_size: Some(200),
            weight_decay: 0.05,
            lr_decay_factor: 0.3,
            lr_decay_patience_epochs: 200,
            min_learning_rate: 1e-5,
            ..Self::default()
        }
    }

    /// Checks that the config can train.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(LearnError::Config(m));
        if self.epochs == 0 || self.epochs > MAX_EPOCHS {
            return bad(format!("epochs = {}, want 1 to {MAX_EPOCHS}", self.epochs));
        }
        if !(self.learning_rate.is_finite()
            && self.learning_rate > 0.0
            && self.learning_rate <= 1.0)
        {
            return bad(format!(
                "learning_rate = {}, want in (0, 1]",
                self.learning_rate
            ));
        }
        if !(self.smooth_l1_beta.is_finite() && self.smooth_l1_beta > 0.0) {
            return bad(format!(
                "smooth_l1_beta = {}, want > 0",
                self.smooth_l1_beta
            ));
        }
        if self.batch_size == Some(0) {
            return bad("batch_size = 0, want >= 1 (or none: the full batch)".into());
        }
        if !(self.weight_decay.is_finite() && self.weight_decay >= 0.0) {
            return bad(format!("weight_decay = {}, want >= 0", self.weight_decay));
        }
        if !(self.lr_decay_factor.is_finite()
            && self.lr_decay_factor > 0.0
            && self.lr_decay_factor <= 1.0)
        {
            return bad(format!(
                "lr_decay_factor = {}, want in (0, 1]",
                self.lr_decay_factor
            ));
        }
        if !(self.min_learning_rate.is_finite()
            && self.min_learning_rate > 0.0
            && self.min_learning_rate <= self.learning_rate)
        {
            return bad(format!(
                "min_learning_rate = {}, want in (0, learning_rate = {}]",
                self.min_learning_rate, self.learning_rate
            ));
        }
        if self.threads == 0 || self.threads > 256 {
            return bad(format!("threads = {}, want 1 to 256", self.threads));
        }
        if self.eval_every_epochs == 0 {
            return bad("eval_every_epochs = 0, want >= 1".into());
        }
        self.split.validate()
    }
}

/// How many examples each part of the split holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SplitCounts {
    /// Training examples.
    pub train: usize,
    /// Validation examples.
    pub val: usize,
    /// Test examples.
    pub test: usize,
}

/// How a model was trained, stored in its metadata.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainingInfo {
    /// The config.
    pub config: TrainConfig,
    /// Epochs run (fewer than `config.epochs` when early stopping fired).
    pub epochs_run: usize,
    /// The epoch whose weights were kept (best validation loss).
    pub best_epoch: usize,
    /// That validation loss (smooth-L1, standardised units).
    pub best_val_loss: f64,
    /// The split's sizes.
    pub samples: SplitCounts,
    /// Test MAE per output, px.
    pub test_mae_px: MaePx,
    /// The weights' hash of the model training continued from, if any.
    pub continued_from: Option<String>,
}

/// What the progress callback sees after each epoch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// Epochs done.
    pub epoch: usize,
    /// Epochs at most.
    pub epochs: usize,
    /// This epoch's training loss.
    pub train_loss: f64,
    /// The validation loss, on evaluation epochs.
    pub val_loss: Option<f64>,
    /// The best validation loss so far.
    pub best_val_loss: f64,
    /// The learning rate of this epoch.
    pub learning_rate: f64,
}

/// Smooth-L1 (PyTorch's `SmoothL1Loss`, mean over all elements) of a prediction.
pub fn smooth_l1(pred: &Tensor, target: &Tensor, beta: f64) -> Result<f64> {
    smooth_l1_of_diff(&(pred - target)?, beta)
}

/// Trains a push network on `samples`, from fresh seeded weights or continuing from `start`
/// (whose layers and normalisation are kept). `progress` is called after every epoch; it
/// returns `Break` to stop ([`LearnError::Interrupted`]). `sources` names the data for the
/// model's metadata.
pub fn train(
    samples: &Samples,
    config: &TrainConfig,
    start: Option<&PushNet>,
    sources: &[String],
    progress: &mut dyn FnMut(&Progress) -> ControlFlow<()>,
) -> Result<PushNet> {
    config.validate()?;
    let split = samples.split(config.split, config.seed)?;
    let dataset = DatasetInfo {
        sha256: samples.sha256_hex(),
        examples: samples.len(),
        sources: sources.to_vec(),
    };
    let n = samples.contour_samples();
    let (mut net, continued_from) = match start {
        Some(s) => {
            let mlp = Mlp::from_tensors(s.mlp.sizes(), &s.mlp.tensors()?)?;
            let net = PushNet::new(
                mlp,
                s.contour_samples,
                s.input_norm.clone(),
                s.output_norm.clone(),
                dataset,
            )?;
            (net, Some(crate::model_file::weights_sha256(&s.mlp)?))
        }
        None => {
            let width = samples.input_width();
            let input_norm = Normaliser::fit(split.train.iter().map(|&i| samples.input(i)), width)?;
            let output_norm =
                Normaliser::fit(split.train.iter().map(|&i| samples.output(i)), PUSH_WIDTH)?;
            let mut sizes = vec![width];
            sizes.extend(&config.hidden);
            sizes.push(PUSH_WIDTH);
            let mlp = Mlp::seeded(&sizes, config.seed)?;
            (
                PushNet::new(mlp, n, input_norm, output_norm, dataset)?,
                None,
            )
        }
    };
    let x_train = net.input_tensor(samples, &split.train)?;
    let y_train = net.output_tensor(samples, &split.train)?;
    let x_val = net.input_tensor(samples, &split.validation)?;
    let y_val = net.output_tensor(samples, &split.validation)?;
    let mut opt = AdamW::new(
        net.mlp.vars(),
        ParamsAdamW {
            lr: config.learning_rate,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: config.weight_decay,
        },
    )?;
    let beta = config.smooth_l1_beta;
    let mut shuffle_rng = ChaCha8Rng::seed_from_u64(config.seed ^ 0x5eed_ba7c);
    let val_loss_of = |mlp: &Mlp| smooth_l1(&mlp.forward(&x_val)?, &y_val, beta);
    let shards = Shard::split(&x_train, &y_train, config.threads)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(config.threads)
        .build()
        .map_err(|e| LearnError::Config(format!("a pool of {} threads: {e}", config.threads)))?;
    let mut best_val_loss = val_loss_of(&net.mlp)?;
    let mut best_epoch = 0;
    let mut best = net.mlp.tensors()?;
    let mut epochs_run = 0;
    let mut lr = config.learning_rate;
    // The epoch the plateau is counted from: the best one, or the last reduction after it.
    let mut plateau_from = 0;
    for epoch in 1..=config.epochs {
        let train_loss = match config.batch_size {
            None => {
                let (loss, grads) = net.mlp.gradients(&shards, beta, &pool)?;
                opt.step(&grads)?;
                loss
            }
            Some(size) => {
                let rows = split.train.len();
                let mut order: Vec<u32> = (0..rows as u32).collect();
                order.shuffle(&mut shuffle_rng);
                let order = Tensor::from_vec(order, rows, &candle_core::Device::Cpu)?;
                let (xs, ys) = (
                    x_train.index_select(&order, 0)?,
                    y_train.index_select(&order, 0)?,
                );
                let mut weighted = 0.0;
                let mut start = 0;
                while start < rows {
                    let len = size.min(rows - start);
                    let batch = Shard::split(
                        &xs.narrow(0, start, len)?,
                        &ys.narrow(0, start, len)?,
                        config.threads,
                    )?;
                    let (loss, grads) = net.mlp.gradients(&batch, beta, &pool)?;
                    opt.step(&grads)?;
                    weighted += loss * len as f64;
                    start += len;
                }
                weighted / rows as f64
            }
        };
        epochs_run = epoch;
        if !train_loss.is_finite() {
            return Err(LearnError::Data(format!(
                "training loss became {train_loss} at epoch {epoch} (learning rate too high?)"
            )));
        }
        let val_loss = if epoch % config.eval_every_epochs == 0 || epoch == config.epochs {
            let v = val_loss_of(&net.mlp)?;
            if v < best_val_loss {
                best_val_loss = v;
                best_epoch = epoch;
                best = net.mlp.tensors()?;
            }
            Some(v)
        } else {
            None
        };
        let report = Progress {
            epoch,
            epochs: config.epochs,
            train_loss,
            val_loss,
            best_val_loss,
            learning_rate: lr,
        };
        if progress(&report).is_break() {
            return Err(LearnError::Interrupted { epochs: epoch });
        }
        if config.patience_epochs > 0 && epoch - best_epoch >= config.patience_epochs {
            break;
        }
        plateau_from = plateau_from.max(best_epoch);
        if config.lr_decay_patience_epochs > 0
            && config.lr_decay_factor < 1.0
            && epoch - plateau_from >= config.lr_decay_patience_epochs
            && lr > config.min_learning_rate
        {
            lr = (lr * config.lr_decay_factor).max(config.min_learning_rate);
            opt.set_learning_rate(lr);
            plateau_from = epoch;
        }
    }
    net.mlp.set_tensors(&best)?;
    let test_mae_px = net.mae_px(samples, &split.test)?;
    let mut used = config.clone();
    used.hidden = net.mlp.sizes()[1..net.mlp.sizes().len() - 1].to_vec();
    net.training = Some(TrainingInfo {
        config: used,
        epochs_run,
        best_epoch,
        best_val_loss,
        samples: SplitCounts {
            train: split.train.len(),
            val: split.validation.len(),
            test: split.test.len(),
        },
        test_mae_px,
        continued_from,
    });
    Ok(net)
}
