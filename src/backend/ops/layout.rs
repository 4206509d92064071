//! Layout ops along the last dimension, for skip connections and embeddings.
use super::super::{TensorMeta, TensorOps};
use crate::error::{Error, Result};

pub trait LayoutOps: TensorOps {
    /// [.., Da] ++ [.., Db] → [.., Da + Db]. Its backward is two `slice_last` calls.
    fn concat_last(&self, a: &Self::Tensor, b: &Self::Tensor) -> Result<Self::Tensor>;
    /// Columns start .. start + len of the last dimension.
    fn slice_last(&self, x: &Self::Tensor, start: usize, len: usize) -> Result<Self::Tensor>;
    /// Backward of `slice_last`: dy placed at columns start .. start + len of zeros of width `full`.
    fn slice_last_backward(
        &self,
        dy: &Self::Tensor,
        full: usize,
        start: usize,
    ) -> Result<Self::Tensor>;
    /// y = x + p broadcast over the leading dimension: x is [B, …] and p has the numel of one
    /// item (positional embeddings). Backward: dx = dy, dp = Σ_b dy[b].
    fn add_broadcast(&self, x: &Self::Tensor, p: &Self::Tensor) -> Result<Self::Tensor>;
    /// [A, B, C, D] → [A, C, B, D]: splits heads ([batch, time, heads, dim] → [batch, heads,
    /// time, dim]) and merges them back. Its backward is the same call on the gradient.
    fn swap_axes12(&self, x: &Self::Tensor) -> Result<Self::Tensor>;
    /// [A, B, C] → [A, C, B]: between time-major [B, T, C] and channels-first [B, C, T] (the
    /// conv layout). Its backward is the same call on the gradient.
    fn transpose_last2(&self, x: &Self::Tensor) -> Result<Self::Tensor> {
        let s = x.shape().to_vec();
        if s.len() != 3 {
            return Err(Error::shape(
                "transpose_last2",
                format!("expected a 3-D tensor, got {s:?}"),
            ));
        }
        let y = self.swap_axes12(&self.reshape(x, &[s[0], s[1], s[2], 1])?)?;
        self.reshape(&y, &[s[0], s[2], s[1]])
    }
    /// [A, B, C] → [B, A, C]: between the batch-major [B, C, T] and channel-major [C, B, T]
    /// conv layouts (`ConvLayout`). Its backward is the same call on the gradient.
    fn swap_leading2(&self, x: &Self::Tensor) -> Result<Self::Tensor> {
        let s = x.shape().to_vec();
        if s.len() != 3 {
            return Err(Error::shape("swap_leading2", format!("expected a 3-D tensor, got {s:?}")));
        }
        let y = self.swap_axes12(&self.reshape(x, &[1, s[0], s[1], s[2]])?)?;
        self.reshape(&y, &[s[1], s[0], s[2]])
    }
}

/// (rows, Da, Db) for a concat.
pub fn concat_dims(a: &[usize], b: &[usize]) -> Result<(usize, usize, usize)> {
    let bad = || {
        Error::shape("concat_last", format!("{a:?} and {b:?} differ outside the last dimension"))
    };
    if a.len() != b.len() || a.is_empty() || a[..a.len() - 1] != b[..b.len() - 1] {
        return Err(bad());
    }
    let (da, db) = (a[a.len() - 1], b[b.len() - 1]);
    Ok((a.iter().product::<usize>() / da.max(1), da, db))
}

/// (rows, D) for a slice, checking the range.
pub fn slice_dims(x: &[usize], start: usize, len: usize) -> Result<(usize, usize)> {
    let d = *x.last().ok_or_else(|| Error::shape("slice_last", "x is a scalar"))?;
    if len == 0 || start + len > d {
        return Err(Error::shape(
            "slice_last",
            format!("columns {start}..{} of {x:?}", start + len),
        ));
    }
    Ok((x.iter().product::<usize>() / d, d))
}

pub fn with_last(shape: &[usize], last: usize) -> Vec<usize> {
    let mut s = shape.to_vec();
    if let Some(l) = s.last_mut() {
        *l = last;
    }
    s
}
