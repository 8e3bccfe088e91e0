//! The paper's network (Sect. 5.4.1): fully connected layers with ReLU between them, on the
//! CPU, `f32`.

use std::collections::HashMap;

use candle_core::backprop::GradStore;
use candle_core::{DType, Device, Tensor, Var};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::error::{LearnError, Result};
use crate::kernels::{BiasRelu, ReluMask};

/// Most layers a model may have (the paper's has 4; this bounds what a model file can ask
/// for).
pub const MAX_LAYERS: usize = 16;

/// Widest layer a model may have (the paper's is 100).
pub const MAX_WIDTH: usize = 4096;

/// The layer sizes `[in, hidden..., out]`, each in `1..=MAX_WIDTH`, at most `MAX_LAYERS`
/// layers.
pub fn check_sizes(sizes: &[usize]) -> std::result::Result<(), String> {
    if sizes.len() < 2 || sizes.len() > MAX_LAYERS + 1 {
        return Err(format!(
            "{} layer sizes, want 2 to {} ([in, hidden.., out])",
            sizes.len(),
            MAX_LAYERS + 1
        ));
    }
    if let Some(w) = sizes.iter().find(|&&w| w == 0 || w > MAX_WIDTH) {
        return Err(format!("a layer of width {w}, want 1 to {MAX_WIDTH}"));
    }
    Ok(())
}

/// A multilayer perceptron: `Linear -> ReLU -> ... -> Linear` (`y = x Wᵀ + b` per layer, `W`
/// of shape `(out, in)` as in PyTorch). Its weights are [`Var`]s, which the optimiser updates
/// in place.
#[derive(Debug, Clone)]
pub struct Mlp {
    sizes: Vec<usize>,
    vars: Vec<(Var, Var)>,
}

impl Mlp {
    /// Fresh weights drawn from `seed` as PyTorch's `nn.Linear` draws them (the original code
    /// is PyTorch): weight and bias uniform in `±1/sqrt(fan_in)`. candle's CPU generator
    /// cannot be seeded, so the draw is ours.
    pub fn seeded(sizes: &[usize], seed: u64) -> Result<Self> {
        check_sizes(sizes).map_err(LearnError::Config)?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut tensors = HashMap::new();
        for (i, w) in sizes.windows(2).enumerate() {
            let (fan_in, fan_out) = (w[0], w[1]);
            let bound = 1.0 / (fan_in as f32).sqrt();
            let mut draw = |n: usize| -> Vec<f32> {
                (0..n).map(|_| rng.random_range(-bound..bound)).collect()
            };
            let weight = Tensor::from_vec(draw(fan_in * fan_out), (fan_out, fan_in), &Device::Cpu)?;
            let bias = Tensor::from_vec(draw(fan_out), fan_out, &Device::Cpu)?;
            tensors.insert(weight_name(i), weight);
            tensors.insert(bias_name(i), bias);
        }
        Self::from_tensors(sizes, &tensors)
    }

    /// The network of these sizes with these weights (`layers.{i}.weight` of shape
    /// `(out, in)` and `layers.{i}.bias` of shape `(out)`, `f32`), copied.
    pub fn from_tensors(
        sizes: &[usize],
        tensors: &HashMap<String, Tensor>,
    ) -> std::result::Result<Self, LearnError> {
        check_sizes(sizes).map_err(LearnError::Config)?;
        let expected = 2 * (sizes.len() - 1);
        if tensors.len() != expected {
            return Err(LearnError::Config(format!(
                "{} tensors, want {expected} (a weight and a bias per layer)",
                tensors.len()
            )));
        }
        let mut vars = Vec::new();
        for (i, w) in sizes.windows(2).enumerate() {
            let get = |name: String, shape: &[usize]| -> Result<Var> {
                let t = tensors
                    .get(&name)
                    .ok_or_else(|| LearnError::Config(format!("no tensor {name}")))?;
                if t.dims() != shape || t.dtype() != DType::F32 {
                    return Err(LearnError::Config(format!(
                        "tensor {name} is {:?} {:?}, want {shape:?} F32",
                        t.dims(),
                        t.dtype()
                    )));
                }
                Ok(Var::from_tensor(&t.copy()?)?)
            };
            let weight = get(weight_name(i), &[w[1], w[0]])?;
            let bias = get(bias_name(i), &[w[1]])?;
            vars.push((weight, bias));
        }
        Ok(Self {
            sizes: sizes.to_vec(),
            vars,
        })
    }

    /// The layer sizes `[in, hidden..., out]`.
    pub fn sizes(&self) -> &[usize] {
        &self.sizes
    }

    /// The trainable variables, weight then bias per layer.
    pub fn vars(&self) -> Vec<Var> {
        self.vars
            .iter()
            .flat_map(|(w, b)| [w.clone(), b.clone()])
            .collect()
    }

    /// Copies of the weights by name (for saving and for keeping the best epoch).
    pub fn tensors(&self) -> Result<HashMap<String, Tensor>> {
        let mut out = HashMap::new();
        for (i, (w, b)) in self.vars.iter().enumerate() {
            out.insert(weight_name(i), w.as_tensor().copy()?);
            out.insert(bias_name(i), b.as_tensor().copy()?);
        }
        Ok(out)
    }

    /// Overwrites the weights with `tensors` (same names and shapes as [`Mlp::tensors`]).
    pub fn set_tensors(&self, tensors: &HashMap<String, Tensor>) -> Result<()> {
        for (i, (w, b)) in self.vars.iter().enumerate() {
            for (var, name) in [(w, weight_name(i)), (b, bias_name(i))] {
                let t = tensors
                    .get(&name)
                    .ok_or_else(|| LearnError::Config(format!("no tensor {name}")))?;
                var.set(t)?;
            }
        }
        Ok(())
    }

    /// The network's output for a batch `(rows, in)`. No autograd graph is built: training
    /// takes its gradients from [`Mlp::gradients`].
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        self.activations(x)?
            .pop()
            .ok_or_else(|| LearnError::Config("a network without layers".into()))
    }

    /// Every layer's output for a batch, the input first and the network's output last.
    fn activations(&self, x: &Tensor) -> Result<Vec<Tensor>> {
        let mut acts = vec![x.clone()];
        let last = self.vars.len() - 1;
        for (i, (w, b)) in self.vars.iter().enumerate() {
            let (w, b) = (w.as_tensor().detach(), b.as_tensor().detach());
            let z = acts[i].matmul(&w.t()?)?;
            let a = if i < last {
                z.apply_op2_no_bwd(&b, &BiasRelu)?
            } else {
                z.broadcast_add(&b)?
            };
            acts.push(a);
        }
        Ok(acts)
    }

    /// The mean smooth-L1 loss of the network on a batch and its gradient with respect to
    /// every weight, by hand-written backpropagation (the derivatives candle's autograd takes,
    /// in fewer passes). The batch comes in shards, whose gradients are computed in parallel
    /// on `pool` and summed: the paper's matrices are too small for candle's matrix products
    /// to use two cores well on their own. Inside `pool`, those products' own parallel work
    /// stays on its threads.
    pub fn gradients(
        &self,
        batch: &[Shard],
        beta: f64,
        pool: &rayon::ThreadPool,
    ) -> Result<(f64, GradStore)> {
        let numel: usize = batch.iter().map(|s| s.y.elem_count()).sum();
        if numel == 0 {
            return Err(LearnError::Data("no examples".into()));
        }
        let scale = 1.0 / numel as f64;
        let parts: Vec<Result<ShardGradients>> = pool.install(|| {
            batch
                .par_iter()
                .map(|shard| self.shard_gradients(shard, beta, scale))
                .collect()
        });
        let mut loss_sum = 0.0;
        let mut total: Option<Vec<(Tensor, Tensor)>> = None;
        for part in parts {
            let (l, g) = part?;
            loss_sum += l;
            total = Some(match total {
                None => g,
                Some(t) => t
                    .into_iter()
                    .zip(g)
                    .map(|((tw, tb), (w, b))| Ok(((tw + w)?, (tb + b)?)))
                    .collect::<Result<_>>()?,
            });
        }
        let mut grads = GradStore::default();
        for ((w, b), (gw, gb)) in self.vars.iter().zip(total.unwrap_or_default()) {
            grads.insert(w.as_tensor(), gw);
            grads.insert(b.as_tensor(), gb);
        }
        Ok((loss_sum * scale, grads))
    }

    /// One shard's summed smooth-L1 and its gradients (weight, bias per layer) of the loss
    /// `scale * sum`.
    fn shard_gradients(&self, shard: &Shard, beta: f64, scale: f64) -> Result<ShardGradients> {
        let acts = self.activations(&shard.x)?;
        let diff = (&acts[acts.len() - 1] - &shard.y)?;
        let loss_sum = smooth_l1_sum(&diff, beta)?;
        // d(scale * sum smooth-L1)/d(pred) = scale * clamp(diff / beta, -1, 1).
        let mut g = ((diff / beta)?.clamp(-1f32, 1f32)? * scale)?;
        let mut out = Vec::with_capacity(self.vars.len());
        for i in (0..self.vars.len()).rev() {
            let w = self.vars[i].0.as_tensor().detach();
            let gw = g.t()?.matmul(&acts[i])?;
            let gb = shard.ones.matmul(&g)?.squeeze(0)?;
            out.push((gw, gb));
            if i > 0 {
                g = g.matmul(&w)?.apply_op2_no_bwd(&acts[i], &ReluMask)?;
            }
        }
        out.reverse();
        Ok((loss_sum, out))
    }
}

/// A shard's summed loss and its (weight, bias) gradients per layer.
type ShardGradients = (f64, Vec<(Tensor, Tensor)>);

/// A part of a training batch: inputs `(rows, in)`, targets `(rows, out)`, and a `(1, rows)`
/// row of ones that turns the bias gradients' column sums into matrix products.
#[derive(Debug, Clone)]
pub struct Shard {
    x: Tensor,
    y: Tensor,
    ones: Tensor,
}

impl Shard {
    /// Splits a batch into `parts` shards of consecutive rows (fewer when there are fewer
    /// rows).
    pub fn split(x: &Tensor, y: &Tensor, parts: usize) -> Result<Vec<Shard>> {
        let rows = x.dim(0)?;
        let parts = parts.clamp(1, rows.max(1));
        let per = rows.div_ceil(parts);
        let mut out = Vec::new();
        let mut start = 0;
        while start < rows {
            let len = per.min(rows - start);
            out.push(Shard {
                x: x.narrow(0, start, len)?.contiguous()?,
                y: y.narrow(0, start, len)?.contiguous()?,
                ones: Tensor::ones((1, len), DType::F32, &Device::Cpu)?,
            });
            start += len;
        }
        Ok(out)
    }
}

/// The summed smooth-L1 of a difference tensor: `0.5 d² / β` below `β`, `|d| - 0.5 β` above.
fn smooth_l1_sum(diff: &Tensor, beta: f64) -> Result<f64> {
    Ok(diff
        .flatten_all()?
        .to_vec1::<f32>()?
        .iter()
        .map(|&d| {
            let a = f64::from(d).abs();
            if a < beta {
                0.5 * a * a / beta
            } else {
                a - 0.5 * beta
            }
        })
        .sum())
}

/// The mean smooth-L1 of a difference tensor.
pub fn smooth_l1_of_diff(diff: &Tensor, beta: f64) -> Result<f64> {
    let n = diff.elem_count();
    if n == 0 {
        return Err(LearnError::Data("no examples".into()));
    }
    Ok(smooth_l1_sum(diff, beta)? / n as f64)
}

/// The name of layer `i`'s weight in model files.
pub fn weight_name(i: usize) -> String {
    format!("layers.{i}.weight")
}

/// The name of layer `i`'s bias in model files.
pub fn bias_name(i: usize) -> String {
    format!("layers.{i}.bias")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The hand-written gradients equal candle's autograd on the same loss (PyTorch-style
    /// smooth-L1 as candle's Huber loss divided by beta), to float rounding.
    #[test]
    fn hand_written_gradients_match_autograd() {
        let mlp = Mlp::seeded(&[6, 5, 4, 3], 7).expect("builds");
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let rows = 9;
        let mut draw =
            |n: usize| -> Vec<f32> { (0..n).map(|_| rng.random_range(-2.0..2.0)).collect() };
        let x = Tensor::from_vec(draw(rows * 6), (rows, 6), &Device::Cpu).expect("x");
        let y = Tensor::from_vec(draw(rows * 3), (rows, 3), &Device::Cpu).expect("y");
        let beta = 0.7;
        // Autograd on the variables themselves.
        let mut h = x.clone();
        for (i, (w, b)) in mlp.vars.iter().enumerate() {
            h = h
                .matmul(&w.as_tensor().t().expect("t"))
                .expect("matmul")
                .broadcast_add(b.as_tensor())
                .expect("bias");
            if i + 1 < mlp.vars.len() {
                h = h.relu().expect("relu");
            }
        }
        let loss = (candle_nn::loss::huber(&h, &y, beta).expect("huber") / beta).expect("scale");
        let reference = loss.backward().expect("backward");
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .expect("pool");
        // Two shards, so the summing across shards is checked too.
        let shards = Shard::split(&x, &y, 2).expect("shards");
        assert_eq!(shards.len(), 2);
        let (ours_loss, ours) = mlp.gradients(&shards, beta, &pool).expect("gradients");
        let auto_loss = f64::from(loss.to_scalar::<f32>().expect("scalar"));
        assert!(
            (ours_loss - auto_loss).abs() < 1e-5,
            "{ours_loss} vs {auto_loss}"
        );
        for var in mlp.vars() {
            let a = reference.get(var.as_tensor()).expect("autograd grad");
            let b = ours.get(var.as_tensor()).expect("our grad");
            let diff = (a - b)
                .expect("diff")
                .abs()
                .expect("abs")
                .max_all()
                .expect("max")
                .to_scalar::<f32>()
                .expect("scalar");
            assert!(diff < 1e-6, "gradient differs by {diff}");
        }
    }
}
