//! A pointwise activation as a layer: caches its input for backward.
use crate::backend::{Activation, Backend};
use crate::error::Result;

#[derive(Clone, Copy, Debug)]
pub struct ActivationLayer(pub Activation);

pub struct ActivationCache<B: Backend> {
    x: B::Tensor,
}

impl<B: Backend> ActivationCache<B> {
    /// The cache of an activation whose input was `x` (a fused op's pre-activation).
    pub(crate) fn of_input(x: B::Tensor) -> Self {
        ActivationCache { x }
    }
    /// The activation's input.
    pub(crate) fn input(&self) -> &B::Tensor {
        &self.x
    }
}

impl ActivationLayer {
    pub fn forward<B: Backend>(
        &self,
        be: &B,
        x: &B::Tensor,
    ) -> Result<(B::Tensor, ActivationCache<B>)> {
        Ok((be.activation(self.0, x)?, ActivationCache { x: x.clone() }))
    }
    /// `skip + act(x)`, and the cache of act(x) (dL/dskip is dL/dy itself).
    pub fn forward_added<B: Backend>(
        &self,
        be: &B,
        skip: &B::Tensor,
        x: &B::Tensor,
    ) -> Result<(B::Tensor, ActivationCache<B>)> {
        Ok((be.add_activation(self.0, skip, x)?, ActivationCache { x: x.clone() }))
    }
    pub fn backward<B: Backend>(
        &self,
        be: &B,
        cache: &ActivationCache<B>,
        dy: &B::Tensor,
    ) -> Result<B::Tensor> {
        be.activation_backward(self.0, &cache.x, dy)
    }
}
