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
    /// The params in launch groups, in the order of the model's params, with their moments.
    groups: Vec<MomentGroup<B>>,
    /// The params' shapes, in order.
    shapes: Vec<Vec<usize>>,
}

/// Params that one AdamW launch updates, and their first and second moments end to end. A
/// launch costs lavapipe 42–50 µs whatever its size, and the small manifold has 113 params,
/// every one under 65,536 values. Small params are therefore gathered into groups: their values
/// and gradients are copied next to one another (a copy command each, about 2 µs), updated in
/// one launch, and the values copied back. A param of [`OWN_LAUNCH`] values or more has a
/// launch of its own on its own buffers. The gathered copies stay within [`GROUP_MAX`] values,
/// so they add little to the peak memory.
struct MomentGroup<B: Backend> {
    /// The group's params: indices into the model's params.
    params: std::ops::Range<usize>,
    m: B::Tensor,
    v: B::Tensor,
}

/// Params of at least this many values take a launch of their own.
const OWN_LAUNCH: usize = 1 << 16;
/// The most values a gathered group holds.
const GROUP_MAX: usize = 1 << 20;

impl<B: Backend> AdamW<B> {
    pub fn new(be: &B, model: &impl ParamSet<B>, config: AdamWConfig) -> Result<Self> {
        let shapes: Vec<Vec<usize>> = model.params().iter().map(|p| p.shape().to_vec()).collect();
        let numel = |i: usize| shapes[i].iter().product::<usize>();
        let mut groups = Vec::new();
        let mut start = 0;
        while start < shapes.len() {
            let mut end = start + 1;
            if numel(start) < OWN_LAUNCH {
                let mut total = numel(start);
                while end < shapes.len()
                    && numel(end) < OWN_LAUNCH
                    && total + numel(end) <= GROUP_MAX
                {
                    total += numel(end);
                    end += 1;
                }
            }
            // a param alone has moments of its shape (the AdamW launch runs on its own
            // buffers); a group's are flat, one element at least (no zero-sized buffers)
            let shape = if end == start + 1 {
                shapes[start].clone()
            } else {
                vec![(start..end).map(numel).sum::<usize>().max(1)]
            };
            groups.push(MomentGroup {
                params: start..end,
                m: be.zeros(&shape)?,
                v: be.zeros(&shape)?,
            });
            start = end;
        }
        Ok(AdamW { config, step: 0, groups, shapes })
    }

    /// Clips (if configured) and applies one step. Returns the (norm, coefficient) tensor of the
    /// clip when clipping is on; it stays on the device until read.
    pub fn step(&mut self, be: &B, model: &impl ParamSet<B>) -> Result<Option<B::Tensor>> {
        let params = self.checked_params(model)?;
        let grads = self.gather_grads(be, &params)?;
        let clip = match self.config.clip_norm {
            Some(max) => Some(be.clip_grad_norm(&grads.iter().collect::<Vec<_>>(), max)?),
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
        let grads = self.gather_grads(be, &params)?;
        let max = self.config.clip_norm.map_or(f32::MAX, |m| m * s);
        let norm = be.to_vec(&be.clip_grad_norm(&grads.iter().collect::<Vec<_>>(), max)?)?[0];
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

    /// Each group's gradients: a param's own, or the group's copied end to end.
    fn gather_grads(&self, be: &B, params: &[&Param<B>]) -> Result<Vec<B::Tensor>> {
        self.groups
            .iter()
            .map(|g| gather(be, &params[g.params.clone()], |p| &p.grad, &g.m))
            .collect()
    }

    /// One AdamW launch per group; a gathered group's values are copied back to their params.
    fn apply(
        &mut self,
        be: &B,
        params: &[&Param<B>],
        grads: &[B::Tensor],
        grad_scale: f32,
    ) -> Result<()> {
        self.step += 1;
        let c = &self.config;
        let h = AdamWHyper {
            grad_scale,
            ..AdamWHyper::at_step(c.lr, c.weight_decay, c.beta1, c.beta2, c.eps, self.step)
        };
        for (g, grads) in self.groups.iter().zip(grads) {
            let members = &params[g.params.clone()];
            let values = gather(be, members, |p| &p.value, &g.m)?;
            be.adamw_step(&values, grads, &g.m, &g.v, &h)?;
            if members.len() > 1 {
                let mut at = 0;
                for p in members {
                    be.copy_range(&values, at, &p.value, 0, p.value.numel())?;
                    at += p.value.numel();
                }
            }
        }
        Ok(())
    }

    /// The moments of each param, in the order of the model's params (for checkpoints).
    pub fn moments_host(&self, be: &B) -> Result<Vec<(Vec<f32>, Vec<f32>)>> {
        let mut out = Vec::with_capacity(self.shapes.len());
        for g in &self.groups {
            let (m, v) = (be.to_vec(&g.m)?, be.to_vec(&g.v)?);
            let mut at = 0;
            for s in &self.shapes[g.params.clone()] {
                let n = s.iter().product::<usize>();
                out.push((m[at..at + n].to_vec(), v[at..at + n].to_vec()));
                at += n;
            }
        }
        Ok(out)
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
        for (s, (md, vd)) in self.shapes.iter().zip(data) {
            let n = s.iter().product::<usize>();
            if md.len() != n || vd.len() != n {
                return Err(Error::Invalid(
                    "checkpoint moment sizes do not match the model".into(),
                ));
            }
        }
        for g in &self.groups {
            let pairs = &data[g.params.clone()];
            let mut m: Vec<f32> = pairs.iter().flat_map(|(m, _)| m.iter().copied()).collect();
            let mut v: Vec<f32> = pairs.iter().flat_map(|(_, v)| v.iter().copied()).collect();
            // the one-element floor of a group without values
            m.resize(g.m.numel(), 0.0);
            v.resize(g.v.numel(), 0.0);
            be.write(&g.m, &m)?;
            be.write(&g.v, &v)?;
        }
        self.step = step;
        Ok(())
    }
}

/// The tensor `of` each param of a group: a single param's own, or all of them copied end to
/// end into one of the group's moments' size.
fn gather<B: Backend>(
    be: &B,
    members: &[&Param<B>],
    of: impl Fn(&Param<B>) -> &B::Tensor,
    like: &B::Tensor,
) -> Result<B::Tensor> {
    if let [p] = members {
        return Ok(of(p).clone());
    }
    let flat = be.zeros(&[like.numel()])?;
    let mut at = 0;
    for p in members {
        let t = of(p);
        be.copy_range(t, 0, &flat, at, t.numel())?;
        at += t.numel();
    }
    Ok(flat)
}
