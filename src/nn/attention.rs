//! Multi-head attention (self and cross) with a key-padding mask, over any backend.
//! Q = x_q·W_qᵀ, K = x_kv·W_kᵀ, V = x_kv·W_vᵀ, split into H heads of D/H; per head
//! P = softmax(Q·Kᵀ/√(D/H), masked), O = P·V (the backend's `head_attention`); heads merged
//! and projected by W_o.
use super::linear::{Linear, LinearCache};
use super::param::{Param, ParamSet};
use crate::backend::{Backend, HeadAttention, TensorMeta};
use crate::error::{Error, Result};
use crate::rng::Rng;

pub struct MultiHeadAttention<B: Backend> {
    pub q: Linear<B>,
    pub k: Linear<B>,
    pub v: Linear<B>,
    pub out: Linear<B>,
    pub heads: usize,
}

/// Activations kept for backward.
pub struct AttentionCache<B: Backend> {
    q_in: LinearCache<B>,
    k_in: LinearCache<B>,
    v_in: LinearCache<B>,
    out_in: LinearCache<B>,
    /// the projections [B, Tq, D], [B, Tk, D], [B, Tk, D], the key mask
    q: B::Tensor,
    k: B::Tensor,
    v: B::Tensor,
    key_mask: Option<B::Tensor>,
    /// what `head_attention` saved for its backward (its output O is `out_in`'s input)
    saved: B::Tensor,
}

impl<B: Backend> MultiHeadAttention<B> {
    pub fn new(be: &B, name: &str, d: usize, heads: usize, rng: &mut Rng) -> Result<Self> {
        if heads == 0 || !d.is_multiple_of(heads) {
            return Err(Error::Invalid(format!(
                "{name}: model width {d} is not a multiple of {heads} heads"
            )));
        }
        Ok(MultiHeadAttention {
            q: Linear::new(be, &format!("{name}.q"), d, d, rng)?,
            k: Linear::new(be, &format!("{name}.k"), d, d, rng)?,
            v: Linear::new(be, &format!("{name}.v"), d, d, rng)?,
            out: Linear::new(be, &format!("{name}.out"), d, d, rng)?,
            heads,
        })
    }

    fn width(&self) -> usize {
        self.q.weight.shape()[0]
    }

    fn scale(&self) -> f32 {
        1.0 / ((self.width() / self.heads) as f32).sqrt()
    }

    /// x_q [B, Tq, D] attends to x_kv [B, Tk, D] (pass the same tensor for self-attention);
    /// `key_mask` is [B, Tk] with 1 for real keys.
    pub fn forward(
        &self,
        be: &B,
        x_q: &B::Tensor,
        x_kv: &B::Tensor,
        key_mask: Option<&B::Tensor>,
    ) -> Result<(B::Tensor, AttentionCache<B>)> {
        let (sq, skv) = (x_q.shape().to_vec(), x_kv.shape().to_vec());
        if sq.len() != 3
            || skv.len() != 3
            || sq[0] != skv[0]
            || sq[2] != self.width()
            || skv[2] != self.width()
        {
            return Err(Error::shape(
                "attention",
                format!(
                    "queries {sq:?} and keys {skv:?} must be [B, T, {}] with one B",
                    self.width()
                ),
            ));
        }
        let (q, q_in) = self.q.forward(be, x_q)?;
        let (k, k_in) = self.k.forward(be, x_kv)?;
        let (v, v_in) = self.v.forward(be, x_kv)?;
        let (o, saved) = be.head_attention(&HeadAttention {
            q: &q,
            k: &k,
            v: &v,
            key_mask,
            heads: self.heads,
            scale: self.scale(),
        })?;
        let (y, out_in) = self.out.forward(be, &o)?;
        let key_mask = key_mask.cloned();
        Ok((y, AttentionCache { q_in, k_in, v_in, out_in, q, k, v, key_mask, saved }))
    }

    /// Adds every parameter's gradient; returns (dL/dx_q, dL/dx_kv). For self-attention add them.
    pub fn backward(
        &self,
        be: &B,
        c: &AttentionCache<B>,
        dy: &B::Tensor,
    ) -> Result<(B::Tensor, B::Tensor)> {
        let (dx_q, dx_kv) = (be.zeros(c.q_in_shape())?, be.zeros(c.kv_input_shape())?);
        self.backward_into(be, c, dy, &dx_q, &dx_kv)?;
        Ok((dx_q, dx_kv))
    }

    /// [`Self::backward`] adding dL/dx_q into `dx_q` and dL/dx_kv into `dx_kv` (the same tensor
    /// for self-attention, or a residual's gradient): the projections' input gradients are
    /// summed by their matmuls, with no add passes.
    pub fn backward_into(
        &self,
        be: &B,
        c: &AttentionCache<B>,
        dy: &B::Tensor,
        dx_q: &B::Tensor,
        dx_kv: &B::Tensor,
    ) -> Result<()> {
        let d_o = self.out.backward(be, &c.out_in, dy)?;
        let inputs = HeadAttention {
            q: &c.q,
            k: &c.k,
            v: &c.v,
            key_mask: c.key_mask.as_ref(),
            heads: self.heads,
            scale: self.scale(),
        };
        let o = c.out_in.input(be)?;
        let (d_q, d_k, d_v) = be.head_attention_backward(&inputs, &o, &c.saved, &d_o)?;
        self.q.backward_into(be, &c.q_in, &d_q, dx_q)?;
        self.k.backward_into(be, &c.k_in, &d_k, dx_kv)?;
        self.v.backward_into(be, &c.v_in, &d_v, dx_kv)
    }
}

impl<B: Backend> AttentionCache<B> {
    fn q_in_shape(&self) -> &[usize] {
        self.q_in.input_shape()
    }
    /// The shape of the keys' and values' input (the memory of a cross-attention).
    pub fn kv_input_shape(&self) -> &[usize] {
        self.k_in.input_shape()
    }
}

impl<B: Backend> ParamSet<B> for MultiHeadAttention<B> {
    fn visit_params<'a>(&'a self, f: &mut dyn FnMut(&'a Param<B>)) {
        for l in [&self.q, &self.k, &self.v, &self.out] {
            l.visit_params(f);
        }
    }
}
