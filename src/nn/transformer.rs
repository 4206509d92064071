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
use crate::backend::{Activation, Backend, TensorMeta};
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
    pub fn new(
        be: &B,
        name: &str,
        d: usize,
        heads: usize,
        ff: usize,
        self_attention: bool,
        cross_attention: bool,
        rng: &mut Rng,
    ) -> Result<Self> {
        let sub = |kind: &str, rng: &mut Rng| -> Result<_> {
            Ok((
                MultiHeadAttention::new(be, &format!("{name}.{kind}"), d, heads, rng)?,
                LayerNorm::new(be, &format!("{name}.{kind}_norm"), d)?,
            ))
        };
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
    pub fn forward(
        &self,
        be: &B,
        x: &B::Tensor,
        memory: Option<&B::Tensor>,
        key_mask: Option<&B::Tensor>,
    ) -> Result<(B::Tensor, BlockCache<B>)> {
        let mut h = x.clone();
        let self_attn = match &self.self_attn {
            Some((att, norm)) => {
                let (a, ac) = att.forward(be, &h, &h, key_mask)?;
                let (y, nc) = norm.forward_sum(be, &h, &a)?;
                h = y;
                Some((ac, nc))
            }
            None => None,
        };
        let cross_attn = match &self.cross_attn {
            Some((att, norm)) => {
                let mem = memory.ok_or_else(|| {
                    Error::Invalid("a cross-attention block needs a memory".into())
                })?;
                let (a, ac) = att.forward(be, &h, mem, None)?;
                let (y, nc) = norm.forward_sum(be, &h, &a)?;
                h = y;
                Some((ac, nc))
            }
            None => None,
        };
        let (f, ff_in, gelu) = self.ff_in.forward_activation(be, &h, GELU)?;
        let (f, ff_out) = self.ff_out.forward(be, &f)?;
        let (y, ff_norm) = self.ff_norm.forward_sum(be, &h, &f)?;
        Ok((y, BlockCache { self_attn, cross_attn, ff_in, gelu, ff_out, ff_norm }))
    }

    /// Returns dL/dx and, with cross-attention, dL/dmemory.
    pub fn backward(
        &self,
        be: &B,
        c: &BlockCache<B>,
        dy: &B::Tensor,
    ) -> Result<(B::Tensor, Option<B::Tensor>)> {
        // y = LN(h + FF(h)): the residual carries d_sum straight back, FF adds its own part
        // (each branch's input gradient is summed into the residual's by its last matmul)
        let d_sum = self.ff_norm.backward(be, &c.ff_norm, dy)?;
        let d_f = self.ff_out.backward_activation(be, &c.ff_out, &d_sum, GELU, &c.gelu)?;
        self.ff_in.backward_into(be, &c.ff_in, &d_f, &d_sum)?;
        let mut d_h = d_sum;
        let mut d_memory = None;
        if let (Some((att, norm)), Some((ac, nc))) = (&self.cross_attn, &c.cross_attn) {
            let d_sum = norm.backward(be, nc, &d_h)?;
            let d_mem = be.zeros(ac.kv_input_shape())?;
            att.backward_into(be, ac, &d_sum, &d_sum, &d_mem)?;
            d_h = d_sum;
            d_memory = Some(d_mem);
        }
        if let (Some((att, norm)), Some((ac, nc))) = (&self.self_attn, &c.self_attn) {
            let d_sum = norm.backward(be, nc, &d_h)?;
            att.backward_into(be, ac, &d_sum, &d_sum, &d_sum)?;
            d_h = d_sum;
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

/// MLD's skip transformer: `n` input blocks, a middle block and `n` output blocks; output block
/// i first maps concat(x, output of input block n−1−i) through Linear(2D → D). A final layer
/// norm closes it.
pub struct SkipTransformer<B: Backend> {
    pub input: Vec<TransformerBlock<B>>,
    pub middle: TransformerBlock<B>,
    pub output: Vec<(Linear<B>, TransformerBlock<B>)>,
    pub final_norm: LayerNorm<B>,
}

pub struct SkipCache<B: Backend> {
    input: Vec<BlockCache<B>>,
    middle: BlockCache<B>,
    output: Vec<(LinearCache<B>, BlockCache<B>)>,
    final_norm: LayerNormCache<B>,
    width: usize,
}

impl<B: Backend> SkipTransformer<B> {
    /// `layers` = 2n + 1 blocks (MLD uses 9); self- and/or cross-attention in every block.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        be: &B,
        name: &str,
        layers: usize,
        d: usize,
        heads: usize,
        ff: usize,
        self_attention: bool,
        cross_attention: bool,
        rng: &mut Rng,
    ) -> Result<Self> {
        if layers.is_multiple_of(2) {
            return Err(Error::Invalid(format!(
                "{name}: a skip transformer has an odd number of layers, not {layers}"
            )));
        }
        let n = layers / 2;
        let block = |tag: String, rng: &mut Rng| {
            TransformerBlock::new(
                be,
                &format!("{name}.{tag}"),
                d,
                heads,
                ff,
                self_attention,
                cross_attention,
                rng,
            )
        };
        let input = (0..n).map(|i| block(format!("in{i}"), rng)).collect::<Result<_>>()?;
        let middle = block("mid".into(), rng)?;
        let output = (0..n)
            .map(|i| {
                Ok((
                    Linear::new(be, &format!("{name}.skip{i}"), 2 * d, d, rng)?,
                    block(format!("out{i}"), rng)?,
                ))
            })
            .collect::<Result<_>>()?;
        Ok(SkipTransformer {
            input,
            middle,
            output,
            final_norm: LayerNorm::new(be, &format!("{name}.final_norm"), d)?,
        })
    }

    pub fn forward(
        &self,
        be: &B,
        x: &B::Tensor,
        memory: Option<&B::Tensor>,
        key_mask: Option<&B::Tensor>,
    ) -> Result<(B::Tensor, SkipCache<B>)> {
        let width = self.final_norm.gamma.value.shape()[0];
        let mut h = x.clone();
        let mut skips = Vec::new();
        let mut input = Vec::new();
        for blk in &self.input {
            let (y, c) = blk.forward(be, &h, memory, key_mask)?;
            input.push(c);
            skips.push(y.clone());
            h = y;
        }
        let (y, middle) = self.middle.forward(be, &h, memory, key_mask)?;
        h = y;
        let mut output = Vec::new();
        for (lin, blk) in &self.output {
            let skip = skips.pop().expect("one skip per output block");
            let (y, lc) = lin.forward(be, &be.concat_last(&h, &skip)?)?;
            let (y, bc) = blk.forward(be, &y, memory, key_mask)?;
            output.push((lc, bc));
            h = y;
        }
        let (y, final_norm) = self.final_norm.forward(be, &h)?;
        Ok((y, SkipCache { input, middle, output, final_norm, width }))
    }

    /// Returns dL/dx and, with cross-attention, dL/dmemory summed over the blocks.
    pub fn backward(
        &self,
        be: &B,
        c: &SkipCache<B>,
        dy: &B::Tensor,
    ) -> Result<(B::Tensor, Option<B::Tensor>)> {
        let mut d_memory: Option<B::Tensor> = None;
        let mut add_memory = |dm: Option<B::Tensor>| -> Result<()> {
            if let Some(dm) = dm {
                d_memory = Some(match d_memory.take() {
                    Some(acc) => be.add(&acc, &dm)?,
                    None => dm,
                });
            }
            Ok(())
        };
        let n = self.input.len();
        let mut d = self.final_norm.backward(be, &c.final_norm, dy)?;
        let mut d_skips: Vec<Option<B::Tensor>> = (0..n).map(|_| None).collect();
        for (i, ((lin, blk), (lc, bc))) in self.output.iter().zip(&c.output).enumerate().rev() {
            let (db, dm) = blk.backward(be, bc, &d)?;
            add_memory(dm)?;
            let d_cat = lin.backward(be, lc, &db)?;
            d = be.slice_last(&d_cat, 0, c.width)?;
            d_skips[n - 1 - i] = Some(be.slice_last(&d_cat, c.width, c.width)?);
        }
        let (dm_out, dm) = self.middle.backward(be, &c.middle, &d)?;
        add_memory(dm)?;
        d = dm_out;
        for (i, (blk, bc)) in self.input.iter().zip(&c.input).enumerate().rev() {
            if let Some(ds) = &d_skips[i] {
                d = be.add(&d, ds)?;
            }
            let (db, dm) = blk.backward(be, bc, &d)?;
            add_memory(dm)?;
            d = db;
        }
        Ok((d, d_memory))
    }
}

impl<B: Backend> ParamSet<B> for SkipTransformer<B> {
    fn visit_params<'a>(&'a self, f: &mut dyn FnMut(&'a Param<B>)) {
        for b in &self.input {
            b.visit_params(f);
        }
        self.middle.visit_params(f);
        for (l, b) in &self.output {
            l.visit_params(f);
            b.visit_params(f);
        }
        self.final_norm.visit_params(f);
    }
}
