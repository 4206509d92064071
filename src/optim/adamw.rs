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
    /// First and second moments of every param, end to end in the order of the model's
    /// params, so that a step is one AdamW launch rather than one per param: lavapipe spends
    /// about 0.05 ms on each launch, and a small manifold has 113 params.
    m: B::Tensor,
    v: B::Tensor,
    /// The params' shapes, in order: the layout of `m` and `v`.
    shapes: Vec<Vec<usize>>,
}

impl<B: Backend> AdamW<B> {
    pub fn new(be: &B, model: &impl ParamSet<B>, config: AdamWConfig) -> Result<Self> {
        let shapes: Vec<Vec<usize>> = model.params().iter().map(|p| p.shape().to_vec()).collect();
        // one element at least: a zero-sized device buffer is not allowed
        let total = shapes.iter().map(|s| s.iter().product::<usize>()).sum::<usize>().max(1);
        Ok(AdamW { config, step: 0, m: be.zeros(&[total])?, v: be.zeros(&[total])?, shapes })
    }

    /// Clips (if configured) and applies one step. Returns the (norm, coefficient) tensor of the
    /// clip when clipping is on; it stays on the device until read.
    pub fn step(&mut self, be: &B, model: &impl ParamSet<B>) -> Result<Option<B::Tensor>> {
        let params = self.checked_params(model)?;
        let grads = self.gather(be, params.iter().map(|p| &p.grad))?;
        let clip = match self.config.clip_norm {
            Some(max) => Some(be.clip_grad_norm(&[&grads], max)?),
            None => None,
        };
        self.apply(be, &params, &grads, 1.0)?;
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
        let grads = self.gather(be, params.iter().map(|p| &p.grad))?;
        let max = self.config.clip_norm.map_or(f32::MAX, |m| m * s);
        let norm = be.to_vec(&be.clip_grad_norm(&[&grads], max)?)?[0];
        match loss_scale.update(norm) {
            Some(true) => {
                self.apply(be, &params, &grads, 1.0 / s)?;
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
        let same = params.len() == self.shapes.len()
            && params.iter().zip(&self.shapes).all(|(p, s)| p.shape() == s.as_slice());
        if !same {
            return Err(Error::Invalid(format!(
                "optimiser has moments for {} params, model has {} (or their shapes differ)",
                self.shapes.len(),
                params.len()
            )));
        }
        Ok(params)
    }

    /// The tensors (one per param, in order) copied end to end into one, in the moments' layout.
    fn gather<'a>(&self, be: &B, tensors: impl Iterator<Item = &'a B::Tensor>) -> Result<B::Tensor>
    where
        B::Tensor: 'a,
    {
        let flat = be.zeros(&[self.m.numel()])?;
        let mut at = 0;
        for t in tensors {
            be.copy_range(t, 0, &flat, at, t.numel())?;
            at += t.numel();
        }
        Ok(flat)
    }

    /// One AdamW launch over every param at once: the values are gathered next to their
    /// gradients and moments, updated, and copied back.
    fn apply(
        &mut self,
        be: &B,
        params: &[&Param<B>],
        grads: &B::Tensor,
        grad_scale: f32,
    ) -> Result<()> {
        self.step += 1;
        let c = &self.config;
        let h = AdamWHyper {
            grad_scale,
            ..AdamWHyper::at_step(c.lr, c.weight_decay, c.beta1, c.beta2, c.eps, self.step)
        };
        let values = self.gather(be, params.iter().map(|p| &p.value))?;
        be.adamw_step(&values, grads, &self.m, &self.v, &h)?;
        let mut at = 0;
        for p in params {
            be.copy_range(&values, at, &p.value, 0, p.value.numel())?;
            at += p.value.numel();
        }
        Ok(())
    }

    /// The moments of each param, in the order of the model's params (for checkpoints).
    pub fn moments_host(&self, be: &B) -> Result<Vec<(Vec<f32>, Vec<f32>)>> {
        let (m, v) = (be.to_vec(&self.m)?, be.to_vec(&self.v)?);
        let mut at = 0;
        Ok(self
            .shapes
            .iter()
            .map(|s| {
                let n = s.iter().product::<usize>();
                let pair = (m[at..at + n].to_vec(), v[at..at + n].to_vec());
                at += n;
                pair
            })
            .collect())
    }

    /// Restores moments read from a checkpoint (same order and shapes as the params).
    pub fn load_moments(&mut self, be: &B, data: &[(Vec<f32>, Vec<f32>)], step: u64) -> Result<()> {
        if data.len() != self.shapes.len() {
            return Err(Error::Invalid(format!(
                "checkpoint has {} moment pairs, model has {}",
                data.len(),
                self.shapes.len()
            )));
        }
        let (mut m, mut v) =
            (Vec::with_capacity(self.m.numel()), Vec::with_capacity(self.v.numel()));
        for (s, (md, vd)) in self.shapes.iter().zip(data) {
            let n = s.iter().product::<usize>();
            if md.len() != n || vd.len() != n {
                return Err(Error::Invalid(
                    "checkpoint moment sizes do not match the model".into(),
                ));
            }
            m.extend_from_slice(md);
            v.extend_from_slice(vd);
        }
        // the one-element floor of a model without params
        m.resize(self.m.numel(), 0.0);
        v.resize(self.v.numel(), 0.0);
        be.write(&self.m, &m)?;
        be.write(&self.v, &v)?;
        self.step = step;
        Ok(())
    }
}
