//! Temporal convolution layer over [batch, channels, time] (or [channels, batch, time], as its
//! spec's layout says).
use super::activation::{ActivationCache, ActivationLayer};
use super::param::{Param, ParamSet};
use crate::backend::{Backend, Conv1dSpec, InputGrad};
use crate::error::{Error, Result};
use crate::rng::Rng;

pub struct Conv1d<B: Backend> {
    pub weight: Param<B>,
    pub bias: Param<B>,
    pub spec: Conv1dSpec,
}

pub struct Conv1dCache<B: Backend> {
    x: B::Tensor,
    /// what the backend kept of the forward for the backward (`Conv1dOps::conv1d_saving`)
    saved: Option<B::Tensor>,
}

impl<B: Backend> Conv1d<B> {
    pub fn new(
        be: &B,
        name: &str,
        c_in: usize,
        c_out: usize,
        kernel: usize,
        spec: Conv1dSpec,
        rng: &mut Rng,
    ) -> Result<Self> {
        let fan_in = c_in * kernel;
        Ok(Conv1d {
            weight: Param::uniform_fan_in(
                be,
                format!("{name}.weight"),
                &[c_out, c_in, kernel],
                fan_in,
                rng,
            )?,
            bias: Param::uniform_fan_in(be, format!("{name}.bias"), &[c_out], fan_in, rng)?,
            spec,
        })
    }

    pub fn forward(&self, be: &B, x: &B::Tensor) -> Result<(B::Tensor, Conv1dCache<B>)> {
        // frozen weights need no columns of x in the backward: nothing is kept for it
        let (y, saved) = if self.weight.is_frozen() {
            (be.conv1d(x, &self.weight.value, Some(&self.bias.value), self.spec)?, None)
        } else {
            be.conv1d_saving(x, &self.weight.value, Some(&self.bias.value), self.spec)?
        };
        Ok((y, Conv1dCache { x: x.clone(), saved }))
    }

    /// A residual branch: `x + act(conv(x))` (Cin = Cout), with the convolution's and the
    /// activation's caches; the backend forms the sum as it lays the convolution's output out
    /// where it can ([`crate::backend::Conv1dOps::conv1d_residual_saving`]).
    pub fn forward_residual(
        &self,
        be: &B,
        x: &B::Tensor,
        act: ActivationLayer,
    ) -> Result<(B::Tensor, Conv1dCache<B>, ActivationCache<B>)> {
        if self.weight.is_frozen() {
            let (y, cache) = self.forward(be, x)?;
            let (sum, act_cache) = act.forward_added(be, x, &y)?;
            return Ok((sum, cache, act_cache));
        }
        let (y, sum, saved) = be.conv1d_residual_saving(
            x,
            &self.weight.value,
            Some(&self.bias.value),
            self.spec,
            act.0,
        )?;
        Ok((sum, Conv1dCache { x: x.clone(), saved }, ActivationCache::of_input(y)))
    }

    /// [`Self::backward_into`] of a residual branch from `d` = dL/d(the sum), through the
    /// activation whose cache [`Self::forward_residual`] returned
    /// ([`crate::backend::Conv1dOps::conv1d_backward_through`]).
    pub fn backward_residual_into(
        &self,
        be: &B,
        cache: &Conv1dCache<B>,
        d: &B::Tensor,
        act: ActivationLayer,
        act_cache: &ActivationCache<B>,
        dx: InputGrad<'_, B::Tensor>,
    ) -> Result<Option<B::Tensor>> {
        be.conv1d_backward_through(
            &cache.x,
            cache.saved.as_ref(),
            &self.weight.value,
            d,
            (act.0, act_cache.input()),
            self.spec,
            self.weight_grad(),
            self.bias_grad(),
            dx,
        )
    }

    /// The gradients the backward adds into: None for frozen parameters, whose gradients are
    /// not computed.
    fn weight_grad(&self) -> Option<&B::Tensor> {
        (!self.weight.is_frozen()).then_some(&self.weight.grad)
    }
    fn bias_grad(&self) -> Option<&B::Tensor> {
        (!self.bias.is_frozen()).then_some(&self.bias.grad)
    }

    /// Adds the parameters' gradients; returns dL/dx.
    pub fn backward(&self, be: &B, cache: &Conv1dCache<B>, dy: &B::Tensor) -> Result<B::Tensor> {
        self.backward_into(be, cache, dy, InputGrad::New)?
            .ok_or_else(|| Error::Invalid("conv1d_backward returned no dx".into()))
    }

    /// Adds the parameters' gradients, and dL/dx as `dx` asks (returned only for
    /// [`InputGrad::New`]).
    pub fn backward_into(
        &self,
        be: &B,
        cache: &Conv1dCache<B>,
        dy: &B::Tensor,
        dx: InputGrad<'_, B::Tensor>,
    ) -> Result<Option<B::Tensor>> {
        be.conv1d_backward(
            &cache.x,
            cache.saved.as_ref(),
            &self.weight.value,
            dy,
            self.spec,
            self.weight_grad(),
            self.bias_grad(),
            dx,
        )
    }
}

impl<B: Backend> ParamSet<B> for Conv1d<B> {
    fn visit_params<'a>(&'a self, f: &mut dyn FnMut(&'a Param<B>)) {
        f(&self.weight);
        f(&self.bias);
    }
}
