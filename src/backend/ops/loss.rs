//! Losses, each the mean over all elements. Forward returns a [1] tensor; backward returns
//! `weight · dL/dpred`, the gradient of `weight · loss`.
use super::super::TensorOps;
use crate::error::Result;

pub trait LossOps: TensorOps {
    /// mean((pred − target)²).
    fn mse(&self, pred: &Self::Tensor, target: &Self::Tensor) -> Result<Self::Tensor>;
    fn mse_backward(
        &self,
        pred: &Self::Tensor,
        target: &Self::Tensor,
        weight: f32,
    ) -> Result<Self::Tensor>;
    /// mean(−t·log p − (1−t)·log(1−p)), each log clamped at −100 as in PyTorch's BCELoss.
    fn bce(&self, pred: &Self::Tensor, target: &Self::Tensor) -> Result<Self::Tensor>;
    /// (p − t) / max(p(1 − p), 1e-12) / n, as PyTorch.
    fn bce_backward(
        &self,
        pred: &Self::Tensor,
        target: &Self::Tensor,
        weight: f32,
    ) -> Result<Self::Tensor>;
    /// mean(|pred − target|); the gradient of |0| is 0, as in PyTorch.
    fn l1(&self, pred: &Self::Tensor, target: &Self::Tensor) -> Result<Self::Tensor>;
    fn l1_backward(
        &self,
        pred: &Self::Tensor,
        target: &Self::Tensor,
        weight: f32,
    ) -> Result<Self::Tensor>;
    /// PyTorch's SmoothL1Loss with β = 1: 0.5·d² where |d| < 1, else |d| − 0.5 (mean).
    fn smooth_l1(&self, pred: &Self::Tensor, target: &Self::Tensor) -> Result<Self::Tensor>;
    fn smooth_l1_backward(
        &self,
        pred: &Self::Tensor,
        target: &Self::Tensor,
        weight: f32,
    ) -> Result<Self::Tensor>;
    /// KL(N(μ, σ²) ‖ N(0, I)) per element, −½(1 + logσ² − μ² − σ²), averaged over all elements.
    fn kl_normal(&self, mu: &Self::Tensor, logvar: &Self::Tensor) -> Result<Self::Tensor>;
    /// (dL/dμ, dL/dlogσ²) of weight·kl_normal.
    fn kl_normal_backward(
        &self,
        mu: &Self::Tensor,
        logvar: &Self::Tensor,
        weight: f32,
    ) -> Result<(Self::Tensor, Self::Tensor)>;
}

/// BCE's log clamp (PyTorch clamps log at −100 so that p = 0 or 1 gives a finite loss).
pub const BCE_LOG_CLAMP: f32 = -100.0;
/// BCE backward's denominator floor, as PyTorch.
pub const BCE_EPS: f32 = 1e-12;
