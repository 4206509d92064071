//! Layer norm over the last dimension: y = (x − mean)·rstd·γ + β, with mean and rstd per row
//! kept as the cached activations for backward (rstd = 1/√(var + eps), biased variance).
//!
//! Instance norm over time, non-affine (as Motion Puzzle's): x is [B, T, C], each (b, c) is
//! normalised over its T frames; mean and rstd [B, C] are cached. AdaIN then applies a
//! per-item scale and shift from the style code: y = x̂·(1 + γ[b, c]) + β[b, c].
use super::super::{ElementwiseOps, TensorOps};
use crate::error::{Error, Result};

pub trait NormOps: TensorOps {
    /// x viewed as [rows, D]; returns (y, mean [rows], rstd [rows]).
    fn layer_norm(
        &self,
        x: &Self::Tensor,
        gamma: &Self::Tensor,
        beta: &Self::Tensor,
        eps: f32,
    ) -> Result<(Self::Tensor, Self::Tensor, Self::Tensor)>;
    /// The layer norm of a + r, a residual connection into its norm, with the sum returned
    /// too (the norm's input, which its backward reads): (a + r, y, mean, rstd). The GPU adds
    /// in the norm's kernel, where a separate add would be one more launch and pass.
    #[allow(clippy::type_complexity)]
    fn add_layer_norm(
        &self,
        a: &Self::Tensor,
        r: &Self::Tensor,
        gamma: &Self::Tensor,
        beta: &Self::Tensor,
        eps: f32,
    ) -> Result<(Self::Tensor, Self::Tensor, Self::Tensor, Self::Tensor)>
    where
        Self: ElementwiseOps,
    {
        add_then_layer_norm(self, a, r, gamma, beta, eps)
    }
    /// Returns dL/dx and, where `param_grads` is (dgamma, dbeta), adds dL/dγ and dL/dβ into
    /// them; `None` for frozen γ and β, whose column sums then are not computed.
    fn layer_norm_backward(
        &self,
        x: &Self::Tensor,
        gamma: &Self::Tensor,
        mean: &Self::Tensor,
        rstd: &Self::Tensor,
        dy: &Self::Tensor,
        param_grads: Option<(&Self::Tensor, &Self::Tensor)>,
    ) -> Result<Self::Tensor>;

    /// x [B, T, C]; returns (x̂, mean [B, C], rstd [B, C]).
    fn instance_norm(
        &self,
        x: &Self::Tensor,
        eps: f32,
    ) -> Result<(Self::Tensor, Self::Tensor, Self::Tensor)>;
    fn instance_norm_backward(
        &self,
        x: &Self::Tensor,
        mean: &Self::Tensor,
        rstd: &Self::Tensor,
        dy: &Self::Tensor,
    ) -> Result<Self::Tensor>;
    /// x̂ [B, T, C], γ and β [B, C] → x̂·(1 + γ) + β.
    fn adain(
        &self,
        xhat: &Self::Tensor,
        gamma: &Self::Tensor,
        beta: &Self::Tensor,
    ) -> Result<Self::Tensor>;
    /// Returns (dL/dx̂, dL/dγ, dL/dβ).
    fn adain_backward(
        &self,
        xhat: &Self::Tensor,
        gamma: &Self::Tensor,
        dy: &Self::Tensor,
    ) -> Result<(Self::Tensor, Self::Tensor, Self::Tensor)>;
}

/// [`NormOps::add_layer_norm`] as two ops: the add, then the norm of the sum.
#[allow(clippy::type_complexity)]
pub fn add_then_layer_norm<B: NormOps + ElementwiseOps + ?Sized>(
    be: &B,
    a: &B::Tensor,
    r: &B::Tensor,
    gamma: &B::Tensor,
    beta: &B::Tensor,
    eps: f32,
) -> Result<(B::Tensor, B::Tensor, B::Tensor, B::Tensor)> {
    let sum = be.add(a, r)?;
    let (y, mean, rstd) = be.layer_norm(&sum, gamma, beta, eps)?;
    Ok((sum, y, mean, rstd))
}

/// (B, T, C) of an instance norm or AdaIN call; `per_item` shapes must be [B, C].
pub fn instance_dims(
    op: &'static str,
    x: &[usize],
    per_item: &[&[usize]],
) -> Result<(usize, usize, usize)> {
    if x.len() != 3 {
        return Err(Error::shape(op, format!("x {x:?} must be [B, T, C]")));
    }
    for s in per_item {
        if *s != [x[0], x[2]] {
            return Err(Error::shape(
                op,
                format!("x {x:?} needs per-item tensors of [{}, {}], got {s:?}", x[0], x[2]),
            ));
        }
    }
    Ok((x[0], x[1], x[2]))
}

/// (rows, D) of a layer norm call, checking γ and β.
pub fn layer_norm_dims(
    op: &'static str,
    x: &[usize],
    gamma: &[usize],
    beta: &[usize],
) -> Result<(usize, usize)> {
    let d = *x.last().ok_or_else(|| Error::shape(op, "x is a scalar"))?;
    if gamma != [d] || beta != [d] {
        return Err(Error::shape(
            op,
            format!("x {x:?} needs γ and β of [{d}], got {gamma:?} and {beta:?}"),
        ));
    }
    Ok((x.iter().product::<usize>() / d.max(1), d))
}
