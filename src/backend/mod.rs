//! The backend abstraction. Layers and models are written once over [`Backend`]; the GPU runtime
//! ([`gpu::GpuBackend`], WGSL kernels through wgpu) and the plain-Rust reference
//! ([`cpu::CpuBackend`]) both implement it, so a whole training step can be compared GPU
//! against CPU.
//!
//! Each op family has one file in `ops/` (its trait, its parameter types and its shape checks),
//! one in `cpu/` (the reference loops) and one in `gpu/ops/` (the launcher), mirroring the WGSL
//! file of the same name in `wgsl/`.

pub mod cpu;
pub mod gpu;
pub mod ops;

pub use ops::activation::{Activation, ActivationOps};
pub use ops::attention::{AttentionOps, HeadAttention, KeyMask};
pub use ops::conv1d::{Conv1dOps, Conv1dSpec, ConvLayout, InputGrad, Padding};
pub use ops::elementwise::ElementwiseOps;
pub use ops::graph::GraphOps;
pub use ops::kinematics::KinematicsOps;
pub use ops::layout::LayoutOps;
pub use ops::loss::LossOps;
pub use ops::matmul::{MatmulOps, Transpose};
pub use ops::norm::NormOps;
pub use ops::optim::{AdamWHyper, OptimOps};
pub use ops::random::RandomOps;
pub use ops::reduce::ReduceOps;
pub use ops::temporal::TemporalOps;

use crate::error::Result;

/// Storage types of tensor elements. Only f32 is implemented; f16 storage (through `half`) is
/// the planned second entry and every buffer size goes through [`DType::size`] for that reason.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum DType {
    F32,
}

impl DType {
    pub fn size(self) -> usize {
        match self {
            DType::F32 => 4,
        }
    }
}

/// What every tensor type knows about itself.
pub trait TensorMeta {
    fn shape(&self) -> &[usize];
    fn dtype(&self) -> DType {
        DType::F32
    }
    fn numel(&self) -> usize {
        self.shape().iter().product()
    }
}

/// Creating, filling and reading tensors.
pub trait TensorOps {
    type Tensor: TensorMeta + Clone + std::fmt::Debug;

    /// A human-readable name of the device, e.g. "llvmpipe (LLVM 19.1.7, 256 bits) [Vulkan, Cpu]".
    fn device_name(&self) -> String;
    /// A tensor of `shape` holding `data` (on this backend's device, hence `&self`).
    #[allow(clippy::wrong_self_convention)]
    fn from_slice(&self, data: &[f32], shape: &[usize]) -> Result<Self::Tensor>;
    fn zeros(&self, shape: &[usize]) -> Result<Self::Tensor>;
    /// Overwrites every element with `value`.
    fn fill(&self, t: &Self::Tensor, value: f32) -> Result<()>;
    /// Overwrites the tensor's contents; `data.len()` must equal its numel.
    fn write(&self, t: &Self::Tensor, data: &[f32]) -> Result<()>;
    /// Copies `len` elements of `src`, from element `src_start` on, into `dst` from element
    /// `dst_start` on.
    fn copy_range(
        &self,
        src: &Self::Tensor,
        src_start: usize,
        dst: &Self::Tensor,
        dst_start: usize,
        len: usize,
    ) -> Result<()>;
    /// Copies the contents of `src` into `dst` (same numel).
    fn copy(&self, src: &Self::Tensor, dst: &Self::Tensor) -> Result<()> {
        expect_same_numel("copy", &[src.numel()], &[dst.numel()])?;
        self.copy_range(src, 0, dst, 0, src.numel())
    }
    /// Reads a tensor back to the host. On the GPU this submits the pending work and waits.
    fn to_vec(&self, t: &Self::Tensor) -> Result<Vec<f32>>;
    /// Gives the same data a new shape with the same numel (no copy).
    fn reshape(&self, t: &Self::Tensor, shape: &[usize]) -> Result<Self::Tensor>;
    /// Submits pending work without waiting for it (no-op on the CPU).
    fn flush(&self) -> Result<()> {
        Ok(())
    }
    /// Submits pending work and waits until it has run (no-op on the CPU): for timing.
    fn finish(&self) -> Result<()> {
        Ok(())
    }
}

/// Everything a layer or a model may call.
pub trait Backend:
    TensorOps
    + MatmulOps
    + ElementwiseOps
    + ActivationOps
    + Conv1dOps
    + ReduceOps
    + LossOps
    + OptimOps
    + NormOps
    + RandomOps
    + LayoutOps
    + AttentionOps
    + GraphOps
    + TemporalOps
    + KinematicsOps
{
}

impl<B> Backend for B where
    B: TensorOps
        + MatmulOps
        + ElementwiseOps
        + ActivationOps
        + Conv1dOps
        + ReduceOps
        + LossOps
        + OptimOps
        + NormOps
        + RandomOps
        + LayoutOps
        + AttentionOps
        + GraphOps
        + TemporalOps
        + KinematicsOps
{
}

/// Checks that a tensor has exactly `expected` as shape.
pub fn expect_shape(op: &'static str, what: &str, got: &[usize], expected: &[usize]) -> Result<()> {
    if got != expected {
        return Err(crate::error::Error::shape(
            op,
            format!("{what} has shape {got:?}, expected {expected:?}"),
        ));
    }
    Ok(())
}

/// Checks that two tensors have the same number of elements, for elementwise ops.
pub fn expect_same_numel(op: &'static str, a: &[usize], b: &[usize]) -> Result<usize> {
    let (na, nb) = (a.iter().product::<usize>(), b.iter().product::<usize>());
    if na != nb || a != b {
        return Err(crate::error::Error::shape(
            op,
            format!("operands have shapes {a:?} and {b:?}"),
        ));
    }
    Ok(na)
}

/// Checks that `len` elements from `src_start` lie inside a source of `src_numel` elements, and
/// from `dst_start` inside a destination of `dst_numel` ([`TensorOps::copy_range`]).
pub fn check_copy_range(
    src_numel: usize,
    src_start: usize,
    dst_numel: usize,
    dst_start: usize,
    len: usize,
) -> Result<()> {
    let inside =
        |start: usize, numel: usize| start.checked_add(len).is_some_and(|end| end <= numel);
    if !inside(src_start, src_numel) || !inside(dst_start, dst_numel) {
        return Err(crate::error::Error::shape(
            "copy_range",
            format!(
                "{len} elements from {src_start} of {src_numel} into {dst_start} of {dst_numel}"
            ),
        ));
    }
    Ok(())
}

/// Every op trait, for `use gpu_style::backend::prelude::*`.
pub mod prelude {
    pub use super::{
        ActivationOps, AttentionOps, Backend, Conv1dOps, ElementwiseOps, GraphOps, KinematicsOps,
        LayoutOps, LossOps, MatmulOps, NormOps, OptimOps, RandomOps, ReduceOps, TemporalOps,
        TensorMeta, TensorOps,
    };
}
