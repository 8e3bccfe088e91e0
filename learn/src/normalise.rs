//! Per-column standardisation of the network's inputs and outputs, with the statistics stored
//! in the model file.

use serde::{Deserialize, Serialize};

use crate::error::{LearnError, Result};

/// Columns whose spread is below this are not scaled (a constant column would divide by ~0).
pub const MIN_STD: f64 = 1e-6;

/// `z = (x - mean) / std` per column.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Normaliser {
    /// Column means.
    pub mean: Vec<f64>,
    /// Column standard deviations (at least [`MIN_STD`]).
    pub std: Vec<f64>,
}

impl Normaliser {
    /// The statistics of the rows `rows` of a row-major table `width` wide.
    pub fn fit<'a>(rows: impl Iterator<Item = &'a [f64]>, width: usize) -> Result<Self> {
        let mut sum = vec![0.0; width];
        let mut sum2 = vec![0.0; width];
        let mut n = 0usize;
        for row in rows {
            if row.len() != width {
                return Err(LearnError::Data(format!(
                    "a row of {} values, want {width}",
                    row.len()
                )));
            }
            for (j, &x) in row.iter().enumerate() {
                sum[j] += x;
                sum2[j] += x * x;
            }
            n += 1;
        }
        if n == 0 {
            return Err(LearnError::Data("no rows to normalise".into()));
        }
        let nf = n as f64;
        let mean: Vec<f64> = sum.iter().map(|s| s / nf).collect();
        let std = sum2
            .iter()
            .zip(&mean)
            .map(|(s2, m)| (s2 / nf - m * m).max(0.0).sqrt().max(MIN_STD))
            .collect();
        Ok(Self { mean, std })
    }

    /// The column count.
    pub fn width(&self) -> usize {
        self.mean.len()
    }

    /// Checks a loaded normaliser: `width` columns, finite means, positive finite spreads.
    pub fn validate(&self, width: usize, what: &str) -> std::result::Result<(), String> {
        if self.mean.len() != width || self.std.len() != width {
            return Err(format!(
                "{what}: {} means and {} deviations, want {width} each",
                self.mean.len(),
                self.std.len()
            ));
        }
        if !self.mean.iter().all(|m| m.is_finite())
            || !self.std.iter().all(|s| s.is_finite() && *s >= MIN_STD)
        {
            return Err(format!(
                "{what}: means must be finite and deviations finite and >= {MIN_STD}"
            ));
        }
        Ok(())
    }

    /// Standardises one row into `out` (as `f32`, the network's type).
    pub fn apply_into(&self, row: &[f64], out: &mut Vec<f32>) {
        out.extend(
            row.iter()
                .zip(self.mean.iter().zip(&self.std))
                .map(|(x, (m, s))| ((x - m) / s) as f32),
        );
    }

    /// Undoes the standardisation of one row.
    pub fn invert(&self, z: &[f32]) -> Vec<f64> {
        z.iter()
            .zip(self.mean.iter().zip(&self.std))
            .map(|(z, (m, s))| f64::from(*z) * s + m)
            .collect()
    }
}
