//! AdamW and gradient clipping. Both run entirely on the device: the clip coefficient lives in a
//! small tensor, so a training step needs no readback.
use super::super::TensorOps;
use crate::error::Result;

/// Hyperparameters of one AdamW step, with the bias corrections of step t precomputed in f64.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdamWHyper {
    pub lr: f32,
    pub beta1: f32,
    pub beta2: f32,
    pub eps: f32,
    pub weight_decay: f32,
    /// 1 − β1^t
    pub bias_correction1: f32,
    /// 1 − β2^t
    pub bias_correction2: f32,
    /// What each gradient is multiplied by as it is read: 1, or 1/S for gradients of a loss
    /// scaled by S ([`crate::optim::LossScale`]).
    pub grad_scale: f32,
}

impl AdamWHyper {
    /// PyTorch's AdamW defaults with the given lr and weight decay, at step `t` (1-based).
    pub fn at_step(lr: f32, weight_decay: f32, beta1: f32, beta2: f32, eps: f32, t: u64) -> Self {
        let bc = |b: f32| (1.0 - (b as f64).powf(t as f64)) as f32;
        AdamWHyper {
            lr,
            beta1,
            beta2,
            eps,
            weight_decay,
            bias_correction1: bc(beta1),
            bias_correction2: bc(beta2),
            grad_scale: 1.0,
        }
    }
}

pub trait OptimOps: TensorOps {
    /// One decoupled-weight-decay Adam step on a parameter, in place, with g the gradient times
    /// `grad_scale`: p ← p·(1 − lr·wd); m ← β1·m + (1−β1)·g; v ← β2·v + (1−β2)·g²;
    /// p ← p − (lr / bc1) · m / (√v / √bc2 + eps).
    fn adamw_step(
        &self,
        p: &Self::Tensor,
        g: &Self::Tensor,
        m: &Self::Tensor,
        v: &Self::Tensor,
        h: &AdamWHyper,
    ) -> Result<()>;

    /// Scales every gradient by min(1, max_norm / (‖g‖ + 1e-6)), where ‖g‖ is the global L2 norm
    /// over all of them (PyTorch's `clip_grad_norm_`). Returns a [2] tensor (norm, coefficient)
    /// that stays on the device until read.
    fn clip_grad_norm(&self, grads: &[&Self::Tensor], max_norm: f32) -> Result<Self::Tensor>;
}
