//! y = x·Wᵀ + b over the last dimension, W stored [out, in] as in PyTorch.
use super::activation::{ActivationCache, ActivationLayer};
use super::param::{Param, ParamSet};
use crate::backend::{Backend, TensorMeta, Transpose};
use crate::error::{Error, Result};
use crate::rng::Rng;

pub struct Linear<B: Backend> {
    pub weight: Param<B>,
    pub bias: Param<B>,
}

pub struct LinearCache<B: Backend> {
    /// The input, flattened to [rows, in].
    x: B::Tensor,
    input_shape: Vec<usize>,
}

impl<B: Backend> LinearCache<B> {
    /// The shape of the input the forward saw.
    pub fn input_shape(&self) -> &[usize] {
        &self.input_shape
    }

    /// The input the forward saw, in its shape.
    pub fn input(&self, be: &B) -> Result<B::Tensor> {
        be.reshape(&self.x, &self.input_shape)
    }
}

impl<B: Backend> Linear<B> {
    pub fn new(be: &B, name: &str, d_in: usize, d_out: usize, rng: &mut Rng) -> Result<Self> {
        Ok(Linear {
            weight: Param::uniform_fan_in(be, format!("{name}.weight"), &[d_out, d_in], d_in, rng)?,
            bias: Param::uniform_fan_in(be, format!("{name}.bias"), &[d_out], d_in, rng)?,
        })
    }

    fn dims(&self) -> (usize, usize) {
        (self.weight.shape()[1], self.weight.shape()[0])
    }

    pub fn forward(&self, be: &B, x: &B::Tensor) -> Result<(B::Tensor, LinearCache<B>)> {
        let (out_shape, cache) = self.flatten_input(be, x)?;
        let y = be.matmul(
            &cache.x,
            Transpose::No,
            &self.weight.value,
            Transpose::Yes,
            Some(&self.bias.value),
        )?;
        Ok((be.reshape(&y, &out_shape)?, cache))
    }

    /// `act(x·Wᵀ + b)` in one product where the backend fuses them
    /// ([`crate::backend::MatmulOps::matmul_activation`]), with both layers' caches.
    pub fn forward_activation(
        &self,
        be: &B,
        x: &B::Tensor,
        act: ActivationLayer,
    ) -> Result<(B::Tensor, LinearCache<B>, ActivationCache<B>)> {
        let (out_shape, cache) = self.flatten_input(be, x)?;
        let (z, y) = be.matmul_activation(
            &cache.x,
            Transpose::No,
            &self.weight.value,
            Transpose::Yes,
            Some(&self.bias.value),
            act.0,
        )?;
        let z = be.reshape(&z, &out_shape)?;
        Ok((be.reshape(&y, &out_shape)?, cache, ActivationCache::of_input(z)))
    }

    /// The output's shape, and the cache of x (x as [rows, in], which the product reads).
    fn flatten_input(&self, be: &B, x: &B::Tensor) -> Result<(Vec<usize>, LinearCache<B>)> {
        let (d_in, d_out) = self.dims();
        let shape = x.shape().to_vec();
        if shape.last() != Some(&d_in) {
            return Err(Error::shape("linear", format!("input {shape:?} does not end in {d_in}")));
        }
        let rows = x.numel() / d_in;
        let x2 = be.reshape(x, &[rows, d_in])?;
        let mut out_shape = shape.clone();
        *out_shape.last_mut().unwrap() = d_out;
        Ok((out_shape, LinearCache { x: x2, input_shape: shape }))
    }

    /// dW += dyᵀ·x, db += Σ_rows dy; returns dy as [rows, out].
    fn backward_params(&self, be: &B, cache: &LinearCache<B>, dy: &B::Tensor) -> Result<B::Tensor> {
        let (_, d_out) = self.dims();
        let rows = dy.numel() / d_out;
        let dy2 = be.reshape(dy, &[rows, d_out])?;
        if !self.weight.is_frozen() {
            // dW += dyᵀ·x, and db += Σ_rows dy: the row sums of dyᵀ
            be.matmul_accumulate_row_sums(
                &dy2,
                Transpose::Yes,
                &cache.x,
                Transpose::No,
                &self.weight.grad,
                &self.bias.grad,
            )?;
        }
        Ok(dy2)
    }

    /// dW += dyᵀ·x, db += Σ_rows dy; returns dx = dy·W.
    pub fn backward(&self, be: &B, cache: &LinearCache<B>, dy: &B::Tensor) -> Result<B::Tensor> {
        let dy2 = self.backward_params(be, cache, dy)?;
        let dx = be.matmul(&dy2, Transpose::No, &self.weight.value, Transpose::No, None)?;
        be.reshape(&dx, &cache.input_shape)
    }

    /// [`Self::backward`] of a layer whose input was `act(z)` (`act_cache`, from
    /// [`Self::forward_activation`] or an [`ActivationLayer`]): returns dL/dz, with act' applied
    /// as the product dy·W is stored where the backend fuses them
    /// ([`crate::backend::MatmulOps::matmul_activation_grad`]).
    pub fn backward_activation(
        &self,
        be: &B,
        cache: &LinearCache<B>,
        dy: &B::Tensor,
        act: ActivationLayer,
        act_cache: &ActivationCache<B>,
    ) -> Result<B::Tensor> {
        let dy2 = self.backward_params(be, cache, dy)?;
        let z2 = be.reshape(act_cache.input(), &[dy2.shape()[0], self.dims().0])?;
        let dz = be.matmul_activation_grad(
            &dy2,
            Transpose::No,
            &self.weight.value,
            Transpose::No,
            &z2,
            act.0,
        )?;
        be.reshape(&dz, &cache.input_shape)
    }

    /// [`Self::backward`] with dx = dy·W added into `dx_sum` (shaped as the input) instead of
    /// returned: where several branches' gradients meet (a residual, q, k and v of one input),
    /// the matmul sums them and no add pass runs.
    pub fn backward_into(
        &self,
        be: &B,
        cache: &LinearCache<B>,
        dy: &B::Tensor,
        dx_sum: &B::Tensor,
    ) -> Result<()> {
        if dx_sum.shape() != cache.input_shape.as_slice() {
            return Err(Error::shape(
                "linear backward",
                format!("dx sum {:?} is not the input's {:?}", dx_sum.shape(), cache.input_shape),
            ));
        }
        let dy2 = self.backward_params(be, cache, dy)?;
        let dx2 = be.reshape(dx_sum, &[dy2.shape()[0], self.dims().0])?;
        be.matmul_accumulate(&dy2, Transpose::No, &self.weight.value, Transpose::No, &dx2)
    }
}

impl<B: Backend> ParamSet<B> for Linear<B> {
    fn visit_params<'a>(&'a self, f: &mut dyn FnMut(&'a Param<B>)) {
        f(&self.weight);
        f(&self.bias);
    }
}
