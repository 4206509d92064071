//! AdamW (decoupled weight decay, bias correction) with optional global-norm clipping, entirely
//! on the device.
use crate::backend::{AdamWHyper, Backend, TensorMeta};
use crate::error::{Error, Result};
use crate::nn::{Param, ParamSet};
use crate::optim::LossScale;

#[derive(Clone, Copy, Debug, serde::Serialize, serde::Deserialize)]
pub struct AdamWConfig {
    pub lr: f32,
    pub weight_decay: f32,
    pub beta1: f32,
    pub beta2: f32,
    pub eps: f32,
    /// Global-norm gradient clip; None disables it.
    pub clip_norm: Option<f32>,
}

impl AdamWConfig {
    /// PyTorch's defaults (β = 0.9, 0.999, eps 1e-8) with the given lr and weight decay.
    pub fn new(lr: f32, weight_decay: f32) -> Self {
        AdamWConfig { lr, weight_decay, beta1: 0.9, beta2: 0.999, eps: 1e-8, clip_norm: None }
    }
}

pub struct AdamW<B: Backend> {
    pub config: AdamWConfig,
    /// Steps taken so far; the next step is `step + 1`.
    pub step: u64,
    /// First and second moments, in the order of the model's params.
    moments: Vec<(B::Tensor, B::Tensor)>,
}

impl<B: Backend> AdamW<B> {
    pub fn new(be: &B, model: &impl ParamSet<B>, config: AdamWConfig) -> Result<Self> {
        let moments = model
            .params()
            .iter()
            .map(|p| Ok((be.zeros(p.shape())?, be.zeros(p.shape())?)))
            .collect::<Result<_>>()?;
        Ok(AdamW { config, step: 0, moments })
    }

    /// Clips (if configured) and applies one step. Returns the (norm, coefficient) tensor of the
    /// clip when clipping is on; it stays on the device until read.
    pub fn step(&mut self, be: &B, model: &impl ParamSet<B>) -> Result<Option<B::Tensor>> {
        let params = self.checked_params(model)?;
        let clip = match self.config.clip_norm {
            Some(max) => {
                let grads: Vec<&B::Tensor> = params.iter().map(|p| &p.grad).collect();
                Some(be.clip_grad_norm(&grads, max)?)
            }
            None => None,
        };
        self.apply(be, &params, 1.0)?;
        Ok(clip)
    }

    /// One step on the gradients of a loss scaled by `loss_scale.scale`: their global norm is
    /// read back (one readback a step), a non-finite one skips the step (false) and lowers the
    /// scale, a finite one is clipped (if configured, at the scaled threshold) and applied with
    /// the gradients read at 1/S. With [`LossScale::off`] this is [`Self::step`].
    pub fn step_scaled(
        &mut self,
        be: &B,
        model: &impl ParamSet<B>,
        loss_scale: &mut LossScale,
    ) -> Result<bool> {
        if !loss_scale.is_dynamic() {
            self.step(be, model)?;
            return Ok(true);
        }
        let params = self.checked_params(model)?;
        let s = loss_scale.scale;
        let grads: Vec<&B::Tensor> = params.iter().map(|p| &p.grad).collect();
        let max = self.config.clip_norm.map_or(f32::MAX, |m| m * s);
        let norm = be.to_vec(&be.clip_grad_norm(&grads, max)?)?[0];
        match loss_scale.update(norm) {
            Some(true) => {
                self.apply(be, &params, 1.0 / s)?;
                Ok(true)
            }
            Some(false) => Ok(false),
            None => Err(Error::NonFinite(format!(
                "the gradients are not finite even with the loss unscaled (step {}): the run \
                 diverged",
                self.step + 1
            ))),
        }
    }

    fn checked_params<'a>(&self, model: &'a impl ParamSet<B>) -> Result<Vec<&'a Param<B>>> {
        let params = model.params();
        if params.len() != self.moments.len() {
            return Err(Error::Invalid(format!(
                "optimiser has {} moment pairs, model has {} params",
                self.moments.len(),
                params.len()
            )));
        }
        Ok(params)
    }

    fn apply(&mut self, be: &B, params: &[&Param<B>], grad_scale: f32) -> Result<()> {
        self.step += 1;
        let c = &self.config;
        let h = AdamWHyper {
            grad_scale,
            ..AdamWHyper::at_step(c.lr, c.weight_decay, c.beta1, c.beta2, c.eps, self.step)
        };
        for (p, (m, v)) in params.iter().zip(&self.moments) {
            be.adamw_step(&p.value, &p.grad, m, v, &h)?;
        }
        Ok(())
    }

    /// The moments, for checkpoints.
    pub fn moments(&self) -> &[(B::Tensor, B::Tensor)] {
        &self.moments
    }

    /// Restores moments read from a checkpoint (same order and shapes as the params).
    pub fn load_moments(&mut self, be: &B, data: &[(Vec<f32>, Vec<f32>)], step: u64) -> Result<()> {
        if data.len() != self.moments.len() {
            return Err(Error::Invalid(format!(
                "checkpoint has {} moment pairs, model has {}",
                data.len(),
                self.moments.len()
            )));
        }
        for ((m, v), (md, vd)) in self.moments.iter().zip(data) {
            if md.len() != m.numel() || vd.len() != v.numel() {
                return Err(Error::Invalid(
                    "checkpoint moment sizes do not match the model".into(),
                ));
            }
            be.write(m, md)?;
            be.write(v, vd)?;
        }
        self.step = step;
        Ok(())
    }
}
