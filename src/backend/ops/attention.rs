//! Attention: a numerically stable softmax over the last dimension with scale and key-padding
//! mask, and its backward; and the multi-head core on [B, T, D] projections
//! ([`AttentionOps::head_attention`]), which every backend can run as its composition
//! ([`composed_head_attention`]: heads split and merged with `LayoutOps::swap_axes12`, scores
//! and outputs as batched matmuls) and a backend may fuse.
use super::super::{TensorMeta, TensorOps};
use super::layout::LayoutOps;
use super::matmul::{MatmulOps, Transpose};
use crate::error::{Error, Result};

/// A key-padding mask: [batch, keys], 1 for a real key and 0 for padding, and how many
/// consecutive softmax rows belong to one batch item (heads × queries).
pub struct KeyMask<'a, T> {
    pub mask: &'a T,
    pub rows_per_item: usize,
}

pub trait AttentionOps: TensorOps + MatmulOps + LayoutOps {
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

    /// The core of multi-head attention ([`HeadAttention`]): per head P = softmax(scale·Q·Kᵀ)
    /// over the kept keys, O = P·V. Returns O merged back to [B, Tq, D] and what the backward
    /// needs beside the inputs and O: P [B·heads, Tq, Tk] where the backend composes the ops, a
    /// smaller summary where it fuses them (the GPU's log-sum-exp of each row, [B·heads, Tq]).
    fn head_attention(
        &self,
        x: &HeadAttention<'_, Self::Tensor>,
    ) -> Result<(Self::Tensor, Self::Tensor)>
    where
        Self: Sized,
    {
        composed_head_attention(self, x)
    }

    /// The gradients (dq, dk, dv) of [`Self::head_attention`], shaped as q, k and v, from its
    /// inputs, its output O, what it saved, and dL/dO [B, Tq, D].
    fn head_attention_backward(
        &self,
        x: &HeadAttention<'_, Self::Tensor>,
        out: &Self::Tensor,
        saved: &Self::Tensor,
        d_out: &Self::Tensor,
    ) -> Result<(Self::Tensor, Self::Tensor, Self::Tensor)>
    where
        Self: Sized,
    {
        let _ = out;
        composed_head_attention_backward(self, x, saved, d_out)
    }
}

/// The inputs of multi-head attention's core: projections q [B, Tq, D] and k, v [B, Tk, D],
/// split into `heads` heads of width D / heads, the key-padding mask [B, Tk] (1 keeps a key),
/// and the scale of the scores (1/√(D/heads) in the models).
pub struct HeadAttention<'a, T> {
    pub q: &'a T,
    pub k: &'a T,
    pub v: &'a T,
    pub key_mask: Option<&'a T>,
    pub heads: usize,
    pub scale: f32,
}

/// (batch, Tq, Tk, D) of a head attention, checking the shapes and that D splits into heads.
pub fn head_attention_dims(
    q: &[usize],
    k: &[usize],
    v: &[usize],
    heads: usize,
) -> Result<(usize, usize, usize, usize)> {
    let fits = q.len() == 3
        && k.len() == 3
        && k == v
        && q[0] == k[0]
        && q[2] == k[2]
        && heads > 0
        && q[2].is_multiple_of(heads);
    if !fits {
        return Err(Error::shape(
            "head_attention",
            format!("q {q:?}, k {k:?} and v {v:?} must be [B, T, D] with one B and D, D a multiple of {heads} heads"),
        ));
    }
    Ok((q[0], q[1], k[1], q[2]))
}

/// [B, T, D] → [B·H, T, D/H]
fn split_heads<B: LayoutOps>(be: &B, x: &B::Tensor, heads: usize) -> Result<B::Tensor> {
    let s = x.shape().to_vec();
    let x4 = be.reshape(x, &[s[0], s[1], heads, s[2] / heads])?;
    be.reshape(&be.swap_axes12(&x4)?, &[s[0] * heads, s[1], s[2] / heads])
}

/// [B·H, T, dh] → [B, T, H·dh]
fn merge_heads<B: LayoutOps>(be: &B, x: &B::Tensor, heads: usize) -> Result<B::Tensor> {
    let s = x.shape().to_vec();
    let x4 = be.reshape(x, &[s[0] / heads, heads, s[1], s[2]])?;
    be.reshape(&be.swap_axes12(&x4)?, &[s[0] / heads, s[1], heads * s[2]])
}

/// [`AttentionOps::head_attention`] from the backend's own ops: heads split, scores and outputs
/// as batched matmuls, the masked softmax between them.
pub fn composed_head_attention<B: AttentionOps>(
    be: &B,
    x: &HeadAttention<'_, B::Tensor>,
) -> Result<(B::Tensor, B::Tensor)> {
    let HeadAttention { q, k, v, key_mask, heads, scale } = *x;
    let (_, tq, _, _) = head_attention_dims(q.shape(), k.shape(), v.shape(), heads)?;
    let (qh, kh, vh) =
        (split_heads(be, q, heads)?, split_heads(be, k, heads)?, split_heads(be, v, heads)?);
    let scores = be.matmul(&qh, Transpose::No, &kh, Transpose::Yes, None)?;
    let mask = key_mask.map(|m| KeyMask { mask: m, rows_per_item: heads * tq });
    let probs = be.softmax(&scores, scale, mask)?;
    let o = be.matmul(&probs, Transpose::No, &vh, Transpose::No, None)?;
    Ok((merge_heads(be, &o, heads)?, probs))
}

/// [`AttentionOps::head_attention_backward`] from the backend's own ops and the forward's P.
pub fn composed_head_attention_backward<B: AttentionOps>(
    be: &B,
    x: &HeadAttention<'_, B::Tensor>,
    probs: &B::Tensor,
    d_out: &B::Tensor,
) -> Result<(B::Tensor, B::Tensor, B::Tensor)> {
    let HeadAttention { q, k, v, heads, scale, .. } = *x;
    let (b, tq, tk, _) = head_attention_dims(q.shape(), k.shape(), v.shape(), heads)?;
    super::super::expect_shape(
        "head_attention_backward",
        "probs",
        probs.shape(),
        &[b * heads, tq, tk],
    )?;
    super::super::expect_shape("head_attention_backward", "d_out", d_out.shape(), q.shape())?;
    let (qh, kh, vh) =
        (split_heads(be, q, heads)?, split_heads(be, k, heads)?, split_heads(be, v, heads)?);
    let d_o = split_heads(be, d_out, heads)?;
    let d_probs = be.matmul(&d_o, Transpose::No, &vh, Transpose::Yes, None)?;
    let d_v = be.matmul(probs, Transpose::Yes, &d_o, Transpose::No, None)?;
    let d_scores = be.softmax_backward(probs, &d_probs, scale)?;
    let d_q = be.matmul(&d_scores, Transpose::No, &kh, Transpose::No, None)?;
    let d_k = be.matmul(&d_scores, Transpose::Yes, &qh, Transpose::No, None)?;
    Ok((
        merge_heads(be, &d_q, heads)?,
        merge_heads(be, &d_k, heads)?,
        merge_heads(be, &d_v, heads)?,
    ))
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
