//! Reductions. A tensor is viewed as [outer, mid, inner] and summed over outer and inner,
//! which covers the full sum (mid = 1), bias gradients of linear layers ([rows, C] → [C]) and of
//! convolutions ([B, C, T] → [C]).
use super::super::TensorOps;
use crate::error::Result;

pub trait ReduceOps: TensorOps {
    /// Sum of all elements, as a [1] tensor.
    fn sum(&self, x: &Self::Tensor) -> Result<Self::Tensor>;
    /// Mean of all elements, as a [1] tensor.
    fn mean(&self, x: &Self::Tensor) -> Result<Self::Tensor>;
    /// Backward of sum and mean: every element of dL/dx is `s · dy[0]` (s = 1 or 1/n).
    fn broadcast_scalar(&self, dy: &Self::Tensor, shape: &[usize], s: f32) -> Result<Self::Tensor>;
    /// `out[m] (+)= Σ_{o,i} x[o, m, i]` for x viewed as [outer, mid, inner]; `out` has mid
    /// elements. With `accumulate` the sum is added to out (gradient accumulation).
    fn sum_outer_inner(
        &self,
        x: &Self::Tensor,
        outer: usize,
        mid: usize,
        inner: usize,
        out: &Self::Tensor,
        accumulate: bool,
    ) -> Result<()>;
}
