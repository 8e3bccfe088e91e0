//! Training examples and their seeded split.

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use sandservo_controller::vision::Contour;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::error::{LearnError, Result};

/// Width of the network's output: the push `[u_S, v_S, u_E, v_E]`, px.
pub const PUSH_WIDTH: usize = 4;

/// State-action pairs (Sect. 5.4.1): per example the current contour `x^P_k` and the near
/// contour `x^P⋆` (`N` samples each, `u v` interleaved, so `4N` inputs) and the push
/// `[u_S, v_S, u_E, v_E]`, all px. Stored row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Samples {
    contour_samples: usize,
    inputs: Vec<f64>,
    outputs: Vec<f64>,
}

impl Samples {
    /// No examples, for contours of `contour_samples` points (`N`, the paper's 10).
    pub fn new(contour_samples: usize) -> Result<Self> {
        if contour_samples == 0 {
            return Err(LearnError::Data("contours of 0 samples".into()));
        }
        Ok(Self {
            contour_samples,
            inputs: Vec::new(),
            outputs: Vec::new(),
        })
    }

    /// The examples of a dataset in the paper's format: contour pairs (before, after) and the
    /// matching pushes. The pair's "after" contour is the near contour the push produced.
    pub fn from_triplets(
        contour_samples: usize,
        pairs: &[(Contour, Contour)],
        actions: &[[f64; 4]],
    ) -> Result<Self> {
        if pairs.len() != actions.len() {
            return Err(LearnError::Data(format!(
                "{} contour pairs for {} pushes (one each)",
                pairs.len(),
                actions.len()
            )));
        }
        let mut s = Self::new(contour_samples)?;
        for (i, ((before, after), action)) in pairs.iter().zip(actions).enumerate() {
            s.push(&before.points_px, &after.points_px, *action)
                .map_err(|e| LearnError::Data(format!("triplet {}: {e}", i + 1)))?;
        }
        Ok(s)
    }

    /// Adds one example.
    pub fn push(&mut self, current: &[[f64; 2]], near: &[[f64; 2]], push: [f64; 4]) -> Result<()> {
        let row = input_row(current, near, self.contour_samples).map_err(LearnError::Data)?;
        if !push.iter().all(|x| x.is_finite()) {
            return Err(LearnError::Data("a non-finite push coordinate".into()));
        }
        self.inputs.extend(row);
        self.outputs.extend(push);
        Ok(())
    }

    /// Appends another set of examples with the same `N`.
    pub fn extend(&mut self, other: &Samples) -> Result<()> {
        if other.contour_samples != self.contour_samples {
            return Err(LearnError::Data(format!(
                "cannot merge datasets of N = {} and N = {}",
                self.contour_samples, other.contour_samples
            )));
        }
        self.inputs.extend_from_slice(&other.inputs);
        self.outputs.extend_from_slice(&other.outputs);
        Ok(())
    }

    /// `N`, the samples per contour.
    pub fn contour_samples(&self) -> usize {
        self.contour_samples
    }

    /// The input width `4N`.
    pub fn input_width(&self) -> usize {
        4 * self.contour_samples
    }

    /// How many examples.
    pub fn len(&self) -> usize {
        self.outputs.len() / PUSH_WIDTH
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.outputs.is_empty()
    }

    /// Example `i`'s inputs (`4N`, px).
    pub fn input(&self, i: usize) -> &[f64] {
        let w = self.input_width();
        &self.inputs[i * w..(i + 1) * w]
    }

    /// Example `i`'s push (px).
    pub fn output(&self, i: usize) -> &[f64] {
        &self.outputs[i * PUSH_WIDTH..(i + 1) * PUSH_WIDTH]
    }

    /// SHA-256 of `N` and every value (little-endian `f64`), hex: the same examples hash the
    /// same whatever file they came from.
    pub fn sha256_hex(&self) -> String {
        let mut h = Sha256::new();
        h.update((self.contour_samples as u64).to_le_bytes());
        for x in self.inputs.iter().chain(&self.outputs) {
            h.update(x.to_le_bytes());
        }
        hex(&h.finalize())
    }

    /// A seeded random split into train, validation and test indices with these fractions
    /// (the paper's 80/10/10). Every split gets at least one example; the test set takes the
    /// rest.
    pub fn split(&self, fractions: SplitFractions, seed: u64) -> Result<Split> {
        fractions.validate()?;
        let n = self.len();
        if n < 3 {
            return Err(LearnError::Data(format!(
                "{n} examples: a train/validation/test split needs at least 3"
            )));
        }
        let mut idx: Vec<usize> = (0..n).collect();
        idx.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
        let count = |f: f64| ((n as f64 * f).round() as usize).max(1);
        let n_train = count(fractions.train).min(n - 2);
        let n_val = count(fractions.validation).min(n - n_train - 1);
        let test = idx.split_off(n_train + n_val);
        let validation = idx.split_off(n_train);
        Ok(Split {
            train: idx,
            validation,
            test,
        })
    }
}

/// The network's input for a pair of contours of `n` samples each: the current contour's
/// `u v` pairs, then the near contour's. Errors say which length or value is wrong.
pub fn input_row(
    current: &[[f64; 2]],
    near: &[[f64; 2]],
    n: usize,
) -> std::result::Result<Vec<f64>, String> {
    if current.len() != n || near.len() != n {
        return Err(format!(
            "contours of {} and {} samples, want N = {n} each",
            current.len(),
            near.len()
        ));
    }
    let row: Vec<f64> = current.iter().chain(near).flatten().copied().collect();
    if !row.iter().all(|x| x.is_finite()) {
        return Err("a non-finite contour coordinate".into());
    }
    Ok(row)
}

/// Lower-case hex of bytes.
pub(crate) fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The shares of the split; the test set is what is left.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SplitFractions {
    /// Training share (paper: 0.8).
    pub train: f64,
    /// Validation share (paper: 0.1).
    pub validation: f64,
}

impl Default for SplitFractions {
    /// The paper's 80/10/10 (Sect. 5.4.1).
    fn default() -> Self {
        Self {
            train: 0.8,
            validation: 0.1,
        }
    }
}

impl SplitFractions {
    /// Both shares positive and leaving a test share.
    pub fn validate(&self) -> Result<()> {
        let ok = |f: f64| f.is_finite() && f > 0.0 && f < 1.0;
        if !ok(self.train) || !ok(self.validation) || self.train + self.validation >= 1.0 {
            return Err(LearnError::Config(format!(
                "split fractions train {} validation {}: each in (0, 1), together < 1",
                self.train, self.validation
            )));
        }
        Ok(())
    }
}

/// Indices of the three parts.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Split {
    /// Training examples.
    pub train: Vec<usize>,
    /// Validation examples (early stopping).
    pub validation: Vec<usize>,
    /// Test examples (the reported errors).
    pub test: Vec<usize>,
}
