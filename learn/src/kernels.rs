//! Fused element-wise CPU kernels for the network's hidden layers, as candle custom ops.
//!
//! candle's autograd spends about half of an epoch of the paper's network on element-wise
//! passes over the `(rows, 100)` activations (bias broadcast, ReLU, and three passes for the
//! ReLU's gradient), each into a fresh buffer. These kernels do each in one pass.

use candle_core::{CpuStorage, CustomOp2, Layout, Shape};

fn contiguous_f32<'a>(
    s: &'a CpuStorage,
    l: &Layout,
    op: &'static str,
) -> candle_core::Result<&'a [f32]> {
    match (s, l.contiguous_offsets()) {
        (CpuStorage::F32(v), Some((a, b))) => Ok(&v[a..b]),
        _ => Err(candle_core::Error::Msg(format!(
            "{op}: wants a contiguous f32 tensor"
        ))),
    }
}

/// `relu(x + b)` for `x` of shape `(rows, cols)` and `b` of shape `(cols)`.
#[derive(Debug, Clone, Copy)]
pub struct BiasRelu;

impl CustomOp2 for BiasRelu {
    fn name(&self) -> &'static str {
        "bias-relu"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let x = contiguous_f32(s1, l1, self.name())?;
        let b = contiguous_f32(s2, l2, self.name())?;
        let cols = b.len();
        if l1.dims().len() != 2 || l1.dims()[1] != cols || l2.dims().len() != 1 {
            return Err(candle_core::Error::Msg(format!(
                "bias-relu: x {:?} and bias {:?} do not match",
                l1.dims(),
                l2.dims()
            )));
        }
        let mut out = Vec::with_capacity(x.len());
        for row in x.chunks_exact(cols) {
            out.extend(row.iter().zip(b).map(|(x, b)| (x + b).max(0.0)));
        }
        Ok((CpuStorage::F32(out), l1.shape().clone()))
    }
}

/// The ReLU's backward pass: `grad` where the layer's output `a` is positive, 0 elsewhere
/// (both of the same shape).
#[derive(Debug, Clone, Copy)]
pub struct ReluMask;

impl CustomOp2 for ReluMask {
    fn name(&self) -> &'static str {
        "relu-mask"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let g = contiguous_f32(s1, l1, self.name())?;
        let a = contiguous_f32(s2, l2, self.name())?;
        if l1.dims() != l2.dims() {
            return Err(candle_core::Error::Msg(format!(
                "relu-mask: gradient {:?} and activation {:?} differ",
                l1.dims(),
                l2.dims()
            )));
        }
        let out = g
            .iter()
            .zip(a)
            .map(|(g, a)| if *a > 0.0 { *g } else { 0.0 })
            .collect();
        Ok((CpuStorage::F32(out), l1.shape().clone()))
    }
}
