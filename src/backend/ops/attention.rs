//! The pieces of attention that are not matmuls: a numerically stable softmax over the last
//! dimension with scale and key-padding mask, and its backward. (Heads are split and merged
//! with `LayoutOps::swap_axes12`; scores and outputs are batched matmuls.)
use super::super::TensorOps;
use crate::error::{Error, Result};

/// A key-padding mask: [batch, keys], 1 for a real key and 0 for padding, and how many
/// consecutive softmax rows belong to one batch item (heads × queries).
pub struct KeyMask<'a, T> {
    pub mask: &'a T,
    pub rows_per_item: usize,
}

pub trait AttentionOps: TensorOps {
    /// y = softmax(scale·x) over the last dimension, masked keys getting 0. A row whose keys are
    /// all masked is all 0 (not NaN).
    fn softmax(
        &self,
        x: &Self::Tensor,
        scale: f32,
        mask: Option<KeyMask<'_, Self::Tensor>>,
    ) -> Result<Self::Tensor>;
    /// dL/dx = scale·y ⊙ (dy − Σ_k dy·y) per row, from the forward's output y.
    fn softmax_backward(
        &self,
        y: &Self::Tensor,
        dy: &Self::Tensor,
        scale: f32,
    ) -> Result<Self::Tensor>;
}

/// (rows, length) of a softmax, checking the mask.
pub fn softmax_dims<T: super::super::TensorMeta>(
    x: &[usize],
    mask: Option<&KeyMask<'_, T>>,
) -> Result<(usize, usize)> {
    let l = *x.last().ok_or_else(|| Error::shape("softmax", "x is a scalar"))?;
    let rows = x.iter().product::<usize>() / l.max(1);
    if let Some(m) = mask {
        let ms = m.mask.shape();
        if ms.len() != 2 || ms[1] != l || m.rows_per_item == 0 || ms[0] * m.rows_per_item != rows {
            return Err(Error::shape(
                "softmax",
                format!(
                    "mask {ms:?} with {} rows per item does not fit scores {x:?}",
                    m.rows_per_item
                ),
            ));
        }
    }
    Ok((rows, l))
}
