//! Layer norm as a layer: γ (ones) and β (zeros) over the last dimension, eps 1e-5 as PyTorch.
use super::param::{Param, ParamSet};
use crate::backend::Backend;
use crate::error::Result;

pub struct LayerNorm<B: Backend> {
    pub gamma: Param<B>,
    pub beta: Param<B>,
    pub eps: f32,
}

pub struct LayerNormCache<B: Backend> {
    x: B::Tensor,
    mean: B::Tensor,
    rstd: B::Tensor,
}

impl<B: Backend> LayerNorm<B> {
    pub fn new(be: &B, name: &str, d: usize) -> Result<Self> {
        Ok(LayerNorm {
            gamma: Param::from_vec(be, format!("{name}.weight"), &vec![1.0; d], &[d])?,
            beta: Param::from_vec(be, format!("{name}.bias"), &vec![0.0; d], &[d])?,
            eps: 1e-5,
        })
    }
    pub fn forward(&self, be: &B, x: &B::Tensor) -> Result<(B::Tensor, LayerNormCache<B>)> {
        let (y, mean, rstd) = be.layer_norm(x, &self.gamma.value, &self.beta.value, self.eps)?;
        Ok((y, LayerNormCache { x: x.clone(), mean, rstd }))
    }
    /// The norm of a + r (a residual connection): [`NormOps::add_layer_norm`].
    pub fn forward_sum(
        &self,
        be: &B,
        a: &B::Tensor,
        r: &B::Tensor,
    ) -> Result<(B::Tensor, LayerNormCache<B>)> {
        let (x, y, mean, rstd) =
            be.add_layer_norm(a, r, &self.gamma.value, &self.beta.value, self.eps)?;
        Ok((y, LayerNormCache { x, mean, rstd }))
    }
    pub fn backward(&self, be: &B, c: &LayerNormCache<B>, dy: &B::Tensor) -> Result<B::Tensor> {
        be.layer_norm_backward(
            &c.x,
            &self.gamma.value,
            &c.mean,
            &c.rstd,
            dy,
            (!self.gamma.is_frozen()).then_some((&self.gamma.grad, &self.beta.grad)),
        )
    }
}

impl<B: Backend> ParamSet<B> for LayerNorm<B> {
    fn visit_params<'a>(&'a self, f: &mut dyn FnMut(&'a Param<B>)) {
        f(&self.gamma);
        f(&self.beta);
    }
}
