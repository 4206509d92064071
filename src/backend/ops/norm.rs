//! Layer norm over the last dimension: y = (x − mean)·rstd·γ + β, with mean and rstd per row
//! kept as the cached activations for backward (rstd = 1/√(var + eps), biased variance).
use super::super::TensorOps;
use crate::error::{Error, Result};

pub trait NormOps: TensorOps {
    /// x viewed as [rows, D]; returns (y, mean [rows], rstd [rows]).
    fn layer_norm(&self, x: &Self::Tensor, gamma: &Self::Tensor, beta: &Self::Tensor, eps: f32) -> Result<(Self::Tensor, Self::Tensor, Self::Tensor)>;
    /// Returns dL/dx and adds dL/dγ, dL/dβ into `dgamma`, `dbeta`.
    #[allow(clippy::too_many_arguments)]
    fn layer_norm_backward(&self, x: &Self::Tensor, gamma: &Self::Tensor, mean: &Self::Tensor, rstd: &Self::Tensor, dy: &Self::Tensor, dgamma: &Self::Tensor, dbeta: &Self::Tensor) -> Result<Self::Tensor>;
}

/// (rows, D) of a layer norm call, checking γ and β.
pub fn layer_norm_dims(op: &'static str, x: &[usize], gamma: &[usize], beta: &[usize]) -> Result<(usize, usize)> {
    let d = *x.last().ok_or_else(|| Error::shape(op, "x is a scalar"))?;
    if gamma != [d] || beta != [d] {
        return Err(Error::shape(op, format!("x {x:?} needs γ and β of [{d}], got {gamma:?} and {beta:?}")));
    }
    Ok((x.iter().product::<usize>() / d.max(1), d))
}
