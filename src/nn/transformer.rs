//! A post-norm transformer block (as MLD's): an optional self-attention sublayer, an optional
//! cross-attention sublayer attending to a memory, and a feed-forward sublayer with GELU, each
//! as x ← LayerNorm(x + sublayer(x)). The manifold's decoder uses cross-attention only (hip
//! tokens as queries, z as keys and values); its encoder uses self-attention only.
use super::activation::ActivationCache;
use super::attention::{AttentionCache, MultiHeadAttention};
use super::linear::{Linear, LinearCache};
use super::norm::{LayerNorm, LayerNormCache};
use super::param::{Param, ParamSet};
use super::ActivationLayer;
use crate::backend::{Activation, Backend};
use crate::error::{Error, Result};
use crate::rng::Rng;

pub struct TransformerBlock<B: Backend> {
    pub self_attn: Option<(MultiHeadAttention<B>, LayerNorm<B>)>,
    pub cross_attn: Option<(MultiHeadAttention<B>, LayerNorm<B>)>,
    pub ff_in: Linear<B>,
    pub ff_out: Linear<B>,
    pub ff_norm: LayerNorm<B>,
}

pub struct BlockCache<B: Backend> {
    self_attn: Option<(AttentionCache<B>, LayerNormCache<B>)>,
    cross_attn: Option<(AttentionCache<B>, LayerNormCache<B>)>,
    ff_in: LinearCache<B>,
    gelu: ActivationCache<B>,
    ff_out: LinearCache<B>,
    ff_norm: LayerNormCache<B>,
}

const GELU: ActivationLayer = ActivationLayer(Activation::Gelu);

impl<B: Backend> TransformerBlock<B> {
    pub fn new(be: &B, name: &str, d: usize, heads: usize, ff: usize, self_attention: bool, cross_attention: bool, rng: &mut Rng) -> Result<Self> {
        let sub = |kind: &str, rng: &mut Rng| -> Result<_> { Ok((MultiHeadAttention::new(be, &format!("{name}.{kind}"), d, heads, rng)?, LayerNorm::new(be, &format!("{name}.{kind}_norm"), d)?)) };
        Ok(TransformerBlock {
            self_attn: if self_attention { Some(sub("self_attn", rng)?) } else { None },
            cross_attn: if cross_attention { Some(sub("cross_attn", rng)?) } else { None },
            ff_in: Linear::new(be, &format!("{name}.ff_in"), d, ff, rng)?,
            ff_out: Linear::new(be, &format!("{name}.ff_out"), ff, d, rng)?,
            ff_norm: LayerNorm::new(be, &format!("{name}.ff_norm"), d)?,
        })
    }

    /// x [B, T, D]; `memory` [B, Tm, D] for cross-attention; `key_mask` masks the keys of the
    /// self-attention ([B, T]).
    pub fn forward(&self, be: &B, x: &B::Tensor, memory: Option<&B::Tensor>, key_mask: Option<&B::Tensor>) -> Result<(B::Tensor, BlockCache<B>)> {
        let mut h = x.clone();
        let self_attn = match &self.self_attn {
            Some((att, norm)) => {
                let (a, ac) = att.forward(be, &h, &h, key_mask)?;
                let (y, nc) = norm.forward(be, &be.add(&h, &a)?)?;
                h = y;
                Some((ac, nc))
            }
            None => None,
        };
        let cross_attn = match &self.cross_attn {
            Some((att, norm)) => {
                let mem = memory.ok_or_else(|| Error::Invalid("a cross-attention block needs a memory".into()))?;
                let (a, ac) = att.forward(be, &h, mem, None)?;
                let (y, nc) = norm.forward(be, &be.add(&h, &a)?)?;
                h = y;
                Some((ac, nc))
            }
            None => None,
        };
        let (f, ff_in) = self.ff_in.forward(be, &h)?;
        let (f, gelu) = GELU.forward(be, &f)?;
        let (f, ff_out) = self.ff_out.forward(be, &f)?;
        let (y, ff_norm) = self.ff_norm.forward(be, &be.add(&h, &f)?)?;
        Ok((y, BlockCache { self_attn, cross_attn, ff_in, gelu, ff_out, ff_norm }))
    }

    /// Returns dL/dx and, with cross-attention, dL/dmemory.
    pub fn backward(&self, be: &B, c: &BlockCache<B>, dy: &B::Tensor) -> Result<(B::Tensor, Option<B::Tensor>)> {
        // y = LN(h + FF(h)): the residual carries d_sum straight back, FF adds its own part
        let d_sum = self.ff_norm.backward(be, &c.ff_norm, dy)?;
        let d_f = self.ff_out.backward(be, &c.ff_out, &d_sum)?;
        let d_f = GELU.backward(be, &c.gelu, &d_f)?;
        let d_f = self.ff_in.backward(be, &c.ff_in, &d_f)?;
        let mut d_h = be.add(&d_sum, &d_f)?;
        let mut d_memory = None;
        if let (Some((att, norm)), Some((ac, nc))) = (&self.cross_attn, &c.cross_attn) {
            let d_sum = norm.backward(be, nc, &d_h)?;
            let (d_q, d_mem) = att.backward(be, ac, &d_sum)?;
            d_h = be.add(&d_sum, &d_q)?;
            d_memory = Some(d_mem);
        }
        if let (Some((att, norm)), Some((ac, nc))) = (&self.self_attn, &c.self_attn) {
            let d_sum = norm.backward(be, nc, &d_h)?;
            let (d_q, d_kv) = att.backward(be, ac, &d_sum)?;
            d_h = be.add(&be.add(&d_sum, &d_q)?, &d_kv)?;
        }
        Ok((d_h, d_memory))
    }
}

impl<B: Backend> ParamSet<B> for TransformerBlock<B> {
    fn visit_params<'a>(&'a self, f: &mut dyn FnMut(&'a Param<B>)) {
        for (att, norm) in self.self_attn.iter().chain(&self.cross_attn) {
            att.visit_params(f);
            norm.visit_params(f);
        }
        self.ff_in.visit_params(f);
        self.ff_out.visit_params(f);
        self.ff_norm.visit_params(f);
    }
}
