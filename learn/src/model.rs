//! The learned push model: the network with its normalisation, and its description.

use candle_core::{Device, Tensor};
use sandservo_controller::ControllerError;
use sandservo_controller::policy::PushModel;
use serde::{Deserialize, Serialize};

use crate::error::{LearnError, Result};
use crate::network::Mlp;
use crate::normalise::Normaliser;
use crate::samples::{PUSH_WIDTH, Samples, input_row};
use crate::train::TrainingInfo;

/// What data a model was trained on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetInfo {
    /// [`Samples::sha256_hex`] of all the examples (before the split).
    pub sha256: String,
    /// How many examples.
    pub examples: usize,
    /// Where they came from (dataset folders, as given).
    pub sources: Vec<String>,
}

/// A trained push network (eq. 16): `4N` contour coordinates in, `[u_S, v_S, u_E, v_E]` out,
/// px, standardised on both sides with statistics of its training set.
#[derive(Debug, Clone)]
pub struct PushNet {
    pub(crate) mlp: Mlp,
    pub(crate) contour_samples: usize,
    pub(crate) input_norm: Normaliser,
    pub(crate) output_norm: Normaliser,
    pub(crate) dataset: DatasetInfo,
    pub(crate) training: Option<TrainingInfo>,
}

impl PushNet {
    /// Puts a network and its normalisation together; the widths must agree with `N`.
    pub fn new(
        mlp: Mlp,
        contour_samples: usize,
        input_norm: Normaliser,
        output_norm: Normaliser,
        dataset: DatasetInfo,
    ) -> Result<Self> {
        let sizes = mlp.sizes();
        let (first, last) = (sizes[0], sizes[sizes.len() - 1]);
        if first != 4 * contour_samples || last != PUSH_WIDTH {
            return Err(LearnError::Config(format!(
                "layers {sizes:?} for N = {contour_samples}: want {} inputs and {PUSH_WIDTH} outputs",
                4 * contour_samples
            )));
        }
        input_norm
            .validate(first, "input normalisation")
            .map_err(LearnError::Config)?;
        output_norm
            .validate(last, "output normalisation")
            .map_err(LearnError::Config)?;
        Ok(Self {
            mlp,
            contour_samples,
            input_norm,
            output_norm,
            dataset,
            training: None,
        })
    }

    /// The network.
    pub fn mlp(&self) -> &Mlp {
        &self.mlp
    }

    /// `N`, the samples per contour it takes.
    pub fn contour_samples(&self) -> usize {
        self.contour_samples
    }

    /// The input statistics.
    pub fn input_normaliser(&self) -> &Normaliser {
        &self.input_norm
    }

    /// The output statistics.
    pub fn output_normaliser(&self) -> &Normaliser {
        &self.output_norm
    }

    /// The data it was trained on.
    pub fn dataset(&self) -> &DatasetInfo {
        &self.dataset
    }

    /// How it was trained (none for an untrained network).
    pub fn training(&self) -> Option<&TrainingInfo> {
        self.training.as_ref()
    }

    /// The standardised inputs of some examples, `(rows, 4N)`.
    pub(crate) fn input_tensor(&self, samples: &Samples, rows: &[usize]) -> Result<Tensor> {
        self.check_samples(samples)?;
        let mut z = Vec::with_capacity(rows.len() * samples.input_width());
        for &i in rows {
            self.input_norm.apply_into(samples.input(i), &mut z);
        }
        Ok(Tensor::from_vec(
            z,
            (rows.len(), samples.input_width()),
            &Device::Cpu,
        )?)
    }

    /// The standardised pushes of some examples, `(rows, 4)`.
    pub(crate) fn output_tensor(&self, samples: &Samples, rows: &[usize]) -> Result<Tensor> {
        let mut z = Vec::with_capacity(rows.len() * PUSH_WIDTH);
        for &i in rows {
            self.output_norm.apply_into(samples.output(i), &mut z);
        }
        Ok(Tensor::from_vec(z, (rows.len(), PUSH_WIDTH), &Device::Cpu)?)
    }

    fn check_samples(&self, samples: &Samples) -> Result<()> {
        if samples.contour_samples() != self.contour_samples {
            return Err(LearnError::Input(format!(
                "examples of N = {}, the model takes N = {}",
                samples.contour_samples(),
                self.contour_samples
            )));
        }
        Ok(())
    }

    /// Pushes for a standardised input batch, px.
    fn pushes_of(&self, z: &Tensor) -> Result<Vec<[f64; 4]>> {
        let out = self.mlp.forward(z)?.to_vec2::<f32>()?;
        Ok(out
            .iter()
            .map(|row| {
                let p = self.output_norm.invert(row);
                [p[0], p[1], p[2], p[3]]
            })
            .collect())
    }

    /// Predicted pushes for some examples, px.
    pub fn predict_rows(&self, samples: &Samples, rows: &[usize]) -> Result<Vec<[f64; 4]>> {
        if rows.is_empty() {
            return Ok(Vec::new());
        }
        self.pushes_of(&self.input_tensor(samples, rows)?)
    }

    /// Mean absolute error per output over some examples, px.
    pub fn mae_px(&self, samples: &Samples, rows: &[usize]) -> Result<MaePx> {
        let pred = self.predict_rows(samples, rows)?;
        if pred.is_empty() {
            return Err(LearnError::Data("no examples to score".into()));
        }
        let mut sum = [0.0; 4];
        for (p, &i) in pred.iter().zip(rows) {
            for (j, t) in samples.output(i).iter().enumerate() {
                sum[j] += (p[j] - t).abs();
            }
        }
        let n = pred.len() as f64;
        Ok(MaePx {
            u_s: sum[0] / n,
            v_s: sum[1] / n,
            u_e: sum[2] / n,
            v_e: sum[3] / n,
        })
    }

    /// One push from the current and the near contour (`N` samples each), px.
    pub fn predict_push(&self, current: &[[f64; 2]], near: &[[f64; 2]]) -> Result<[f64; 4]> {
        let row = input_row(current, near, self.contour_samples)
            .map_err(|e| LearnError::Input(format!("{e} (the model's N)")))?;
        let mut z = Vec::with_capacity(row.len());
        self.input_norm.apply_into(&row, &mut z);
        let z = Tensor::from_vec(z, (1, row.len()), &Device::Cpu)?;
        let p = self.pushes_of(&z)?;
        Ok(p[0])
    }
}

impl PushModel for PushNet {
    fn predict(
        &self,
        current: &[[f64; 2]],
        near: &[[f64; 2]],
    ) -> sandservo_controller::error::Result<[f64; 4]> {
        self.predict_push(current, near)
            .map_err(|e| ControllerError::PushModel(e.to_string()))
    }
}

/// Mean absolute error per push coordinate, px (the paper's table in Sect. 5.4.1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaePx {
    /// Start `u_S`.
    pub u_s: f64,
    /// Start `v_S`.
    pub v_s: f64,
    /// End `u_E`.
    pub u_e: f64,
    /// End `v_E`.
    pub v_e: f64,
}

impl MaePx {
    /// The paper's test errors (Sect. 5.4.1).
    pub const PAPER: MaePx = MaePx {
        u_s: 15.4,
        v_s: 12.5,
        u_e: 3.1,
        v_e: 1.3,
    };

    /// An off-the-shelf anchor with the paper's layers (scikit-learn `MLPRegressor`, Adam, a
    /// random 80/10/10 split), quoted by issue 13.
    pub const SKLEARN_ANCHOR: MaePx = MaePx {
        u_s: 10.7,
        v_s: 10.1,
        u_e: 1.55,
        v_e: 3.11,
    };

    /// The four errors in order.
    pub fn as_array(&self) -> [f64; 4] {
        [self.u_s, self.v_s, self.u_e, self.v_e]
    }
}
